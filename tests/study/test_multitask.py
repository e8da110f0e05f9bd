"""Studies over several tasks: the study file's `tasks`, run keys, identity and
--extend per task, Table II per task and the cross-task view of `stlopt summary`."""

import csv
import io
import json
from pathlib import Path

import pytest

from stlopt.cli import main
from stlopt.study.config import StudyError, load_study, study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.identity import StudyChangedError
from stlopt.study.store import Store
from stlopt.study.summary import Cell, cross_task, format_summary, summarize

# the paper's nine parameters and bounds (docs/semantics.md section 8)
_PARAMS = [("d1", 1.0, 8.0, 5.0), ("d2", 1.0, 8.0, 5.0), ("d3", 1.0, 8.0, 5.0),
           ("x1", 0.30, 0.75, 0.55), ("y1", -0.35, 0.35, 0.12),
           ("x2", 0.30, 0.75, 0.45), ("y2", -0.35, 0.35, 0.10),
           ("x3", 0.30, 0.75, 0.50), ("y3", -0.35, 0.35, -0.15)]

AVOID = """O := 0.40 < x < 0.50 & -0.10 < y < 0.10;
GOAL := 0.60 < x < 0.70 & 0.15 < y < 0.25;
G[0, 16] !(O) & F[5, 9] GOAL"""
REACH = "F[8, 10] (0.35 < x < 0.45 & -0.05 < y < 0.05)"


def task_file(path: Path, name: str, spec: str) -> Path:
    """A small planar task file: the paper's parameters, another specification."""
    params = "".join(f'\n[[parameter]]\nname = "{n}"\nlower = {lo}\nupper = {hi}\n'
                     f"nominal = {nom}\n" for n, lo, hi, nom in _PARAMS)
    path.write_text(f'[task]\nname = "{name}"\nenvironment = "planar"\nspec = """\n{spec}\n"""\n'
                    f"{params}\n[channels]\nx = [0.30, 0.75]\ny = [-0.35, 0.35]\n")
    return path


STUDY = """
[study]
name = "two-tasks"
tasks = ["avoid.toml", "reach.toml"]
budget = 3
seeds = 2
metrics = ["space", "smooth"]
optimizers = ["random", "cma"]
"""


@pytest.fixture
def files(tmp_path):
    task_file(tmp_path / "avoid.toml", "avoid", AVOID)
    task_file(tmp_path / "reach.toml", "reach", REACH)
    (tmp_path / "study.toml").write_text(STUDY)
    return tmp_path


def run(text: str, db: Path, base: Path, **kw) -> dict:
    return run_study(study_from_toml(text, base=base), db, executor="inline", progress=False,
                     **kw)


def test_a_study_file_may_list_tasks(files):
    study = load_study(files / "study.toml")
    assert [t.name for t in study.tasks] == ["avoid", "reach"] and study.task.name == "avoid"
    assert study.environments == ("planar", "planar") and study.multi
    keys = [k for k, _ in study.runs()]
    assert len(keys) == 16 and len(set(keys)) == 16
    # task x metric x optimizer x seed, seed-major; keys carry the task's name
    assert keys[:5] == ["avoid/space/random/seed=0", "avoid/space/cma/seed=0",
                        "avoid/smooth/random/seed=0", "avoid/smooth/cma/seed=0",
                        "reach/space/random/seed=0"]
    assert keys[8] == "avoid/space/random/seed=1"
    assert all(spec.task.name == k.split("/")[0] for k, spec in study.runs())
    # a study of one task keeps today's keys
    one = study_from_toml(STUDY.replace('tasks = ["avoid.toml", "reach.toml"]',
                                        'task = "avoid.toml"'), base=files)
    assert not one.multi and one.runs()[0][0] == "space/random/seed=0"
    packaged = study_from_toml(STUDY.replace('"avoid.toml", "reach.toml"', '"paper", "obstacle"'))
    assert [t.name for t in packaged.tasks] == ["paper", "obstacle"]  # shipped tasks by name
    task_file(files / "copy.toml", "avoid", REACH)
    for edit, msg in [
        ('tasks = ["avoid.toml", "avoid.toml"]', "study.tasks: listed twice: avoid.toml"),
        ('tasks = ["avoid.toml", "copy.toml"]', "study.tasks: 'avoid.toml' and 'copy.toml' are "
                                                "both tasks named 'avoid'"),
        ('tasks = ["avoid.toml"]\ntask = "paper"', "study.tasks: give `task` (one task) or "
                                                   "`tasks`"),
        ("tasks = []", "study.tasks: expected a non-empty list"),
        ('tasks = "paper"', "study.tasks: expected a non-empty list"),
        ('tasks = ["avoid.toml", "nope.toml"]', "study.tasks: cannot read task file"),
        ('tasks = ["avoid.toml", "paper"]\nenvironment = "planr"',
         "study.environment: unknown environment 'planr' (did you mean 'planar'?)"),
        ('taskss = ["avoid.toml"]', "study.taskss: unknown key (did you mean 'tasks'?)"),
        ('tasks = ["avoid.toml", "obstacel"]', "study.tasks: no packaged task 'obstacel' (did "
                                               "you mean 'obstacle'?)"),
    ]:
        text = STUDY.replace('tasks = ["avoid.toml", "reach.toml"]', edit)
        with pytest.raises(StudyError) as info:
            study_from_toml(text, source="s.toml", base=files)
        assert str(info.value).startswith("s.toml: " + msg), str(info.value)


