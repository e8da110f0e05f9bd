"""``stlopt eval`` on robot logs: .npy in chunks, --interpolation, many logs (one row
each, exit code 1 when one failed), and the usage errors of the new flags."""

from __future__ import annotations

import json

import numpy as np
import pytest

import stlopt
from stlopt.cli import main


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def _npy(path, T=400, dt=0.01):
    rec = np.zeros(T, dtype=[("t", "<f8"), ("x", "<f8"), ("y", "<f8")])
    rec["t"] = dt * np.arange(T)
    rec["x"] = np.sin(np.arange(T) / 20.0)
    rec["y"] = np.cos(np.arange(T) / 30.0)
    np.save(path, rec)
    return rec


def test_eval_npy_in_chunks(tmp_path, capsys):
    rec = _npy(tmp_path / "log.npy")
    spec = "G[0,0.5] (x < 0.9 | F[0,0.2] y > 0)"
    code, out, err = _run(capsys, "eval", spec, str(tmp_path / "log.npy"), "--chunk", "37",
                          "--json")
    assert code == 0, err
    r = json.loads(out)
    trace = stlopt.Trace.from_samples(rec["t"], x=rec["x"], y=rec["y"])
    sig = np.asarray(stlopt.robustness(spec, trace, at="all").values)
    n = 400 - 70
    assert r["metrics"]["space"]["robustness"] == float(stlopt.robustness(spec, trace))
    assert r["metrics"]["space"]["min"] == sig[:n].min()
    assert r["satisfied"] == bool(stlopt.satisfied(spec, trace))
    assert (r["samples"], r["complete_samples"], r["at"]) == (400, n, 0.0)
    code, out, _ = _run(capsys, "eval", spec, str(tmp_path / "log.npy"), "--at", "all",
                        "--out", str(tmp_path / "sig.npy"))
    assert code == 0
    np.testing.assert_array_equal(np.load(tmp_path / "sig.npy"), sig)
    code, out, _ = _run(capsys, "eval", spec, str(tmp_path / "log.npy"))
    assert "min over the log" in out and "400 samples" in out


