import json
import sqlite3

import numpy as np
import pytest

import stlopt
from stlopt.cli import main
from stlopt.study import RunConfig, run_optimization
from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.identity import StudyChangedError, compare_studies, run_config
from stlopt.study.store import Store, StoreError, StoreLock
from stlopt.study.summary import summarize
from stlopt.tasks import paper_task

TINY = """
[study]
name = "tiny"
budget = 3
seeds = 2
metrics = ["space", "lse"]
optimizers = ["random"]

[metric.lse]
k = 1
"""


def test_store_round_trip_and_resume(tmp_path):
    task = paper_task()
    spec = RunConfig(task, "smooth", "cma", seed=2, budget=15)
    full = run_optimization(spec)

    store = Store(tmp_path / "r.db")
    sid = store.create_study("s", {"a": 1})
    rid = store.register_run(sid, "k", spec)
    # first part of the run, as if killed after 7 evaluations
    part = RunConfig(task, "smooth", "cma", seed=2, budget=7)
    run_optimization(part, on_evaluation=lambda ev: store.add(rid, ev))
    assert len(store.evaluations(rid)) == 7
    # resume: the stored evaluations are replayed, the rest computed
    new = []
    resumed = run_optimization(spec, on_evaluation=lambda ev: (store.add(rid, ev),
                                                               new.append(ev)),
                               done=store.evaluations(rid))
    assert len(new) == 8
    stored = store.evaluations(rid)
    assert [e.index for e in stored] == list(range(15))
    np.testing.assert_allclose([e.value for e in stored], [e.value for e in full.evaluations])
    np.testing.assert_allclose(np.array([e.x for e in stored]),
                               np.array([e.x for e in full.evaluations]))
    assert [e.value for e in resumed.evaluations] == [e.value for e in stored]
    store.finish(rid, stop={"note": 1})
    run = store.runs(sid)[0]
    assert run["state"] == "done" and run["stop"] == {"note": 1}
    assert store.register_run(sid, "k", spec) == rid  # the same configuration: the same run
    store.close()


def test_a_run_made_with_another_configuration_is_refused(tmp_path):
    """Before: store.run returned the existing row whatever it was made with, so a
    changed budget, metric parameter or specification continued the old run."""
    task = paper_task()
    spec = RunConfig(task, "lse", "random", seed=0, budget=3, metric_params={"k": 1})
    store = Store(tmp_path / "r.db")
    sid = store.create_study("s", {})
    store.register_run(sid, "k", spec)
    changed_text = task.text.replace("F[13, 15] C", "F[12, 15] C")
    changed_task = stlopt.tasks.files.task_from_toml(changed_text)
    for other, expect in [
        (RunConfig(task, "lse", "random", seed=0, budget=6, metric_params={"k": 1}),
         "budget: 3 -> 6"),
        (RunConfig(task, "lse", "random", seed=0, budget=3, metric_params={"k": 50}),
         "metric_params.k: 1.0 -> 50.0"),
        (RunConfig(changed_task, "lse", "random", seed=0, budget=3, metric_params={"k": 1}),
         "+F[3, 4] A & F[8, 10] B & F[12, 15] C"),
    ]:
        with pytest.raises(StudyChangedError, match="another configuration") as info:
            store.register_run(sid, "k", other)
        assert expect in str(info.value), str(info.value)
    # k = 1 and k = 1.0 are the same parameter
    same = RunConfig(task, "lse", "random", seed=0, budget=3, metric_params={"k": 1.0})
    assert run_config(same) == run_config(spec)
    store.close()