def test_each_run_stores_its_task_and_extend_adds_a_task(files):
    db = files / "r.db"
    result = run(STUDY, db, files)
    assert result["runs"] == 16 and result["failed"] == []
    with Store(db, readonly=True) as store:
        runs = store.runs()
        before = {r["key"]: [e.value for e in store.evaluations(r["id"])] for r in runs}
        for r in runs:  # the store knows each run's task: its name and its file's text
            assert r["key"].startswith(f"{r['task']}/") and r["state"] == "done"
            assert store.task_toml(r["id"]) == (files / f"{r['task']}.toml").read_text()
        (stored,) = store.studies()
        assert sorted(stored["config"]["identity"]["tasks"]) == ["avoid", "reach"]
    assert run(STUDY, db, files)["resumed_from"] == 16  # unchanged: nothing to do
    three = STUDY.replace('"reach.toml"]', '"reach.toml", "paper"]')
    with pytest.raises(StudyChangedError, match=r"tasks: added paper  \(allowed with --extend\)"):
        run(three, db, files)
    result = run(three, db, files, extend=True)
    assert result["runs"] == 24 and result["resumed_from"] == 16 and result["failed"] == []
    with Store(db, readonly=True) as store:
        after = {r["key"]: [e.value for e in store.evaluations(r["id"])] for r in store.runs()}
    assert len(after) == 24 and {k: after[k] for k in before} == before  # old runs untouched
    assert sum(k.startswith("paper/") for k in after) == 8
    # what is refused: a changed task (named), a removed task, a change of form
    task_file(files / "reach.toml", "reach", REACH.replace("F[8, 10]", "F[7, 10]"))
    with pytest.raises(StudyChangedError) as info:
        run(three, db, files, extend=True)
    assert "task reach:" in str(info.value) and "+F[7, 10]" in str(info.value)
    task_file(files / "reach.toml", "reach", REACH)
    with pytest.raises(StudyChangedError, match="tasks: removed paper"):
        run(STUDY, db, files, extend=True)
    one = STUDY.replace('tasks = ["avoid.toml", "reach.toml"]', 'task = "avoid.toml"')
    with pytest.raises(StudyChangedError, match="the stored study lists tasks"):
        run(one, db, files, extend=True)
    # another setting changed alike for every task is said once, without a task name
    with pytest.raises(StudyChangedError) as info:
        run(three.replace("budget = 3", "budget = 4"), db, files, extend=True)
    assert "\n  budget: 3 -> 4\n" in str(info.value) and "task " not in str(info.value)


