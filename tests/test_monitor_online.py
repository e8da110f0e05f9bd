"""The compiled monitor with past-time operators, bad input, and `held` on long horizons.

Past-time values are known at once online; every value the monitor gives equals the
offline signal's (space robustness: the same float, the streaming route being a
compiled min / max program), and a refused update changes nothing.
"""

from __future__ import annotations

import random
import time

import numpy as np
import pytest

import stlopt
from stlopt.errors import EvaluationError
from stlopt.monitor import Monitor, MonitorError
from stlopt.properties.generate import random_mixed_formula, random_trace_arrays
from stlopt.stl.ast import (
    Formula,
)

DT = 0.5
BOUNDS = {"x": (-3.0, 3.0), "y": (-3.0, 3.0), "z": (-3.0, 3.0)}


def mixed_formula(rng: random.Random, depth: int) -> Formula:
    """Random formulas over every operator, past and future."""
    return random_mixed_formula(rng, depth, DT, duals=True)


def feed(mon: Monitor, data: dict, chunk: int) -> list:
    T = len(next(iter(data.values())))
    out = []
    for start in range(0, T, chunk):
        idx = slice(start, min(start + chunk, T))
        out += mon.update_many(t=np.arange(T)[idx] * DT, **{k: v[idx] for k, v in data.items()})
    return out


METRICS_ONLINE = [("space", {}), ("lse", {"k": 5.0}), ("smooth", {}), ("agm", {}),
                  ("new", {})]


@pytest.mark.parametrize(("metric", "params"), METRICS_ONLINE)
def test_past_and_future_online_equal_offline(metric, params):
    rng, nrng = random.Random(23), np.random.default_rng(23)
    checked = 0
    for case in range(60 if metric == "space" else 25):
        f = mixed_formula(rng, 3)
        data = {k: np.clip(v, -3, 3) for k, v in
                random_trace_arrays(nrng, int(nrng.integers(4, 40))).items()}
        tr = stlopt.Trace.from_arrays(dt=DT, bounds=BOUNDS, **data)
        try:
            sig = stlopt.robustness(f, tr, metric, at="all", **params)
        except stlopt.Error:
            continue
        want = np.asarray(sig.values)[: sig.n_complete]
        routes = ("auto", "window") if metric == "space" else ("auto",)
        for route in routes:
            for chunk in (1, 3, 1000):
                mon = Monitor(f, metric, dt=DT, bounds=BOUNDS, route=route, **params)
                got = feed(mon, data, chunk)
                assert [v.t for v in got] == list(tr.t[: sig.n_complete]), (case, f)
                values = np.array([v.value for v in got])
                if metric == "space":  # the same floats, infinities included
                    np.testing.assert_array_equal(values, want, err_msg=f"{route} {f}")
                else:
                    np.testing.assert_allclose(values, want, rtol=1e-12, atol=1e-12,
                                               err_msg=f"{route} {f}")
        checked += 1
    assert checked >= 15


def test_past_values_are_known_at_once():
    mon = Monitor("H[0, 1] x > 0 & (x > 1 S[0, 2] y > 0) & prev x < 5", dt=1.0)
    assert mon.route == "streaming" and mon.horizon == 0
    (v,) = mon.update(0.0, x=2.0, y=1.0)  # H: 2; S: y0 = 1; prev at 0: +inf
    assert (v.t, v.value, v.known_at) == (0.0, 1.0, 0.0)
    (v,) = mon.update(1.0, x=3.0, y=-1.0)  # H: min(2, 3); S: max(-1, min(1, 2)); prev 5-2
    assert v.value == 1.0
    (v,) = mon.update(2.0, x=0.5, y=-2.0)  # H: 0.5; S: max(-2, min(-1, -.5), min(1, 2, -.5))
    assert v.value == -0.5


@pytest.mark.parametrize("route", ["auto", "window"])
def test_held_with_past_operators(route):
    """`held` reads the samples the pending value's past windows reach."""
    f = stlopt.parse("F[0, 2] O[0, 3] x > 0.5")
    mon = Monitor(f, dt=1.0, route=route)
    xs = [1.0, 0.0, 0.2, 0.1, 0.3, 0.0]
    for i, x in enumerate(xs):
        mon.update(float(i), x=x)
        h = mon.held()
        e = mon.emitted
        padded = np.array(xs[: i + 1] + [xs[i]] * 4)
        want = float(stlopt.robustness(f, stlopt.Trace.from_arrays(dt=1.0, x=padded), at=e))
        assert h is not None and h.t == e and h.value == want, (i, h, want)


