import csv
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stlopt.study.config import StudyError, load_study, study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store
from stlopt.study.summary import format_summary, summarize

TINY = """
[study]
name = "tiny"
budget = 10
seeds = 2
metrics = ["space", "new"]
optimizers = ["cma", "random"]

[optimizer.cma]
sigma0 = 0.25
"""


def dump(db: Path) -> dict:
    store = Store(db)
    out = {}
    for run in store.runs():
        out[run["key"]] = [(e.index, tuple(e.x.round(12)), round(e.value, 12), e.satisfied)
                           for e in store.evaluations(run["id"])]
        assert run["state"] == "done", run
    store.close()
    return out


def test_study_file_checks(tmp_path):
    study = study_from_toml(TINY)
    # seed-major: every cell's first seed before any cell's second
    assert [k for k, _ in study.runs()][:5] == ["space/cma/seed=0", "space/random/seed=0",
                                                "new/cma/seed=0", "new/random/seed=0",
                                                "space/cma/seed=1"]
    assert len(study.runs()) == 8 and study.options == {"cma": {"sigma0": 0.25}}
    for bad, msg in [
        (TINY.replace("budget = 10", "budget = 0"), "study.budget: expected an integer >= 1"),
        (TINY.replace('"new"]', '"neww"]'), "study.metrics: unknown metric 'neww' (did you "
                                            "mean 'new'?)"),
        (TINY.replace("sigma0", "sigma"), "optimizer.cma: unknown parameter 'sigma'"),
        (TINY.replace("seeds = 2", "seeds = [1, 1]"), "study.seeds: duplicate seeds"),
        (TINY.replace("[study]", "[studdy]"), "studdy: unknown table (did you mean 'study'?)"),
    ]:
        with pytest.raises(StudyError) as info:
            study_from_toml(bad, source="s.toml")
        assert str(info.value).startswith("s.toml: " + msg), str(info.value)
    path = tmp_path / "s.toml"
    path.write_text(TINY.replace('task = "paper"', ""))
    assert load_study(path).task.name == "paper"


def test_summary_table(tmp_path):
    study = study_from_toml(TINY)
    run_study(study, tmp_path / "r.db", workers=2, progress=False)
    store = Store(tmp_path / "r.db")
    cells = {(c.metric, c.optimizer): c for c in summarize(store)}
    assert len(cells) == 4 and all(c.runs == 2 and c.evaluations == 10 for c in cells.values())
    flags = [e.satisfied for r in store.runs() for e in store.evaluations(r["id"])]
    assert sum(flags) == sum(round(c.sr_mean * 20) for c in cells.values())
    data = json.loads(format_summary(list(cells.values()), "json"))
    assert {d["metric"] for d in data} == {"space", "new"}
    assert format_summary(list(cells.values()), "md").startswith("| optimizer | metric |")
    store.close()


def test_summary_says_when_a_study_is_partial(tmp_path, capsys):
    from stlopt.cli import main

    study = study_from_toml(TINY)
    db = tmp_path / "r.db"
    run_study(study, db, workers=2, progress=False)
    assert main(["summary", str(db), "--format", "csv"]) == 0
    assert "partial" not in capsys.readouterr().err
    store = Store(db)
    with store.db:  # as a study stopped early leaves them
        store.db.execute("UPDATE runs SET state='running' WHERE key LIKE '%seed=1'")
    store.close()
    assert main(["summary", str(db), "--format", "csv"]) == 0
    out = capsys.readouterr()
    assert ("stlopt summary: study 'tiny' is partial: 4 of 8 runs done (4 not finished, "
            "0 errored)" in out.err)
    assert out.out.splitlines()[0].startswith("study,optimizer,metric")  # stdout stays CSV
    rows = list(csv.DictReader(io.StringIO(out.out)))
    assert len(rows) == 4 and all(r["runs"] == "1" and r["study"] == "tiny" for r in rows)
    # one run per cell: no confidence interval to show
    assert main(["summary", str(db)]) == 0
    assert "n/a (1 run)" in capsys.readouterr().out


def test_killed_again_and_again_then_resumed_loses_nothing(tmp_path):
    """SIGKILL the whole study (workers included) at random moments, resume, repeat:
    the result equals an uninterrupted study's, evaluation for evaluation."""
    # about 9 s of work uninterrupted: each attempt is killed after 1-2.5 s
    text = TINY.replace("budget = 10", "budget = 60").replace("seeds = 2", "seeds = 3")
    spec = tmp_path / "tiny.toml"
    spec.write_text(text)
    clean = tmp_path / "clean.db"
    run_study(study_from_toml(text), clean, workers=2, progress=False)
    killed = tmp_path / "killed.db"
    cmd = [sys.executable, "-m", "stlopt.cli", "study", str(spec), "--db", str(killed),
           "--workers", "2", "--no-progress"]
    rng = random.Random(0)
    kills = 0
    for _ in range(12):
        proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(1.0, 2.5))
        if proc.poll() is not None:
            break
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
    final = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert final.returncode == 0, final.stderr
    assert kills >= 2, "the study finished before it could be killed twice"
    assert dump(killed) == dump(clean)


