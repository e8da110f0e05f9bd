"""Many logs (`stlopt.logs.evaluate_logs`): one row per log, equal to evaluating each alone;
a bad log is a row with its error; a results file resumes a run."""

from __future__ import annotations

import json

import numpy as np
import pytest

import stlopt
from stlopt.errors import EvaluationError, TraceError
from stlopt.logs import Log, evaluate_file, evaluate_logs

SPEC = "G[0,0.3] (x < 2 | F[0,0.1] y > 0)"


def _csv(path, t, **cols):
    lines = ["t," + ",".join(cols)]
    for k, tk in enumerate(t):
        lines.append(f"{tk!r}," + ",".join(repr(float(v[k])) for v in cols.values()))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def fleet(tmp_path):
    rng = np.random.default_rng(3)
    logs = tmp_path / "logs"
    logs.mkdir()
    for i in range(4):
        T = 50 + 10 * i
        _csv(logs / f"run{i}.csv", [round(0.01 * k, 2) for k in range(T)],
             x=np.round(rng.normal(1, 1, T), 3), y=np.round(rng.normal(0, 1, T), 3))
    bad = (logs / "run1.csv").read_text().splitlines()
    bad[8] = bad[7]  # a repeated row: line 9 repeats line 8's stamp
    (logs / "run9.csv").write_text("\n".join(bad) + "\n")
    return logs


def test_rows_equal_each_log_alone(fleet):
    rows = evaluate_logs(SPEC, [str(fleet / "*.csv")], jobs=1, progress=False)
    assert [r["log"] for r in rows] == [str(fleet / f"run{i}.csv") for i in (0, 1, 2, 3, 9)]
    for r in rows[:4]:
        trace = stlopt.Trace.from_csv(r["log"])
        sig = np.asarray(stlopt.robustness(SPEC, trace, at="all").values)
        n = trace.T - 40  # the horizon, 0.4 s
        assert r["error"] is None
        assert r["robustness"] == float(stlopt.robustness(SPEC, trace))
        assert r["satisfied"] == bool(stlopt.satisfied(SPEC, trace))
        assert (r["min"], r["max"], r["samples"]) == (sig[:n].min(), sig[:n].max(), trace.T)
        assert r["t_min"] == pytest.approx(0.01 * int(np.argmin(sig[:n])))
    assert rows[4]["robustness"] is None
    assert "run9.csv:9: the time stamp 0.06 repeats" in rows[4]["error"]


def test_process_pool_gives_the_same_rows(fleet):
    one = evaluate_logs(SPEC, [fleet / "run0.csv", fleet / "run2.csv", fleet / "run9.csv"],
                        jobs=1, progress=False)
    two = evaluate_logs(SPEC, [fleet / "run0.csv", fleet / "run2.csv", fleet / "run9.csv"],
                        jobs=2, progress=False)
    assert one == two


def test_results_file_resumes(fleet, tmp_path):
    out = tmp_path / "rows.jsonl"
    seen: list[str] = []
    first = evaluate_logs(SPEC, [str(fleet / "*.csv")], jobs=1, results=out, progress=False,
                          on_row=lambda r: seen.append(r["log"]))
    assert len(seen) == 5 and len(out.read_text().splitlines()) == 5
    seen.clear()
    again = evaluate_logs(SPEC, [str(fleet / "*.csv")], jobs=1, results=out, progress=False,
                          on_row=lambda r: seen.append(r["log"]))
    assert again == first
    assert seen == [str(fleet / "run9.csv")]  # only the failed log is tried again
    seen.clear()
    # a run killed mid-write leaves half a line: ignored, the log is evaluated again
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:2]) + "\n" + lines[2][:20])
    evaluate_logs(SPEC, [str(fleet / "*.csv")], jobs=1, results=out, progress=False,
                  on_row=lambda r: seen.append(r["log"]))
    assert sorted(seen) == sorted({r["log"] for r in first} -
                                  {json.loads(x)["log"] for x in lines[:2]})
    seen.clear()
    # another specification does not reuse the rows
    evaluate_logs("x < 5", [str(fleet / "run0.csv")], jobs=1, results=out, progress=False,
                  on_row=lambda r: seen.append(r["log"]))
    assert seen == [str(fleet / "run0.csv")]


