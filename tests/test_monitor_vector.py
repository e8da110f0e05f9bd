"""`VectorMonitor`: N episodes in one monitor give, each, exactly what its own `Monitor`
gives (values bit for bit, at the same samples), through resets at random times and in
chunks; a refused update changes no episode."""

from __future__ import annotations

import random

import numpy as np
import pytest

import stlopt
from stlopt.monitor import Monitor, MonitorError
from stlopt.monitor_vector import VectorMonitor
from stlopt.properties.generate import random_formula, random_trace_arrays
from test_monitor_online import mixed_formula

DT = 0.5


def test_hand_computed_values_per_episode():
    vm = VectorMonitor("F[0, 1] x > 0.5", 2, dt=0.5)  # horizon: 2 samples
    assert vm.horizon == 2
    for xs in ([0.1, 1.0], [0.9, 0.0]):
        out = vm.update(x=np.array(xs))
        assert not out.known.any() and np.isnan(out.value).all()
    out = vm.update(x=np.array([0.3, 0.2]))  # max of the three samples - 0.5, at sample 0
    assert out.known.tolist() == [True, True] and out.sample.tolist() == [0, 0]
    assert out.value == pytest.approx([0.4, 0.5])
    vm.reset([1])  # episode 1 starts anew: its next value is 2 samples away
    out = vm.update(x=np.array([0.0, 0.7]))
    assert out.known.tolist() == [True, False] and out.value[0] == pytest.approx(0.4)
    assert out.sample.tolist() == [1, -1] and vm.received.tolist() == [4, 1]


def _episodes(nrng, n_episodes, length):
    return [{k: np.clip(v, -3, 3) for k, v in random_trace_arrays(nrng, length).items()}
            for _ in range(n_episodes)]


@pytest.mark.parametrize("operators", ["future", "past and future"])
def test_each_episode_is_its_own_monitor_through_resets(operators):
    rng, nrng = random.Random(3), np.random.default_rng(3)
    checked = 0
    for case in range(60):
        f = (random_formula(rng, depth=3, dt=DT) if operators == "future"
             else mixed_formula(rng, 3))
        N, T = 5, 30
        data = _episodes(nrng, N, T)
        chans = sorted(data[0])
        try:
            vm = VectorMonitor(f, N, dt=DT)
        except MonitorError:  # (an interval holding no sample at DT)
            continue
        mons = [Monitor(f, dt=DT) for _ in range(N)]
        got: list[list[tuple[int, float]]] = [[] for _ in range(N)]
        want: list[list[tuple[int, float]]] = [[] for _ in range(N)]
        clock = [0] * N
        for step in range(T):
            if step and step % 7 == 0:  # some episodes end and start anew
                ends = nrng.random(N) < 0.4
                vm.reset(ends)
                for e in np.flatnonzero(ends):
                    mons[e], clock[e] = Monitor(f, dt=DT), 0
                    got[e].append((-1, 0.0))
                    want[e].append((-1, 0.0))
            out = vm.update(**{c: np.array([data[e][c][step] for e in range(N)])
                               for c in chans})
            for e in range(N):
                for v in mons[e].update(clock[e] * DT, **{c: data[e][c][step] for c in chans}):
                    want[e].append((round(v.t / DT), v.value))
                if out.known[e]:
                    got[e].append((int(out.sample[e]), float(out.value[e])))
                clock[e] += 1
        assert got == want, (case, str(f))  # exact: the same program's floats
        checked += 1
    assert checked >= 20


def test_update_many_is_a_loop_of_update():
    rng, nrng = random.Random(8), np.random.default_rng(8)
    for _case in range(15):
        f = random_formula(rng, depth=3, dt=DT)
        N, T = 4, 24
        data = _episodes(nrng, N, T)
        try:
            one, many = VectorMonitor(f, N, dt=DT), VectorMonitor(f, N, dt=DT)
        except MonitorError:
            continue
        if not one.channels:  # (update_many counts samples by the channels)
            continue
        want = [[] for _ in range(N)]
        for step in range(T):
            out = one.update(**{c: np.array([d[c][step] for d in data]) for c in data[0]})
            for e in np.flatnonzero(out.known):
                want[e].append(float(out.value[e]))
        got = [[] for _ in range(N)]
        for start in range(0, T, 5):
            values, counts = many.update_many(
                **{c: np.array([d[c][start:start + 5] for d in data]) for c in data[0]})
            assert np.isnan(values[np.arange(values.shape[1]) >= counts[:, None]]).all()
            for e in range(N):
                got[e] += values[e, :counts[e]].tolist()
        assert got == want and (many.emitted == one.emitted).all()


