"""Chunked evaluation of logs on disk (`stlopt.logs.chunked`): equal to the in-memory value.

Random formulas (every operator, until and release included, nested windows) on random
logs, in chunks far smaller than the horizon and larger than the log: the written signal
must equal ``robustness(..., at="all")`` bit for bit for space robustness (min / max only)
and to 1e-12 for the smooth metrics, and the summary must equal the in-memory value at
t0 and the extremes over the complete samples.
"""

from __future__ import annotations

import random
import tracemalloc

import numpy as np
import pytest

import stlopt
from stlopt.errors import EvaluationError, HorizonError, TraceError, UnknownChannelError
from stlopt.logs.chunked import evaluate_log
from stlopt.logs.sources import NpySource
from stlopt.properties.generate import (
    random_formula,
    random_mixed_formula,
    random_trace_arrays,
)
from stlopt.semantics.evaluator import horizon_samples


def _save_structured(path, t, **cols):
    rec = np.zeros(t.size, dtype=[("t", "<f8")] + [(k, "<f8") for k in cols])
    rec["t"] = t
    for k, v in cols.items():
        rec[k] = v
    np.save(path, rec)
    return path


def _in_memory(f, t, cols, metric="space", **params):
    trace = stlopt.Trace.from_samples(t, **cols)
    sig = stlopt.robustness(f, trace, metric, at="all", **params)
    return trace, np.asarray(sig.values), sig.n_complete