def snapshot(mon: Monitor) -> tuple:
    state = [mon.n, mon.emitted, mon.t0, mon._first,
             {c: b.copy() for c, b in mon._buf.items()}]
    if mon.route == "streaming":
        p = mon._prog
        state += [p.received, p.buf.copy(), p.nvals.copy(), p.widx.copy(), p.wval.copy(),
                  p.ws.copy(), p.sstate.copy(), p.ring.copy()]
    return state


def same(a: tuple, b: tuple) -> bool:
    def eq(u, v):
        if isinstance(u, dict):
            return u.keys() == v.keys() and all(eq(u[k], v[k]) for k in u)
        if isinstance(u, np.ndarray):
            return np.array_equal(u, v)
        return u == v

    return len(a) == len(b) and all(eq(u, v) for u, v in zip(a, b, strict=True))


BAD = [
    (lambda m: m.update(2.0, x=float("nan"), y=1.0), MonitorError),
    (lambda m: m.update(2.0, y=1.0), MonitorError),
    (lambda m: m.update(2.5, x=1.0, y=1.0), MonitorError),
    (lambda m: m.update(float("inf"), x=1.0, y=1.0), MonitorError),
    (lambda m: m.update(2.0, x="a", y=1.0), MonitorError),
    (lambda m: m.update(2.0, x=None, y=1.0), MonitorError),
    (lambda m: m.update_many(t=[2.0, 3.0], x=[[1.0, 2.0]], y=[1.0, 2.0]), MonitorError),
    (lambda m: m.update_many(t=[[2.0, 3.0]], x=[1.0, 2.0], y=[1.0, 2.0]), MonitorError),
    (lambda m: m.update_many(t=[2.0, 3.0], x=[1.0, 2.0], y=[1.0]), MonitorError),
    # a good first sample and a bad second: the whole chunk is refused
    (lambda m: m.update_many(t=[2.0, 3.0], x=[1.0, np.nan], y=[1.0, 2.0]), MonitorError),
    (lambda m: m.update_many(t=[2.0, 3.0], x=[1.0, 0.0], y=[1.0, 2.0]), EvaluationError),
]


@pytest.mark.parametrize("route", ["auto", "window"])
@pytest.mark.parametrize(("bad", "error"), BAD)
def test_a_refused_update_changes_nothing(route, bad, error):
    spec = "F[0, 1] (y / x > 0.5) & O[0, 2] x > y"  # x = 0 divides by zero
    mon = Monitor(spec, dt=1.0, route=route)
    ref = Monitor(spec, dt=1.0, route=route)
    for m in (mon, ref):
        m.update_many(t=[0.0, 1.0], x=[1.0, 2.0], y=[0.5, 3.0])
    before = snapshot(mon)
    with pytest.raises(error):
        bad(mon)
    assert same(snapshot(mon), before)
    # and it goes on as if the bad update had never come
    rest = {"t": [2.0, 3.0, 4.0], "x": [1.0, 2.0, 3.0], "y": [2.0, 1.0, 0.0]}
    assert mon.update_many(**rest) == ref.update_many(**rest)
    assert mon.held() == ref.held()


def test_bad_construction_is_one_clear_error():
    """Issue 27 item 8."""
    with pytest.raises(MonitorError, match=r"F\[0.1, 0.2\] holds no sample.*0.25"):
        Monitor("F[0.1,0.2] x > 0.5", dt=0.25)
    with pytest.raises(MonitorError, match=r"must be text or a stlopt\.Formula, got NoneType"):
        Monitor(None, dt=0.1)
    with pytest.raises(MonitorError, match=r"must be text or a stlopt\.Formula, got int"):
        Monitor(3, dt=0.1)
    mon = Monitor("x > 0", dt=0.1)
    with pytest.raises(MonitorError, match="channel 'x' must be a number, got 'a'"):
        mon.update(0.0, x="a")
    assert mon.n == 0 and mon.update(0.0, x=1.0)[0].value == 1.0


def test_epoch_time_stamps_are_on_the_grid():
    """Epoch seconds at 100 Hz are not exact multiples in float64; the grid check allows
    the time stamps' own rounding."""
    mon = Monitor("O[0, 0.05] x > 0", dt=0.01)
    t = 1.7e9 + np.arange(500) * 0.01
    out = mon.update_many(t=t, x=np.sin(np.arange(500)))
    assert len(out) == 500
    with pytest.raises(MonitorError, match="expected"):
        mon.update(t[-1] + 0.015, x=1.0)