def _children(pid: int) -> set[int]:
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _evaluations(db: Path) -> int:
    import sqlite3

    con = sqlite3.connect(db, timeout=30)
    try:
        return con.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    except sqlite3.OperationalError:  # the study is still creating its tables
        return 0
    finally:
        con.close()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_workers_end_with_a_killed_study(tmp_path):
    """SIGTERM to the study process alone (not its group): its workers must not go on
    writing into the store."""
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY.replace("budget = 10", "budget = 60"))
    db = tmp_path / "r.db"
    proc = subprocess.Popen([sys.executable, "-m", "stlopt.cli", "study", str(spec), "--db",
                             str(db), "--workers", "2", "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not (db.exists() and _evaluations(db) > 0):
        time.sleep(0.2)
    workers = _children(proc.pid)
    assert db.exists() and _evaluations(db) > 0 and workers, "the study never started"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    deadline = time.time() + 10
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.2)
    alive = [w for w in workers if Path(f"/proc/{w}/stat").exists()
             and Path(f"/proc/{w}/stat").read_text().split()[2] != "Z"]
    assert not alive, f"workers {alive} outlived the study"
    count = _evaluations(db)
    time.sleep(1.5)
    assert _evaluations(db) == count  # nothing writes any more


def test_ray_executor_gives_the_local_evaluations(tmp_path):
    ray = pytest.importorskip("ray")
    text = TINY.replace('metrics = ["space", "new"]', 'metrics = ["new"]')
    study = study_from_toml(text)
    run_study(study, tmp_path / "local.db", workers=2, progress=False)
    try:
        result = run_study(study, tmp_path / "ray.db", executor="ray", progress=False)
    finally:
        ray.shutdown()
    assert result["failed"] == []
    assert dump(tmp_path / "ray.db") == dump(tmp_path / "local.db")


def test_a_killed_bo_run_resumes_to_the_uninterrupted_evaluations(tmp_path):
    """BO's resume replays the stored evaluations into a GP refitted from them: killed
    (SIGKILL, workers too) after its initial design, the resumed run must ask for the
    same points as a run never killed."""
    text = """
[study]
name = "bo-kill"
budget = 60
seeds = 1
metrics = ["smooth"]
optimizers = ["bo"]

[optimizer.bo]
n_init = 5
num_restarts = 2
raw_samples = 64
"""
    spec = tmp_path / "bo.toml"
    spec.write_text(text)
    clean = tmp_path / "clean.db"
    assert run_study(study_from_toml(text), clean, workers=1, progress=False)["failed"] == []
    killed = tmp_path / "killed.db"
    cmd = [sys.executable, "-m", "stlopt.cli", "study", str(spec), "--db", str(killed),
           "--workers", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not (killed.exists() and _evaluations(killed) >= 8):
        time.sleep(0.01)  # a BO suggestion takes ~0.02 s: poll faster than that
    assert proc.poll() is None, "the run finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    part = _evaluations(killed)
    assert 8 <= part < 60
    final = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert final.returncode == 0, final.stderr
    assert dump(killed) == dump(clean)


def test_study_workers_run_with_one_thread_each(tmp_path):
    """Before: the thread variables were set after numpy had loaded its BLAS, so they did
    not hold in the workers. Checked in a worker started the way a study starts them."""
    import concurrent.futures as cf
    import multiprocessing as mp

    from stlopt.study import execute as runner

    runner.single_thread()  # as run_study does before it starts its pool
    with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"),
                                initializer=runner._worker_init,
                                initargs=(os.getpid(), str(tmp_path / "r.db"))) as pool:
        threads = pool.submit(runner.worker_threads).result(timeout=120)
    assert threads and all(n == 1 for n in threads.values()), threads


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_a_killed_worker_costs_its_run_a_retry_not_the_study(tmp_path):
    """Before: SIGKILL to one pool worker stopped the whole study with BrokenProcessPool."""
    text = TINY.replace("budget = 10", "budget = 40")
    spec = tmp_path / "tiny.toml"
    spec.write_text(text)
    clean = tmp_path / "clean.db"
    run_study(study_from_toml(text), clean, workers=2, progress=False)
    db = tmp_path / "r.db"
    proc = subprocess.Popen([sys.executable, "-m", "stlopt.cli", "study", str(spec), "--db",
                             str(db), "--workers", "2", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not (db.exists() and _evaluations(db) > 5):
        time.sleep(0.1)
    workers = sorted(_children(proc.pid))
    assert workers, "the study never started its workers"
    os.kill(workers[-1], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "a worker process died" in err
    assert dump(db) == dump(clean)


def test_gradient_runs_draw_their_noise_from_the_run_seed(tmp_path):
    """Before: gradient runs evaluated with seed=None, so a noisy task gave other values
    every time the same run was made."""
    from stlopt.study import RunConfig, run_optimization
    from stlopt.tasks import paper_task
    from stlopt.tasks.files import task_from_toml

    noisy = task_from_toml(paper_task().text.replace("noise = 0.0", "noise = 0.5"))
    runs = [run_optimization(RunConfig(noisy, "smooth", "gradient", seed=s, budget=3))
            for s in (0, 0, 1)]
    values = [[e.value for e in r.evaluations] for r in runs]
    assert values[0] == values[1] and values[0] != values[2]