def test_summary_gives_table_two_per_task_and_the_cross_task_view(files, capsys):
    db = files / "r.db"
    run(STUDY, db, files)
    with Store(db, readonly=True) as store:
        cells = summarize(store)
    assert sorted({(c.task, c.metric, c.optimizer) for c in cells}) == sorted(
        (t, m, o) for t in ("avoid", "reach") for m in ("space", "smooth")
        for o in ("random", "cma"))
    assert all(c.runs == 2 and c.evaluations == 3 for c in cells)
    assert main(["summary", str(db)]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0].split()[:3] == ["task", "optimizer", "metric"]
    assert "Cross-task view: each metric's mean rank of SR over the tasks" in text
    assert "a tie for first counts as a win for each tied metric" in " ".join(text.split())
    assert main(["summary", str(db), "--format", "md"]) == 0
    md = capsys.readouterr().out
    assert md.startswith("| task | optimizer | metric |") and "| optimizer | metric | mean SR " \
        "rank | tasks won |" in md
    assert main(["summary", str(db), "--format", "csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert len(rows) == 8 and {r["task"] for r in rows} == {"avoid", "reach"}
    assert main(["summary", str(db), "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["cells"]) == 8 and all(d["task"] in ("avoid", "reach") for d in data["cells"])
    assert len(data["cross_task"]) == 4 and all(r["tasks"] == 2 for r in data["cross_task"])
    assert "tie for first" in data["notes"][0]
    assert main(["summary", str(db), "--cross-task", "--format", "csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert len(rows) == 4 and set(rows[0]) == {"study", "optimizer", "metric", "mean_rank",
                                               "wins", "tasks"}
    # a study of one task: no task column, no cross-task view, the JSON a list as before
    single = files / "one.db"
    run(STUDY.replace('tasks = ["avoid.toml", "reach.toml"]', 'task = "avoid.toml"'), single,
        files)
    with Store(single, readonly=True) as store:
        one = summarize(store)
    assert "Cross-task" not in format_summary(one, "table")
    assert format_summary(one, "md").startswith("| optimizer | metric |")
    assert all("task" not in d for d in json.loads(format_summary(one, "json")))
    assert format_summary(one, "csv").splitlines()[0].startswith("study,optimizer,metric,runs")
    # beside a study of another single task: a task column, still no cross-task view
    run(STUDY.replace('tasks = ["avoid.toml", "reach.toml"]', 'task = "reach.toml"')
        .replace('"two-tasks"', '"other"'), single, files)
    with Store(single, readonly=True) as store:
        both = summarize(store)
    assert format_summary(both, "table").splitlines()[0].split()[:3] == ["study", "task",
                                                                          "optimizer"]
    assert "Cross-task" not in format_summary(both, "table")
    assert isinstance(json.loads(format_summary(both, "json")), list)
    assert main(["summary", str(single), "--cross-task"]) == 1
    assert "no study of the selection has finished runs on more than one task" in \
        capsys.readouterr().err


def _cell(task: str, metric: str, optimizer: str, sr: float) -> Cell:
    return Cell("s", metric, optimizer, 2, 10, sr, None, None, None, None, None, 0, {}, task)


def test_cross_task_ranks_average_ties_and_count_shared_wins():
    srs = {"t1": (0.5, 0.5, 0.1), "t2": (0.2, 0.1 + 0.2, 0.3), "t3": (0.0, 0.0, 0.0)}
    cells = [_cell(t, m, "bo", sr) for t, row in srs.items()
             for m, sr in zip("abc", row, strict=True)]
    cells += [_cell(t, m, "cma", 0.1 * i) for t in ("t1", "t2") for i, m in enumerate("abc")]
    cells += [_cell("t3", "a", "cma", 0.3)]  # t3 has no finished run of b or c under cma
    ranks, notes = cross_task(cells)
    got = {(r.optimizer, r.metric): (round(r.mean_rank, 4), r.wins, r.tasks) for r in ranks}
    # bo: t1 a, b tie first (1.5 each), c 3; t2 b, c tie first (0.1 + 0.2 == 0.3 to 1e-12);
    # t3 every metric ties (2 each, and each wins)
    assert got[("bo", "a")] == (round((1.5 + 3 + 2) / 3, 4), 2, 3)
    assert got[("bo", "b")] == (round((1.5 + 1.5 + 2) / 3, 4), 3, 3)
    assert got[("bo", "c")] == (round((3 + 1.5 + 2) / 3, 4), 2, 3)
    # cma: t3 ranks only a (the one metric that ran there): rank 1 and a win for a; b and c
    # are ranked over the two tasks they ran on
    assert got[("cma", "c")] == (1.0, 2, 2) and got[("cma", "a")] == (round(7 / 3, 4), 1, 3)
    assert notes == ["cma on task t3: no finished run of b, c; the task ranks the other 1 "
                     "metrics"]
    text = format_summary(cells, "table")
    assert "cma on task t3: no finished run of b, c" in text
    assert [ln.split()[:3] for ln in text.splitlines() if ln.startswith("bo ")][-3:] == [
        ["bo", "b", "1.67"], ["bo", "a", "2.17"], ["bo", "c", "2.17"]]


def test_the_matrix_form_of_table_two():
    from stlopt.study.summary import Cell, format_matrix

    def cell(task, opt, metric, sr, ts):
        return Cell("s", metric, opt, runs=2, evaluations=10, sr_mean=sr, sr_lo=None,
                    sr_hi=None, ts_median=ts, ts_q1=None, ts_q3=None, never=0, task=task)

    cells = [cell("a", "bo", "space", 0.25, 4.0), cell("a", "bo", "new", 0.0, None),
             cell("b", "bo", "space", 0.5, 2.5), cell("a", "cma", "new", 0.1, 7.0)]
    text = format_matrix(cells, "md").splitlines()
    assert text[0] == "| task | optimizer | space | new |"
    assert text[2] == "| a | bo | 25.0% (4) | 0.0% (fail) |"
    assert text[3] == "| b | bo | 50.0% (2.5) | - |"  # no run of new on b
    assert text[4] == "| a | cma | - | 10.0% (7) |"
    assert format_matrix(cells, "csv").splitlines()[1] == "a,bo,25.0% (4),0.0% (fail)"


def test_cells_a_metric_cannot_evaluate_are_not_run_and_are_named(files, capsys):
    # avg takes no temporal operator under another: the "until" suite task's spec is
    # outside its fragment, the paper's is inside
    text = STUDY.replace('tasks = ["avoid.toml", "reach.toml"]', 'tasks = ["paper", "until"]')
    text = text.replace('metrics = ["space", "smooth"]', 'metrics = ["space", "avg"]')
    text = text.replace("seeds = 2", "seeds = 1").replace('["random", "cma"]', '["random"]')
    study = study_from_toml(text, base=files)
    assert study.skipped() == [("until", "avg")]
    keys = [k for k, _ in study.runs()]
    assert keys == ["paper/space/random/seed=0", "paper/avg/random/seed=0",
                    "until/space/random/seed=0"]
    (files / "skip.toml").write_text(text)
    assert main(["study", str(files / "skip.toml"), "--db", str(files / "skip.db"),
                 "--executor", "inline", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "3 runs" in out and "not run (the metric cannot evaluate" in out
    assert "avg on until" in out and "failed" not in out