def test_kinds_and_interpolation(tmp_path):
    # a multi-rate CSV: y has its own stamps (empty cells); dense time reads it as is
    path = tmp_path / "multi.csv"
    path.write_text("t,x,y\n0,0,1\n0.1,1,\n0.2,3,2\n0.3,2,\n0.5,-1,0\n")
    with pytest.raises(TraceError, match="empty cells"):
        evaluate_file("x > y", path)
    # held, x - y is -1 on [0, .1), 0 on [.1, .2), 1 on [.2, .3), 0 on [.3, .5), -1 at .5
    r = evaluate_file("F[0,0.25] x > y", path, interpolation="hold")
    assert (r.robustness, r.min, r.max) == (1.0, 1.0, 1.0)  # every window meets [.2, .3)
    r = evaluate_file("G[0,0.25] x > y", path, interpolation="hold")
    assert (r.robustness, r.min, r.t_min) == (-1.0, -1.0, 0.0)
    assert (r.max, r.t_max) == (0.0, 0.1)  # [.1, .35] holds 0, 1, 0; from .25 on, the -1
    lin = evaluate_file("x > y", path, interpolation="linear")
    log = Log.read(path)
    sig = log.signal("x > y", interpolation="linear")
    assert lin.min == sig.v.min() and lin.robustness == -1.0
    assert lin.min == pytest.approx(-1.0)  # x - y: -1, -0.5, 1, 1, -1 at the stamps
    with pytest.raises(EvaluationError, match="space robustness only"):
        evaluate_file("x > y", path, "lse", interpolation="hold")
    npy = tmp_path / "u.npy"
    rec = np.zeros(50, dtype=[("t", "<f8"), ("x", "<f8")])
    rec["t"] = 0.1 * np.arange(50)
    rec["x"] = np.sin(np.arange(50))
    np.save(npy, rec)
    r = evaluate_file("F[0,0.5] x > 0", npy)
    trace = stlopt.Trace.from_samples(rec["t"], x=rec["x"])
    assert r.robustness == float(stlopt.robustness("F[0,0.5] x > 0", trace))
    (tmp_path / "multi.csv.gz").write_bytes(b"")
    with pytest.raises(TraceError, match="not a log stlopt reads"):
        evaluate_file("x > 0", tmp_path / "multi.csv.gz")
    with pytest.raises(TraceError, match="no log matches"):
        evaluate_logs("x > 0", [str(tmp_path / "nothing*.csv")])


def test_ray_executor_gives_the_local_rows(fleet):
    pytest.importorskip("ray")
    logs = [fleet / "run0.csv", fleet / "run9.csv"]
    local = evaluate_logs(SPEC, logs, jobs=1, progress=False)
    assert evaluate_logs(SPEC, logs, executor="ray", progress=False) == local
    with pytest.raises(EvaluationError, match="unknown executor 'dask'"):
        evaluate_logs(SPEC, logs, executor="dask")


def test_a_dead_worker_is_a_row_not_the_end(fleet, monkeypatch):
    """A worker killed mid-log (the kernel's OOM killer, say) breaks the pool: every log
    still pending gets a row saying so, and the run returns."""
    import concurrent.futures as cf

    from stlopt.logs import batch

    class Dying:
        def __init__(self, *a, **k):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, fn, *args):
            fut = cf.Future()
            if args[1].endswith("run2.csv"):
                fut.set_exception(cf.process.BrokenProcessPool("a child process terminated"))
            else:
                fut.set_result(fn(*args))
            return fut

    monkeypatch.setattr(batch, "ProcessPoolExecutor", Dying)
    rows = evaluate_logs(SPEC, [fleet / "run0.csv", fleet / "run2.csv"], jobs=2,
                         progress=False)
    assert rows[0]["error"] is None
    assert rows[1]["error"] == ("the worker evaluating it died (BrokenProcessPool: a child "
                                "process terminated)")