@pytest.mark.parametrize("spec", ["F[0, 1e6] x > 0", "G[0, 1e300] x > 0",
                                  "F[0, 1e6] (x > 0 U[0, 1e6] G[2, 1e300] y < 1)",
                                  "F[1e6, 2e6] x > 0 | G[0, 1e5] (prev x > y)"])
def test_held_costs_what_the_samples_cost_not_the_horizon(spec):
    """Issue 27 item 11: space robustness pads only as far as a held tail can change the
    value; the value is that of the fully padded trace (checked on a short case by the
    tests above, here against the hand-known answer)."""
    mon = Monitor(spec, dt=1.0)
    xs, ys = [0.5, -1.0, 2.0, -0.5, 0.25], [0.0, 3.0, 2.0, 0.5, -1.0]
    started = time.perf_counter()
    for i in range(5):
        mon.update(float(i), x=xs[i], y=ys[i])
        h = mon.held()
        assert h is not None and h.t == 0.0
    assert time.perf_counter() - started < 5
    assert mon.memory < 200
    want = {"F[0, 1e6] x > 0": 2.0, "G[0, 1e300] x > 0": -1.0}
    if spec in want:
        assert h.value == want[spec]
    # the same value as the held trace padded in full, at a horizon one can afford
    small = spec.replace("1e300", "60").replace("2e6", "50").replace("1e6", "40").replace(
        "1e5", "30")
    ref = Monitor(small, dt=1.0)
    for i in range(5):
        ref.update(float(i), x=xs[i], y=ys[i])
    padded = {"x": np.array(xs + [xs[-1]] * 200), "y": np.array(ys + [ys[-1]] * 200)}
    full = float(stlopt.robustness(small, stlopt.Trace.from_arrays(dt=1.0, **padded)))
    assert ref.held().value == full == h.value


def test_held_under_a_counting_metric_is_refused_past_the_limit():
    mon = Monitor("F[0, 1e300] x > 0", "lse", dt=1.0)
    mon.update(0.0, x=1.0)
    with pytest.raises(MonitorError, match="held\\(\\) would pad"):
        mon.held()
    assert mon.update(1.0, x=2.0) == []  # still usable


def test_long_windows_and_mixed_chunk_sizes():
    """Rings re-laid as samples and chunk sizes grow: still the offline floats."""
    spec = ("F[30, 40] (0.6 < x < 0.7 & y > 0.1) & G[0, 150] O[5, 60] x > y - 1 & "
            "(x > 0 S[2, 90] y < 0.2) & (y > -2 U[10, 25] x < 0.3)")
    rng = np.random.default_rng(4)
    n = 3000
    x = np.round(0.5 + 0.3 * np.sin(np.arange(n) / 37.0) + rng.normal(0, 0.1, n), 3)
    y = np.round(0.2 * np.cos(np.arange(n) / 23.0) + rng.normal(0, 0.1, n), 3)
    sig = stlopt.robustness(spec, stlopt.Trace.from_arrays(dt=0.1, x=x, y=y), at="all")
    mon = Monitor(spec, dt=0.1)
    got, start = [], 0
    for size in [1, 1, 7, 400, 3, 1, 1200, 2, 50, 2000]:
        stop = min(start + size, n)
        got += mon.update_many(t=np.arange(start, stop) * 0.1, x=x[start:stop], y=y[start:stop])
        start = stop
    assert start == n
    np.testing.assert_array_equal([v.value for v in got], sig.values[: sig.n_complete])
    assert len(got) == sig.n_complete == n - mon.horizon
    for route in ("auto", "window"):  # the array form: the same times and values
        arr = Monitor(spec, dt=0.1, route=route)
        ts, vs = zip(*(arr.update_arrays(t=np.arange(a, min(a + 700, n)) * 0.1,
                                         x=x[a:a + 700], y=y[a:a + 700])
                       for a in range(0, n, 700)), strict=True)
        np.testing.assert_array_equal(np.concatenate(vs), sig.values[: sig.n_complete])
        np.testing.assert_array_equal(np.concatenate(ts), [v.t for v in got])


@pytest.mark.parametrize(("metric", "params"), [("lse", {"k": 5.0}), ("smooth", {}),
                                                ("agm", {}), ("new", {}), ("avg", {})])
