"""The online monitor gives the offline signal's values, each as soon as the last
sample it reads has arrived, with bounded memory: a differential test on random
formulas and traces for every metric it supports, fed sample by sample and in chunks."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

import stlopt
from stlopt.monitor import Monitor, MonitorError
from stlopt.properties.generate import random_formula, random_trace_arrays
from stlopt.semantics import METRICS

DT = 0.5
BOUNDS = {"x": (-3.0, 3.0), "y": (-3.0, 3.0), "z": (-3.0, 3.0)}


def test_hand_computed_values_arrive_when_their_window_is_complete():
    mon = Monitor("F[0, 1] x > 0.5", dt=0.5)  # horizon: 2 samples
    assert mon.horizon == 2
    assert mon.update(0.0, x=0.1) == [] and mon.update(0.5, x=0.9) == []
    (v,) = mon.update(1.0, x=0.3)  # max(0.1, 0.9, 0.3) - 0.5 at t = 0
    assert (v.t, v.value, v.known_at) == (0.0, pytest.approx(0.4), 1.0)
    (v,) = mon.update(1.5, x=0.0)  # max(0.9, 0.3, 0.0) - 0.5 at t = 0.5
    assert v.t == 0.5 and v.value == pytest.approx(0.4)
    (v,) = mon.update(2.0, x=0.2)  # max(0.3, 0.0, 0.2) - 0.5 at t = 1
    assert v.value == pytest.approx(-0.2)
    # the values held: x > 0.5 and F's newest (one each), F's wedge (0.3, 0.2)
    assert mon.memory == 4


@pytest.mark.parametrize("metric", [m for m in METRICS if METRICS[m].online is None])
def test_online_values_equal_the_offline_signal(metric):
    rng, nrng = random.Random(11), np.random.default_rng(11)
    checked = 0
    for case in range(80):
        f = random_formula(rng, depth=3, dt=DT)
        data = random_trace_arrays(nrng, int(nrng.integers(5, 40)))
        data = {k: np.clip(v, -3, 3) for k, v in data.items()}
        tr = stlopt.Trace.from_arrays(dt=DT, bounds=BOUNDS, **data)
        try:
            sig = stlopt.robustness(f, tr, metric, at="all")
        except stlopt.Error:
            continue
        want = np.asarray(sig.values)[: sig.n_complete]
        for chunk, route in ((1, "auto"), (3, "auto"), (1000, "auto"), (2, "window")):
            mon = Monitor(f, metric, dt=DT, bounds=BOUNDS, route=route)
            got = []
            T = tr.T
            for start in range(0, T, chunk):
                idx = slice(start, min(start + chunk, T))
                got += mon.update_many(t=tr.t[idx], **{k: v[idx] for k, v in data.items()})
                bound = (mon.horizon + chunk if mon.route == "window"
                         else (mon.horizon + 1) * len(str(f)))  # per node, < nodes
                assert mon.memory <= bound
            assert [v.t for v in got] == list(tr.t[: sig.n_complete]), (case, chunk)
            np.testing.assert_allclose([v.value for v in got], want, rtol=1e-12, atol=1e-12,
                                       err_msg=f"{metric} case {case} chunk {chunk}: {f}")
            assert all(v.known_at == pytest.approx(v.t + mon.horizon * DT) for v in got)
        checked += 1
    assert checked >= 20


@pytest.mark.parametrize("metric", [m for m in METRICS if METRICS[m].online is None])
def test_held_is_the_value_if_the_signal_held_its_last_sample(metric):
    """Before a value is known, `held` is the offline value on the samples so far padded
    by their last one to the horizon; after, it moves to the next pending sample."""
    rng, nrng = random.Random(5), np.random.default_rng(5)
    checked = 0
    for case in range(40):
        f = random_formula(rng, depth=2, dt=DT)
        data = {k: np.clip(v, -3, 3) for k, v in random_trace_arrays(nrng, 12).items()}
        try:  # a formula the metric cannot take offline is no case for this test
            stlopt.robustness(f, stlopt.Trace.from_arrays(dt=DT, bounds=BOUNDS, **data),
                              metric, at="all")
        except stlopt.Error:
            continue
        for route in ("auto", "window"):
            try:
                mon = Monitor(f, metric, dt=DT, bounds=BOUNDS, route=route)
            except stlopt.Error:
                break
            assert mon.held() is None
            H = mon.horizon
            for n in range(1, 13):
                mon.update((n - 1) * DT, **{k: v[n - 1] for k, v in data.items()})
                first = mon.emitted  # the first sample whose value is not yet out
                if first == n:  # every value is out (a formula without a horizon)
                    assert mon.held() is None
                    continue
                window = {k: v[first:n] for k, v in data.items()}
                padded = {k: np.concatenate([w, np.full(max(H + 1 - w.size, 0), w[-1])])
                          for k, w in window.items()}
                tr = stlopt.Trace.from_arrays(dt=DT, bounds=BOUNDS, t0=first * DT, **padded)
                try:
                    want = float(stlopt.robustness(f, tr, metric))
                except stlopt.Error:
                    continue
                held = mon.held()
                assert held.t == pytest.approx(first * DT)
                assert held.value == pytest.approx(want, rel=1e-12, abs=1e-12), (case, n, f)
                checked += 1
    assert checked >= 100


def test_space_streams_and_until_uses_the_window_route():
    assert Monitor("G[0, 1] (x > 0 | F[0, 2] y < 1)", dt=0.1).route == "streaming"
    assert Monitor("x > 0 U[0, 1] y > 0", dt=0.1).route == "streaming"
    assert Monitor("x > 0 S[0, 1] O[0, 2] y > 0", dt=0.1).route == "streaming"
    assert Monitor("G[0, 1] x > 0", "lse", dt=0.1).route == "window"


def test_time_robustness_is_refused_with_the_reason():
    with pytest.raises(MonitorError, match="arbitrarily far ahead"):
        Monitor("F[0, 1] x > 0", "time", dt=0.1)


@pytest.mark.parametrize("call, message", [
    (lambda m: m.update(0.0, y=1.0), r"no value for channel\(s\) x"),
    (lambda m: m.update(0.0, x=float("nan")), "channel 'x' is nan at t = 0"),
    (lambda m: (m.update(0.0, x=1.0), m.update(0.3, x=1.0)),
     r"sample 1 is at t = 0.3, expected 0.1"),
    (lambda m: m.update_many(t=[0, 0.1], x=[1.0]), "channel 'x' has 1 values for 2 times"),
])
def test_bad_samples_are_named(call, message):
    with pytest.raises(MonitorError, match=message):
        call(Monitor("G[0, 1] x > 0", dt=0.1))


def test_bad_arguments():
    with pytest.raises(MonitorError, match="dt must be"):
        Monitor("x > 0", dt=0)
    with pytest.raises(stlopt.Error, match=r"unknown metric 'spce'.*did you mean 'space'"):
        Monitor("x > 0", "spce", dt=0.1)
    with pytest.raises(stlopt.Error, match="parameter 'k' of metric 'lse'"):
        Monitor("x > 0", "lse", dt=0.1, k=-1)


def test_the_monitor_command_streams_csv(monkeypatch, capsys, tmp_path):
    import io

    from stlopt.cli import main

    monkeypatch.setattr("sys.stdin", io.StringIO("t,x\n0,0.1\n0.5,0.9\n1,0.3\n1.5,0.0\n2,0.2\n"))
    assert main(["monitor", "F[0, 1] x > 0.5"]) == 0
    out, err = capsys.readouterr()
    rows = [line.split(",") for line in out.strip().splitlines()]
    assert rows[0] == ["t", "value"]
    assert [(float(t), round(float(v), 12)) for t, v in rows[1:]] == [(0, 0.4), (0.5, 0.4),
                                                                       (1, -0.2)]
    assert "3 values from 5 samples" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,0.1\n0.5,0.9\n1.2,0.3\n")
    assert main(["monitor", "F[0, 1] x > 0.5", "--input", str(bad)]) == 1
    assert "line 4: sample 2 is at t = 1.2, expected 1" in capsys.readouterr().err
    bad.write_text("t,y\n0,1\n0.5,2\n")
    assert main(["monitor", "F[0, 1] x > 0.5", "--input", str(bad)]) == 1
    assert "reads x, which the header (t,y) does not have" in capsys.readouterr().err
    assert main(["monitor", "F[0, 1] x > 0.5", "--metric", "time", "--input", str(bad)]) == 1
    assert "cannot be monitored online" in capsys.readouterr().err


def test_the_monitor_command_names_a_missing_input(capsys):
    from stlopt.cli import main

    assert main(["monitor", "F[0, 1] x > 0.5", "--input", "/no/such.csv"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and "cannot read /no/such.csv: No such file or directory" in err
    ok = Path(__file__).parent.parent / "examples" / "paper-nominal.csv"
    assert main(["monitor", "F[0, 1] x > 0.5", "--dt", "-1", "--input", str(ok)]) == 1
    out, err = capsys.readouterr()  # refused before the header or any value is written
    assert out == "" and "dt must be a finite number of seconds > 0, got -1.0" in err


def test_a_formula_outside_the_metrics_fragment_is_refused_at_once():
    with pytest.raises(MonitorError, match="avg' does not support nested temporal"):
        Monitor("F[0, 1] G[0, 1] x > 0", "avg", dt=0.5)