def test_a_changed_study_is_refused_with_its_differences(tmp_path, monkeypatch):
    db = tmp_path / "r.db"
    assert run_study(study_from_toml(TINY), db, workers=1, progress=False)["failed"] == []
    for edit, expect in [
        (TINY.replace("budget = 3", "budget = 6"), "budget: 3 -> 6"),
        (TINY.replace("k = 1", "k = 50"), "metrics.lse.k: 1.0 -> 50.0"),
        (TINY.replace("seeds = 2", "seeds = 3"), "seeds: added 2  (allowed with --extend)"),
        (TINY.replace('"lse"]', '"lse", "new"]'), "metrics: added new"),
        (TINY.replace("seeds = 2", "seeds = [1]"), "seeds: removed 0"),
    ]:
        with pytest.raises(StudyChangedError) as info:
            run_study(study_from_toml(edit), db, workers=1, progress=False)
        assert expect in str(info.value), str(info.value)
    monkeypatch.setattr(stlopt, "__version__", "9.9.9")
    with pytest.raises(StudyChangedError, match=r"stlopt: \"0\.\d+\.\d+\" -> \"9\.9\.9\""):
        run_study(study_from_toml(TINY), db, workers=1, progress=False)
    monkeypatch.undo()
    with Store(db, readonly=True) as store:  # nothing was added by the refused attempts
        assert len(store.runs()) == 4 and all(r["state"] == "done" for r in store.runs())


def test_extend_adds_seeds_and_cells_and_runs_only_them(tmp_path):
    db = tmp_path / "r.db"
    run_study(study_from_toml(TINY), db, workers=1, progress=False)
    with Store(db, readonly=True) as store:
        before = {r["key"]: store.evaluations(r["id"]) for r in store.runs()}
    bigger = TINY.replace("seeds = 2", "seeds = 3").replace('"lse"]', '"lse", "new"]')
    result = run_study(study_from_toml(bigger), db, workers=1, progress=False, extend=True)
    assert result["runs"] == 9 and result["resumed_from"] == 4
    with Store(db, readonly=True) as store:
        after = {r["key"]: store.evaluations(r["id"]) for r in store.runs()}
        assert len(after) == 9
        for key, evs in before.items():  # the old runs untouched
            assert [e.value for e in after[key]] == [e.value for e in evs]
        (stored,) = store.studies()
        assert stored["config"]["identity"]["seeds"] == [0, 1, 2]
    # a changed setting is refused even with --extend
    with pytest.raises(StudyChangedError, match="budget"):
        run_study(study_from_toml(bigger.replace("budget = 3", "budget = 4")), db, workers=1,
                  progress=False, extend=True)


def test_compare_studies_separates_changes_from_additions():
    old = {"budget": 3.0, "seeds": [0, 1], "metrics": {"lse": {"k": 1.0}}, "optimizers": {}}
    new = {"budget": 3.0, "seeds": [0, 1, 2], "metrics": {"lse": {"k": 1.0}, "new": {}},
           "optimizers": {}}
    assert compare_studies(old, new) == ([], ["seeds: added 2", "metrics: added new"])
    assert compare_studies(new, old)[0] == ["seeds: removed 2", "metrics: removed new"]