def test_eval_interpolation(tmp_path, capsys):
    path = tmp_path / "multi.csv"
    path.write_text("t,x,y\n0,0,1\n0.1,1,\n0.2,3,2\n0.3,2,\n0.5,-1,0\n")
    code, _, err = _run(capsys, "eval", "x > y", str(path))
    assert code == 1 and "--interpolation hold|linear" in err  # the CLI's words
    code, out, err = _run(capsys, "eval", "F[0,0.25] x > y", str(path), "--interpolation",
                          "hold", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["metrics"]["space"]["robustness"] == 1.0 and r["interpolation"] == "hold"
    code, out, _ = _run(capsys, "eval", "x > y", str(path), "--interpolation", "linear",
                        "--json")
    assert json.loads(out)["metrics"]["space"]["robustness"] == -1.0
    code, _, err = _run(capsys, "eval", "x > y", str(path), "--interpolation", "linear",
                        "--resample", "0.1")
    assert code == 1 and "give one" in err
    code, _, err = _run(capsys, "eval", "x > y", str(path), "--interpolation", "hold",
                        "--metric", "lse")
    assert code == 1 and "space robustness only" in err


def test_eval_many_logs(tmp_path, capsys):
    for i in range(3):
        _npy(tmp_path / f"run{i}.npy", T=300 + 50 * i)
    (tmp_path / "run3.npy").write_bytes(b"\x93NUMPY broken")
    spec = "G[0,0.5] x < 0.99"
    code, out, err = _run(capsys, "eval", spec, str(tmp_path / "run*.npy"), "--jobs", "1",
                          "--results", str(tmp_path / "rows.jsonl"), "--json")
    assert code == 1  # one log failed: the rows are printed, the exit code says so
    r = json.loads(out)
    assert [row["log"] for row in r["logs"]] == [str(tmp_path / f"run{i}.npy")
                                                 for i in range(4)]
    assert r["failed"] == 1 and "run3.npy" in r["logs"][3]["error"]
    for row in r["logs"][:3]:
        alone = stlopt.logs.evaluate_file(spec, row["log"])
        assert (row["robustness"], row["min"]) == (alone.robustness, alone.min)
    assert len((tmp_path / "rows.jsonl").read_text().splitlines()) == 4
    # unquoted, the shell expands the glob: several paths are many logs too
    code, out, _ = _run(capsys, "eval", spec, str(tmp_path / "run0.npy"),
                        str(tmp_path / "run1.npy"))
    assert code == 0 and "2 logs, 0 failed" in out
    code, _, err = _run(capsys, "eval", spec, str(tmp_path / "none*.csv"))
    assert code == 1 and "no log matches" in err
    code, _, err = _run(capsys, "eval", spec, str(tmp_path / "run0.npy"), "--jobs", "2")
    assert code == 1 and "many logs" in err
    code, _, err = _run(capsys, "eval", spec, str(tmp_path / "run*.npy"), "--at", "1")
    assert code == 1 and "--at is for one log" in err


def test_eval_bag(tmp_path, capsys):
    pytest.importorskip("mcap_ros2")
    from mcap_ros2.writer import Writer

    bag = tmp_path / "b.mcap"
    with bag.open("wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z")
        for i, x in enumerate([0.0, 2.0, 1.0, -1.0]):
            w.write_message(topic="/p", schema=schema, message={"x": x, "y": 0.0, "z": 0.0},
                            log_time=10**9 + i * 10**8, publish_time=0)
        w.finish()
    code, out, err = _run(capsys, "eval", "F[0,0.1] px > 1", str(bag), "--channel",
                          "px=/p.x", "--json")
    assert code == 0, err
    assert json.loads(out)["metrics"]["space"]["robustness"] == 1.0  # x = 2 at 0.1
    code, out, _ = _run(capsys, "eval", "F[0,0.1] p__x > 1", str(bag), "--json")
    assert json.loads(out)["metrics"]["space"]["robustness"] == 1.0
    code, _, err = _run(capsys, "eval", "F[0,0.1] px > 1", str(bag), "--channel", "px=/q.x")
    assert code == 1 and "no topic '/q'" in err
    (tmp_path / "a.csv").write_text("t,px\n0,1\n1,2\n")
    code, _, err = _run(capsys, "eval", "px > 1", str(tmp_path / "a.csv"), "--channel",
                        "px=/p.x")
    assert code == 1 and "--channel and --stamp are for bags" in err


def test_eval_csv_with_chunk_equals_default(tmp_path, capsys):
    rng = np.random.default_rng(2)
    T = 300
    rows = [f"{0.01 * k:.2f},{v:.4f}" for k, v in enumerate(rng.normal(0, 1, T))]
    (tmp_path / "a.csv").write_text("t,x\n" + "\n".join(rows) + "\n")
    spec = "G[0,0.4] F[0,0.1] x > -1"
    _, plain, _ = _run(capsys, "eval", spec, str(tmp_path / "a.csv"), "--json")
    code, chunked, err = _run(capsys, "eval", spec, str(tmp_path / "a.csv"), "--chunk", "50",
                              "--json")
    assert code == 0, err
    a, b = json.loads(plain), json.loads(chunked)
    assert a["metrics"]["space"]["robustness"] == b["metrics"]["space"]["robustness"]
    assert (a["satisfied"], a["samples"], a["at"]) == (b["satisfied"], b["samples"], b["at"])


def test_eval_dense_at_a_time_and_all(tmp_path, capsys):
    path = tmp_path / "multi.csv"
    path.write_text("t,x,y\n0,0,1\n0.1,1,\n0.2,3,2\n0.3,2,\n0.5,-1,0\n")
    code, out, err = _run(capsys, "eval", "x > y", str(path), "--interpolation", "linear",
                          "--at", "0.25", "--json")
    assert code == 0, err
    # x(0.25) = 2.5, y(0.25) = 2 - (0.05 / 0.3) * 2
    assert json.loads(out)["metrics"]["space"]["robustness"] == pytest.approx(
        2.5 - (2 - 0.05 / 0.3 * 2))
    code, out, _ = _run(capsys, "eval", "G[0,0.25] x > y", str(path), "--interpolation",
                        "hold", "--at", "all")
    assert out.splitlines() == ["t,space", "0,-1", "0.1,0", "0.25,-1"]
    code, out, _ = _run(capsys, "eval", "x > y", str(path), "--interpolation", "hold",
                        "--at", "all", "--out", str(tmp_path / "sig.csv"))
    assert code == 0 and (tmp_path / "sig.csv").read_text().startswith("t,space\n0,-1\n")
    code, _, err = _run(capsys, "eval", "x > y", str(path), "--interpolation", "hold",
                        "--at", "0.1", "--metric", "lse")
    assert code == 1 and "space robustness only" in err


def test_eval_reading_per_channel(tmp_path, capsys):
    # speed linear 0 -> 2 over [0, 1]; gear held: 1, then 3 from 0.5
    (tmp_path / "car.csv").write_text("t,speed,gear\n0,0,1\n0.5,,3\n1,2,\n")
    spec = "F[0,0.5] speed - gear > 0"
    code, out, err = _run(capsys, "eval", spec, str(tmp_path / "car.csv"), "--interpolation",
                          "linear,gear=hold", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["metrics"]["space"]["robustness"] == pytest.approx(0.0)  # the left limit at .5
    assert r["interpolation"] == "linear,gear=hold"
    code, out, _ = _run(capsys, "eval", spec, str(tmp_path / "car.csv"), "--interpolation",
                        "linear", "--json")  # gear linear too: 1 -> 3 over [0, .5]
    # speed - gear = 2t - (1 + 4t), largest at t = 0
    assert json.loads(out)["metrics"]["space"]["robustness"] == pytest.approx(-1.0)
    for bad in ("cubic", "linear,gear=", "gear=hold,gear=linear"):
        code, _, err = _run(capsys, "eval", spec, str(tmp_path / "car.csv"),
                            "--interpolation", bad)
        assert code == 1 and "--interpolation takes hold, linear" in err, bad