@pytest.mark.parametrize("seed", range(4))
def test_space_signal_equals_in_memory_bit_for_bit(tmp_path, seed):
    rng = random.Random(seed)
    nrng = np.random.default_rng(seed)
    for i in range(12):
        dt = 0.1
        f = random_formula(rng, depth=3, dt=dt)
        T = int(nrng.integers(40, 400))
        cols = random_trace_arrays(nrng, T)
        t = 100.0 + dt * np.arange(T)
        H = horizon_samples(f, dt)
        if T - 1 < H:
            with pytest.raises(HorizonError):
                evaluate_log(f, {"t": t, **cols})
            continue
        trace, ref, n_complete = _in_memory(f, t, cols)
        path = _save_structured(tmp_path / f"log{i}.npy", t, **cols)
        for chunk in (3, 7, max(1, H // 2), 64, 10_000):
            out = tmp_path / f"sig{i}_{chunk}.npy"
            r = evaluate_log(f, path, chunk=chunk, out=out, progress=False)
            got = np.load(out)
            text = stlopt.to_text(f)
            np.testing.assert_array_equal(got, ref, err_msg=f"{text} chunk={chunk}")
            assert r.samples == T and r.complete == n_complete
            assert r.robustness == float(stlopt.robustness(f, trace))
            assert r.satisfied == bool(stlopt.satisfied(f, trace))
            assert r.min == ref[:n_complete].min() and r.max == ref[:n_complete].max()
            assert r.t_min == pytest.approx(100.0 + dt * int(np.argmin(ref[:n_complete])))
            assert r.t_max == pytest.approx(100.0 + dt * int(np.argmax(ref[:n_complete])))


@pytest.mark.parametrize("metric", ["space", "lse"])
def test_past_time_reads_the_chunk_before(metric):
    """Past-time operators read rows before each chunk: a chunk must carry them (a
    chunk that started at its own first row clipped O / H / S there, silently)."""
    rng, nrng = random.Random(11), np.random.default_rng(11)
    done = 0
    while done < 10:
        f = random_mixed_formula(rng, 3, 0.1)
        T = int(nrng.integers(60, 300))
        if horizon_samples(f, 0.1) > T - 1 or not stlopt.METRICS[metric].accepts(f):
            continue
        cols = random_trace_arrays(nrng, T)
        trace = stlopt.Trace.from_arrays(dt=0.1, **cols)
        ref = np.asarray(stlopt.robustness(f, trace, metric, at="all").values)
        n = T - horizon_samples(f, 0.1)
        for chunk in (3, 16, 10_000):
            r = evaluate_log(f, cols, metric, dt=0.1, chunk=chunk, progress=False)
            text = f"{stlopt.to_text(f)} chunk={chunk}"
            if metric == "space":
                assert (r.min, r.max) == (ref[:n].min(), ref[:n].max()), text
            else:
                np.testing.assert_allclose([r.min, r.max], [ref[:n].min(), ref[:n].max()],
                                           rtol=1e-12, atol=1e-12, err_msg=text)
        done += 1
    fixed = {"x": np.r_[np.zeros(50), 2.0, np.zeros(49)]}
    r = evaluate_log("O[0, 3] x > 1", fixed, dt=0.1, chunk=10, progress=False)
    assert r.max == 1.0 and r.t_max == pytest.approx(5.0)  # a chunk's start sees row 50


@pytest.mark.parametrize("metric,params", [("lse", {}), ("smooth", {}), ("new", {}),
                                           ("agm", {}), ("avg", {})])
def test_windowed_metrics_equal_in_memory(metric, params):
    rng = random.Random(1)
    nrng = np.random.default_rng(1)
    bounds = {c: (-20.0, 20.0) for c in ("x", "y", "z")}
    done = 0
    while done < 6:
        f = random_formula(rng, depth=2, dt=0.5)
        if not stlopt.METRICS[metric].accepts(f):
            continue
        T = int(nrng.integers(30, 200))
        cols = {k: np.clip(v, -19, 19) for k, v in random_trace_arrays(nrng, T).items()}
        if horizon_samples(f, 0.5) > T - 1:
            continue
        trace = stlopt.Trace.from_arrays(dt=0.5, bounds=bounds, **cols)
        ref = np.asarray(stlopt.robustness(f, trace, metric, at="all", **params).values)
        for chunk in (5, 33):
            r = evaluate_log(f, cols, metric, dt=0.5, chunk=chunk, bounds=bounds,
                             progress=False, **params)
            n = r.complete
            np.testing.assert_allclose([r.min, r.max], [ref[:n].min(), ref[:n].max()],
                                       rtol=1e-12, atol=1e-12)
            assert r.robustness == pytest.approx(float(ref[0]), rel=1e-12, abs=1e-12)
        done += 1


def test_sources_agree(tmp_path):
    nrng = np.random.default_rng(5)
    T = 5000
    t = 1.7e9 + 0.01 * np.arange(T)  # epoch stamps at 100 Hz
    x, y = np.cumsum(nrng.normal(0, 0.1, T)), np.sin(np.arange(T) / 50)
    f = stlopt.parse("G[0,0.5] (x < 3 | F[0,0.2] y > 0.5)")
    ref = evaluate_log(f, {"t": t, "x": x, "y": y}, chunk=333, progress=False)
    structured = _save_structured(tmp_path / "rec.npy", t, x=x, y=y)
    folder = tmp_path / "cols"
    folder.mkdir()
    np.save(folder / "time.npy", t)
    np.save(folder / "x.npy", x)
    np.save(folder / "y.npy", y)
    mm = np.load(structured, mmap_mode="r")
    for log in (structured, folder, {"t": mm["t"], "x": mm["x"], "y": mm["y"]}):
        got = evaluate_log(f, log, chunk=1000, progress=False)
        assert (got.robustness, got.min, got.max, got.t_min) == (
            ref.robustness, ref.min, ref.max, ref.t_min)
    trace = stlopt.Trace.from_samples(t, x=x, y=y)
    sig = np.asarray(stlopt.robustness(f, trace, at="all").values)
    assert ref.min == sig[: ref.complete].min()
    assert ref.t0 == 1.7e9


def test_log_without_time_column_takes_dt(tmp_path):
    x = np.array([0.0, 1, 2, 3, -1, 2])
    f = stlopt.parse("F[0,0.2] x > 1.5")
    r = evaluate_log(f, {"x": x}, dt=0.1, t0=5.0, chunk=2, progress=False)
    # F[0,0.2] reads 3 samples: max(0,1,2) - 1.5, ... over the complete samples 0..3
    assert r.robustness == 0.5
    assert (r.min, r.t_min, r.max) == (0.5, 5.0, 1.5)
    assert r.complete == 4
    with pytest.raises(TraceError, match="no time column"):
        evaluate_log(f, {"x": x})


def test_progress_bar_on_stderr(capsys):
    evaluate_log("x > 0", {"x": np.ones(1000)}, dt=0.01, chunk=100, progress=True)
    err = capsys.readouterr().err
    assert "1.00k/1.00k" in err and "sample" in err


def test_memory_is_one_chunk_not_the_log(tmp_path):
    """A 2e6-row, two-channel log (48 MB with its stamps) in chunks of 2^15 rows: the
    Python-side peak (numpy reports its buffers to tracemalloc) stays a few MB."""
    T = 2_000_000
    folder = tmp_path / "big"
    folder.mkdir()
    np.save(folder / "t.npy", 0.001 * np.arange(T))
    np.save(folder / "x.npy", np.sin(np.arange(T) / 1000.0))
    np.save(folder / "y.npy", np.cos(np.arange(T) / 1000.0))
    f = stlopt.parse("G[0,0.05] (x > -0.99 | F[0,0.02] y > 0)")
    tracemalloc.start()
    try:
        r = evaluate_log(f, folder, chunk=1 << 15, progress=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8e6, peak
    assert r.samples == T and r.complete == T - 70  # G reads 50 samples ahead, F 20 more
    x = np.sin(np.arange(T) / 1000.0)
    y = np.cos(np.arange(T) / 1000.0)
    sig = np.asarray(stlopt.robustness(f, stlopt.Trace.from_arrays(dt=0.001, x=x, y=y),
                                       at="all").values)
    assert r.min == sig[: r.complete].min()


# ------------------------------------------------------------------ bad input
def test_bad_logs_name_file_and_row(tmp_path):
    f = stlopt.parse("F[0,0.2] x > 0")
    t = 0.1 * np.arange(50)
    x = np.zeros(50)

    dup = t.copy()
    dup[31] = dup[30]
    p = _save_structured(tmp_path / "dup.npy", dup, x=x)
    with pytest.raises(TraceError, match=r"dup\.npy: row 31: the time stamp .* repeats"):
        evaluate_log(f, p, chunk=8, progress=False)
    back = t.copy()
    back[17] = 0.5
    p = _save_structured(tmp_path / "back.npy", back, x=x)
    with pytest.raises(TraceError, match=r"back\.npy: row 17: .* is before the previous"):
        evaluate_log(f, p, chunk=8, progress=False)
    jitter = t.copy()
    jitter[20] += 0.03
    p = _save_structured(tmp_path / "jit.npy", jitter, x=x)
    with pytest.raises(TraceError, match=r"jit\.npy: row 20: the time step .*interpolation"):
        evaluate_log(f, p, chunk=8, progress=False)
    nan = x.copy()
    nan[44] = np.nan
    p = _save_structured(tmp_path / "nan.npy", t, x=nan)
    with pytest.raises(TraceError, match=r"nan\.npy: row 44: column 'x' holds nan"):
        evaluate_log(f, p, chunk=8, progress=False)

    p = _save_structured(tmp_path / "cut.npy", t, x=x)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) - 100])  # 100 bytes of the 800-byte body gone
    with pytest.raises(TraceError, match=r"cut\.npy: truncated: its header says 50 rows, "
                                         r"the file holds 43"):
        NpySource(p)

    rec = np.zeros(5, dtype=[("t", "<f8"), ("x", "U3")])
    np.save(tmp_path / "text.npy", rec)
    with pytest.raises(TraceError, match=r"text\.npy: column 'x' is not numeric"):
        evaluate_log(f, tmp_path / "text.npy")
    np.save(tmp_path / "plain.npy", np.zeros((5, 2)))
    with pytest.raises(TraceError, match=r"plain\.npy: .*no column names"):
        evaluate_log(f, tmp_path / "plain.npy")
    (tmp_path / "junk.npy").write_bytes(b"not an array")
    with pytest.raises(TraceError, match=r"junk\.npy: not a \.npy file"):
        evaluate_log(f, tmp_path / "junk.npy")
    with pytest.raises(TraceError, match="no such file"):
        evaluate_log(f, tmp_path / "missing.npy")

    p = _save_structured(tmp_path / "ok.npy", t, x=x)
    with pytest.raises(UnknownChannelError, match=r"ok\.npy: no channel 'xx'.*did you mean"):
        evaluate_log("xx > 0", p)
    with pytest.raises(EvaluationError, match="'time' cannot be evaluated in chunks"):
        evaluate_log(f, p, "time")
    with pytest.raises(HorizonError, match=r"ok\.npy: the log ends at 4\.9 s"):
        evaluate_log("F[0,10] x > 0", p)
    with pytest.raises(EvaluationError, match=r"ok\.npy: rows 0\.\.49: .*not finite"):
        evaluate_log("x / x > 0", p, progress=False)