def test_window_route_is_within_the_documented_bound(metric, params):
    """Issue 27 item 15: the window route's sums start at the window's first sample, so
    a value can differ from the offline signal's in its last bits. docs/monitoring.md
    states the bound: |online - offline| <= 8 eps max(S, |offline|), S the largest
    predicate magnitude on the trace (measured: at most 2 eps S on these cases, about
    one value in 15 differing at all for lse)."""
    from stlopt.properties.generate import random_formula
    from stlopt.stl.transforms import predicates

    rng, nrng = random.Random(7), np.random.default_rng(7)
    eps = np.finfo(float).eps
    differing = checked = 0
    for _ in range(80):
        f = random_formula(rng, depth=3, dt=DT)
        data = {k: np.clip(v, -3, 3) for k, v in
                random_trace_arrays(nrng, int(nrng.integers(5, 60))).items()}
        tr = stlopt.Trace.from_arrays(dt=DT, bounds=BOUNDS, **data)
        try:
            sig = stlopt.robustness(f, tr, metric, at="all", **params)
            mon = Monitor(f, metric, dt=DT, bounds=BOUNDS, **params)
        except stlopt.Error:
            continue
        S = max(float(np.max(np.abs(stlopt.robustness(p, tr, at="all").values)))
                for p in predicates(f))
        want = np.asarray(sig.values)[: sig.n_complete]
        for chunk in (1, 4):
            got = np.array([v.value for v in feed(Monitor(f, metric, dt=DT, bounds=BOUNDS,
                                                          **params), data, chunk)])
            finite = np.isfinite(want)
            np.testing.assert_array_equal(got[~finite], want[~finite])
            diff = np.abs(got[finite] - want[finite])
            bound = 8 * eps * np.maximum(S, np.abs(want[finite]))
            assert (diff <= bound).all(), (f, (diff / (eps * np.maximum(S, 1e-300))).max())
            differing += int((diff > 0).sum())
        checked += 1
        del mon
    assert checked >= 20


def test_the_monitor_command_names_a_binary_or_oversized_input(tmp_path, capsys):
    """Issue 27 item 8: one line naming the file and the line, exit 1, no traceback."""
    from stlopt.cli import main

    binary = tmp_path / "blob.csv"
    binary.write_bytes(b"t,x\n0,1\n\xd0\xff\x00\x01garbage\n")
    assert main(["monitor", "F[0, 1] x > 0.5", "--input", str(binary)]) == 1
    err = capsys.readouterr().err
    assert "blob.csv: not UTF-8 text" in err and "binary file" in err
    assert "Traceback" not in err
    big = tmp_path / "big.csv"
    big.write_text("t,x\n0," + "1" * 200_000 + "\n")
    assert main(["monitor", "F[0, 1] x > 0.5", "--input", str(big)]) == 1
    err = capsys.readouterr().err
    assert "big.csv:2: not a readable CSV row: field larger than field limit" in err
    assert main(["monitor", "F[0.1,0.2] x > 0.5", "--dt", "0.25", "--input", str(big)]) == 1
    assert "holds no sample at dt = 0.25" in capsys.readouterr().err


def test_stl_reward_with_an_enormous_horizon_costs_the_episode():
    """Issue 27 item 11, the reward side: STLReward's step and terminal modes under space
    robustness pay for the episode's samples, not the horizon's (F[0, 1e300] used to
    allocate the horizon); a counting metric is one clear error."""
    gymnasium = pytest.importorskip("gymnasium")
    from tests.test_gym_reward import Integrator, episode

    from stlopt.gym_reward import STLReward

    for mode in ("step", "terminal"):
        env = STLReward(gymnasium.wrappers.TimeLimit(Integrator(), 4), "F[0, 1e300] x > 1.5",
                        channels={"x": 0}, mode=mode)
        started = time.perf_counter()
        _, infos = episode(env, [1, 1, 1, 1])
        assert time.perf_counter() - started < 5
        # x = 0, 1, 2, 3, 4 held for ever: F reads them all, max 4 - 1.5
        assert infos[-1]["stl_robustness"] == 2.5
        if mode == "step":
            assert [i["stl_robustness"] for i in infos] == [-1.5, -0.5, 0.5, 1.5, 2.5]
    env = STLReward(gymnasium.wrappers.TimeLimit(Integrator(), 4), "F[0, 1e300] x > 1.5",
                    channels={"x": 0}, metric="lse", mode="step")
    with pytest.raises(stlopt.Error, match="every held sample counts"):
        episode(env, [1])