@pytest.mark.parametrize("bad, message", [
    ({"y": np.zeros(3)}, "no value for channel(s) x"),
    ({"x": np.zeros(4), "y": np.zeros(3)}, "channel 'x' has shape (4,)"),
    ({"x": np.zeros((3, 1)), "y": np.zeros(3)}, "channel 'x' has shape (3, 1)"),
    ({"x": np.array([0.0, np.nan, 0.0]), "y": np.zeros(3)}, "'x' is nan in episode 1"),
    ({"x": ["a", "b", "c"], "y": np.zeros(3)}, "channel 'x' must be real numbers"),
    ({"x": [1j, 0, 0], "y": np.zeros(3)}, "must be real numbers, got dtype complex"),
    ({"x": [None, 0, 0], "y": np.zeros(3)}, "must be real numbers, got dtype object"),
    ({"x": np.array([0.0, 1e308, 0.0]), "y": np.zeros(3)}, "not finite on episode 1"),
])
def test_a_refused_update_changes_no_episode(bad, message):
    spec = "F[0, 1] (x * 10 > y) & G[0, 0.5] y < 2"
    ref, vm = VectorMonitor(spec, 3, dt=DT), VectorMonitor(spec, 3, dt=DT)
    nrng = np.random.default_rng(0)
    for _ in range(3):
        sample = {"x": nrng.normal(size=3), "y": nrng.normal(size=3)}
        ref.update(**sample)
        vm.update(**sample)
    with pytest.raises(stlopt.Error) as err:  # MonitorError; EvaluationError (overflow)
        vm.update(**bad)
    assert message in str(err.value)
    for _ in range(5):
        sample = {"x": nrng.normal(size=3), "y": nrng.normal(size=3)}
        a, b = ref.update(**sample), vm.update(**sample)
        assert np.array_equal(a.value, b.value, equal_nan=True)
        assert (a.sample == b.sample).all()


def test_refusals_at_build_and_reset():
    with pytest.raises(MonitorError, match=r"space robustness .* only, not 'smooth'"):
        VectorMonitor("F[0, 1] x > 0", 4, dt=0.1, metric="smooth")
    with pytest.raises(stlopt.Error, match="did you mean 'space'"):
        VectorMonitor("F[0, 1] x > 0", 4, dt=0.1, metric="spacee")
    for episodes in (0, -1, 2.5, True, "4"):
        with pytest.raises(MonitorError, match="episodes must be a whole number"):
            VectorMonitor("x > 0", episodes, dt=0.1)  # type: ignore[arg-type]
    with pytest.raises(MonitorError, match=r"GiB of state .* its own Monitor"):
        VectorMonitor("F[0, 100000] x > 0", 10_000, dt=0.01)
    with pytest.raises(MonitorError, match="cannot be monitored online: time robustness"):
        VectorMonitor("F[0, 1] x > 0", 4, dt=0.1, metric="time")
    for dt, formula in ((1e-300, "F[0, 1] x > 0"), (1e-10, "F[0, 1e300] x > 0"),
                        (1.0, "O[0, 1e9] x > 0")):  # the past reach counts too
        with pytest.raises(MonitorError, match=r"one episode .* GiB of state"):
            VectorMonitor(formula, 1, dt=dt)
    with pytest.raises(MonitorError, match="dt must be a finite number"):  # as Monitor:
        VectorMonitor("F[0, 0.3] x > 0", 1, dt=np.float32(0.1))  # 0.10000000149 s, not 0.1
    assert VectorMonitor("x > 0", np.int64(3), dt=1.0).episodes == 3
    vm = VectorMonitor("F[0, 1] x > 0", 3, dt=0.5)
    for which, message in (([3], "numbered 0 .. 2"), (np.ones(2, bool), "one entry per"),
                           ([0.5], "must be whole numbers .* booleans"), ([-1], "numbered"),
                           (True, "neither a mask"), (np.ones(3), "must be whole numbers"),
                           ([1, 0, 1], "repeat .* must be booleans"), ({0: True}, "mapping"),
                           (np.array([[0, 1]]), "shape")):
        with pytest.raises(MonitorError, match=message):
            vm.reset(which)
    vm.update(x=np.ones(3))
    vm.reset(1)  # one episode by its number
    assert vm.received.tolist() == [1, 0, 1]
    emitted = vm.emitted  # a copy, not the live counters
    vm.update(x=np.ones(3))
    vm.update(x=np.ones(3))
    assert emitted.tolist() == [0, 0, 0] and vm.emitted.tolist() == [1, 0, 1]
    vm.reset(np.array([True, False, True]))
    assert vm.received.tolist() == [0, 2, 0]
    vm.reset()
    assert vm.received.tolist() == [0, 0, 0]


def test_a_channel_may_be_called_self():
    vm = VectorMonitor("self > 0.5 & F[0, 1] other < 0", 2, dt=1.0)
    vm.update(**{"self": np.array([1.0, 0.0]), "other": np.zeros(2)})
    out = vm.update(**{"self": np.array([1.0, 0.0]), "other": np.array([-1.0, 1.0])})
    assert out.value.tolist() == [0.5, -0.5]