def test_parquet_equals_in_memory(tmp_path):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    nrng = np.random.default_rng(9)
    T = 3000
    t = 0.02 * np.arange(T)
    x, y = np.cumsum(nrng.normal(0, 0.2, T)), nrng.normal(0, 1, T)
    path = tmp_path / "log.parquet"
    pq.write_table(pa.table({"time": t, "x": x, "y": y.astype(np.float32)}), path,
                   row_group_size=700)
    f = stlopt.parse("G[0,1] (x < 2 | F[0.1,0.3] y > 1) & (x > -5 U[0,0.5] y < 0)")
    out = tmp_path / "sig.npy"
    r = evaluate_log(f, path, chunk=256, out=out, progress=False)
    trace, ref, n_complete = _in_memory(f, t, {"x": x, "y": y.astype(np.float32).astype(float)})
    np.testing.assert_array_equal(np.load(out), ref)
    assert r.robustness == float(stlopt.robustness(f, trace))
    assert r.min == ref[:n_complete].min() and r.complete == n_complete

    holes = tmp_path / "holes.parquet"
    xs = pa.array([float(v) for v in x[:57]] + [None] + [0.0] * 42)
    pq.write_table(pa.table({"t": t[:100], "x": xs}), holes, row_group_size=30)
    with pytest.raises(TraceError, match=r"holes\.parquet: column 'x' is empty at row 57"):
        evaluate_log("x > 0", holes, chunk=16, progress=False)
    text = tmp_path / "text.parquet"
    pq.write_table(pa.table({"t": t[:3], "x": ["a", "b", "c"]}), text)
    with pytest.raises(TraceError, match=r"text\.parquet: column 'x' is not numeric"):
        evaluate_log("x > 0", text)
    cut = tmp_path / "cut.parquet"
    cut.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(TraceError, match=r"cut\.parquet: not a readable Parquet file"):
        evaluate_log("x > 0", cut)