def test_summary_keeps_studies_apart(tmp_path, capsys):
    """Before: summary pooled every study of a database per (optimizer, metric)."""
    db = tmp_path / "r.db"
    run_study(study_from_toml(TINY), db, workers=1, progress=False)
    other = TINY.replace('name = "tiny"', 'name = "other"').replace("budget = 3", "budget = 4")
    run_study(study_from_toml(other), db, workers=1, progress=False)
    with Store(db, readonly=True) as store:
        cells = summarize(store)
        assert sorted({(c.study, c.evaluations) for c in cells}) == [("other", 4), ("tiny", 3)]
        assert all(c.runs == 2 for c in cells)
        pooled = summarize(store, pool=True)
        assert {c.study for c in pooled} == {"(pooled)"} and all(c.runs == 4 for c in pooled)
        with pytest.raises(StoreError, match="no study named 'nope'; studies: 'tiny', 'other'"):
            summarize(store, "nope")
    assert main(["summary", str(db)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split()[:2] == ["study", "optimizer"]
    assert main(["summary", str(db), "--list"]) == 0
    assert "tiny" in capsys.readouterr().out
    assert main(["report", str(db), "-o", str(tmp_path / "rep")]) == 1
    assert "holds 2 studies ('tiny', 'other'): choose one with --study" in capsys.readouterr().err


def test_readers_leave_foreign_and_empty_files_alone(tmp_path, capsys):
    """Before: summary/report added stlopt's tables to another application's SQLite file,
    switched it to WAL, and turned a 0-byte file into a database."""
    foreign = tmp_path / "app.db"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE users (id INTEGER, name TEXT)")
    con.commit()
    con.close()
    before = foreign.read_bytes()
    for argv in (["summary", str(foreign)], ["report", str(foreign), "-o", str(tmp_path / "o")]):
        assert main(argv) == 1
        assert "another application (tables users)" in capsys.readouterr().err
    assert foreign.read_bytes() == before
    con = sqlite3.connect(foreign)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    con.close()
    empty = tmp_path / "empty.db"
    empty.touch()
    assert main(["summary", str(empty)]) == 1
    assert "an empty file, not a study database" in capsys.readouterr().err
    assert empty.stat().st_size == 0
    # a writer refuses the foreign file too, and leaves it unchanged
    with pytest.raises(StoreError, match="another application"):
        Store(foreign)
    assert foreign.read_bytes() == before


def test_damaged_stores_are_named(tmp_path):
    db = tmp_path / "r.db"
    run_study(study_from_toml(TINY), db, workers=1, progress=False)

    def damaged(sql: str) -> str:
        copy = tmp_path / "copy.db"
        copy.write_bytes(db.read_bytes())
        con = sqlite3.connect(copy)
        con.executescript(sql)
        con.commit()
        con.close()
        with pytest.raises(StoreError) as info, Store(copy, readonly=True) as store:
            summarize(store)
            for run in store.runs():
                for ev in store.evaluations(run["id"]):
                    stlopt.study.codec.decode_trace(ev.trace)
        copy.unlink()
        return str(info.value)

    assert "schema version 'x' is not a number" in damaged(
        "UPDATE meta SET value='x' WHERE key='schema_version'")
    assert "schema version 7, this stlopt reads version 2" in damaged(
        "UPDATE meta SET value='7' WHERE key='schema_version'")
    assert "table 'evaluations' is missing" in damaged("DROP TABLE evaluations")
    assert "lacks column(s) config_hash" in damaged("ALTER TABLE runs DROP COLUMN config_hash")
    assert "metric_params is not valid JSON" in damaged("UPDATE runs SET metric_params='{'")
    assert "values is not valid JSON" in damaged("UPDATE evaluations SET \"values\"='['")
    assert "is damaged and cannot be decoded" in damaged("UPDATE evaluations SET trace=x'0102'")
    assert "marked done with 0 of its 3 evaluations" in damaged("DELETE FROM evaluations")
    assert "3 stored evaluations belong to no run" in damaged(
        "DELETE FROM runs WHERE id = (SELECT MIN(id) FROM runs)")


def test_one_writing_study_per_database(tmp_path):
    """Before: two studies on one database both did all the work and died with an
    IntegrityError."""
    db = tmp_path / "r.db"
    with StoreLock(db), pytest.raises(StoreError, match=r"in use by another stlopt study "
                                                          r"\(pid \d+"):
        run_study(study_from_toml(TINY), db, workers=1, progress=False)
    assert run_study(study_from_toml(TINY), db, workers=1, progress=False)["failed"] == []


def test_study_file_refuses_duplicates_and_huge_grids():
    from stlopt.study.config import StudyError

    with pytest.raises(StudyError, match=r"study\.metrics: listed twice: lse"):
        study_from_toml(TINY.replace('"lse"]', '"lse", "lse"]'))
    with pytest.raises(StudyError, match=r"study\.optimizers: listed twice: random"):
        study_from_toml(TINY.replace('["random"]', '["random", "random"]'))
    with pytest.raises(StudyError, match="at most 100000"):
        study_from_toml(TINY.replace("seeds = 2", "seeds = 100000000"))
    with pytest.raises(StudyError, match="a seed must be an integer from 0"):
        study_from_toml(TINY.replace("seeds = 2", "seeds = [-1, 2]"))


def test_optimize_db_refuses_a_changed_task_instead_of_mixing(tmp_path, capsys):
    """Before: `stlopt optimize --db` after a spec change continued the run with the new
    spec: [-0.054, -0.233, -0.230, -0.329, 0.5, 0.5], two specs in one run."""
    task = tmp_path / "t.toml"
    text = paper_task().text
    task.write_text(text)
    db = tmp_path / "o.db"
    args = ["optimize", str(task), "--metric", "space", "--optimizer", "random", "--budget", "3",
            "--db", str(db), "--no-progress", "--json"]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)
    task.write_text(text.replace("F[13, 15] C", "F[12, 15] C"))
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "was made with another configuration" in err and "F[12, 15] C" in err
    assert main([*args, "--study", "second"]) == 0  # a new study name is the way out
    capsys.readouterr()
    task.write_text(text)
    assert main(args) == 0  # the unchanged run is simply found again (resumed: nothing to do)
    again = json.loads(capsys.readouterr().out)
    assert again["values"] == first["values"]
    with Store(db, readonly=True) as store:
        assert [s["name"] for s in store.studies()] == ["optimize-paper-planar", "second"]


def test_optimizer_diagnostics_are_stored_and_shown(tmp_path):
    """Before: RunResult.stop (BO's failed GP fits) was stored and shown nowhere."""
    from stlopt.study.summary import format_summary

    task = paper_task()
    spec = RunConfig(task, "space", "random", seed=0, budget=2)
    with Store(tmp_path / "r.db") as store:
        sid = store.create_study("s", {})
        rid = store.register_run(sid, "space/random/seed=0", spec)
        for ev in run_optimization(spec).evaluations:
            store.add(rid, ev)
        store.finish(rid, stop={"gp_fit_failures": 2})
        (cell,) = summarize(store)
    assert cell.diagnostics == {"gp_fit_failures": 2}
    table = format_summary([cell], "md")
    assert "optimizer notes" in table.splitlines()[0] and "gp fit failures 2" in table


def test_a_non_finite_value_never_reaches_the_optimizer(monkeypatch):
    from stlopt.study import loop as run_module

    spec = RunConfig(paper_task(), "space", "bo", seed=0, budget=3)
    monkeypatch.setattr(run_module, "_score", lambda spec, trace: (float("inf"), {}, False))
    with pytest.raises(run_module.RunError, match="non-finite value inf at parameters"):
        run_optimization(spec)


def test_damaged_values_are_named_not_crashed_on(tmp_path):
    """Found by the second hostile pass: valid JSON of the wrong shape, a satisfied flag
    of 7, an unknown state, a wrong-length point replayed on resume."""
    db = tmp_path / "r.db"
    run_study(study_from_toml(TINY), db, workers=1, progress=False)

    def broken(sql):
        copy = tmp_path / "c.db"
        copy.write_bytes(db.read_bytes())
        con = sqlite3.connect(copy)
        con.executescript(sql)
        con.commit()
        con.close()
        with pytest.raises(StoreError) as info, Store(copy, readonly=True) as store:
            for run in store.runs():
                store.evaluations(run["id"])
        copy.unlink()
        return str(info.value)

    assert "values must map metric names to numbers" in broken(
        "UPDATE evaluations SET \"values\"='[1,2]' WHERE idx=1")
    assert "satisfied is 7" in broken("UPDATE evaluations SET satisfied=7 WHERE idx=0")
    assert "x and params must be lists of one length" in broken(
        "UPDATE evaluations SET x='[1,2]' WHERE idx=0")
    assert "has the state 'weird'" in broken("UPDATE runs SET state='weird'")


def test_a_study_file_refuses_an_alias_beside_its_name():
    from stlopt.study.config import StudyError

    with pytest.raises(StudyError, match="give one of them, not both"):
        study_from_toml(TINY.replace('"lse"]', '"smooth"]').replace("[metric.lse]\nk = 1",
                                                                   "[metric.smooth]\nk1 = 5\n"
                                                                   "k_or = 6"))