def test_csv_streamed_equals_in_memory(tmp_path):
    """A CSV in chunks (streamed row by row) equals Trace.from_csv, epoch stamps included:
    both read the stamps as exact decimal differences from the first."""
    rng = np.random.default_rng(4)
    T = 700
    x, y = np.round(rng.normal(0, 1, T), 4), np.round(rng.normal(0, 1, T), 4)
    lines = ["time,x,y"] + [f"{1700000000 + k / 100:.2f},{x[k]},{y[k]}" for k in range(T)]
    path = tmp_path / "epoch.csv"
    path.write_text("\n".join(lines) + "\n\n")  # a trailing blank line, skipped
    f = stlopt.parse("G[0,0.5] (x < 1.5 | F[0,0.2] y > 0) & (x > -3 U[0,0.3] y < 1)")
    trace = stlopt.Trace.from_csv(path)
    ref = np.asarray(stlopt.robustness(f, trace, at="all").values)
    out = tmp_path / "sig.npy"
    r = evaluate_log(f, path, chunk=64, out=out, progress=False)
    np.testing.assert_array_equal(np.load(out), ref)
    assert (r.t0, r.dt, r.samples) == (trace.t0, trace.dt, T)
    assert r.t_min == trace.t0 + int(np.argmin(ref[: r.complete])) * trace.dt

    bad = list(lines)
    bad[300] = f"{1700000000 + 299 / 100:.2f},oops,0"
    (tmp_path / "bad.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(TraceError, match=r"bad\.csv:301: column 'x' holds 'oops'"):
        evaluate_log(f, tmp_path / "bad.csv", chunk=64, progress=False)
    (tmp_path / "cut.csv").write_text("\n".join(lines)[:-12])  # the last row cut off
    with pytest.raises(TraceError, match=r"cut\.csv:701: 2 fields, but the header has 3"):
        evaluate_log(f, tmp_path / "cut.csv", progress=False)
    (tmp_path / "cut2.csv").write_text("\n".join(lines[:-1]) + "\n17000000:")
    with pytest.raises(TraceError, match=r"cut2\.csv:701: the last row's time stamp is not "
                                         r"a number \('17000000:'\)"):
        evaluate_log(f, tmp_path / "cut2.csv", progress=False)


def test_a_past_longer_than_a_chunk_reads_the_log_whole():
    """``O[0, 1e9]`` (once, ever) looks back further than any chunk: each chunk would
    re-read every row before it (quadratic time, the whole log in memory); the log is
    read in one piece instead, with a warning that says so."""
    x = np.random.default_rng(3).normal(size=500)
    trace = stlopt.Trace.from_arrays(dt=0.1, x=x)
    ref = np.asarray(stlopt.robustness("O[0, 1e9] x > 2", trace, at="all").values)
    with pytest.warns(UserWarning, match="looks back 500 rows"):
        r = evaluate_log("O[0, 1e9] x > 2", {"x": x}, dt=0.1, chunk=40, progress=False)
    assert (r.min, r.max) == (ref.min(), ref.max())
