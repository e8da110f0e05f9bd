import math

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness, satisfied
from stlopt.semantics import evaluator

S1 = [1.0, 3.0, -2.0, 4.0, 0.5]


@pytest.fixture
def s1():
    return Trace.from_arrays(dt=1.0, x=S1)


@pytest.mark.parametrize(
    ("spec", "value"),
    [
        ("G[0,4](x >= 0)", -2.0),
        ("F[0,4](x >= 2)", 2.0),
        ("x >= 0 & x <= 3 & x >= 0.5", 0.5),
        ("G[0,2] F[0,2](x >= 2)", 1.0),
        ("!F[0,4](x >= 2)", -2.0),
    ],
)
def test_worked_examples(s1, spec, value):
    assert robustness(spec, s1) == value
    assert bool(satisfied(spec, s1)) is (value > 0)


def test_until_example():
    tr = Trace.from_arrays(dt=1.0, x=[1, 1, -1, 1], y=[-1, -1, 2, -1])
    assert robustness("(x >= 0) U[0,3] (y >= 0)", tr) == 1.0
    # strict until: phi is not needed at the sample where psi holds (x = -1 at k = 2)
    assert bool(satisfied("(x >= 0) U[0,3] (y >= 0)", tr))
    # release is the dual
    rel = robustness("(x < 0) R[0,3] (y < 0)", tr)
    assert rel == -1.0


def test_signal_clips_windows_and_marks_complete(s1):
    sig = robustness("G[0,2] F[0,2](x >= 2)", s1, at="all")
    np.testing.assert_array_equal(sig.values, [1.0, 2.0, -1.5, -1.5, -1.5])
    np.testing.assert_array_equal(sig.complete, [True, False, False, False, False])
    np.testing.assert_array_equal(sig.t, [0, 1, 2, 3, 4])
    assert sig.horizon == 4.0 and sig.metric == "space"
    # an empty window gives the identity
    sig = robustness("F[3,4] x > 0", Trace.from_arrays(dt=1.0, x=[1.0, 1.0, 1.0]), at="all")
    np.testing.assert_array_equal(sig.values, [-math.inf] * 3)
    sig = robustness("G[3,4] x > 0", Trace.from_arrays(dt=1.0, x=[1.0, 1.0, 1.0]), at="all")
    np.testing.assert_array_equal(sig.values, [math.inf] * 3)


def test_value_at_time_equals_signal(s1):
    sig = robustness("F[0,2](x >= 2)", s1, at="all")
    for k in range(3):
        assert robustness("F[0,2](x >= 2)", s1, at=float(k)) == sig.values[k]
    assert robustness("F[0,2](x >= 2)", s1) == sig.values[0]


def test_interval_seconds_to_samples():
    # [3, 4] at dt = 0.01 is exactly offsets 300..400 despite float rounding
    x = np.zeros(501)
    x[300] = 1.0
    tr = Trace.from_arrays(dt=0.01, x=x)
    assert robustness("F[3,4] x > 0.5", tr) == 0.5
    x = np.zeros(501)
    x[400] = 1.0
    assert robustness("F[3,4] x > 0.5", Trace.from_arrays(dt=0.01, x=x)) == 0.5
    x = np.zeros(501)
    x[299] = 1.0
    x[401] = 1.0
    assert robustness("F[3,4] x > 0.5", Trace.from_arrays(dt=0.01, x=x)) == -0.5
    assert evaluator.sample_offsets(stlopt.stl.Interval(0.3, 0.7), 0.1) == (3, 7)


def test_boolean_strictness():
    tr = Trace.from_arrays(dt=1.0, x=[0.0, 1.0])
    assert not satisfied("x > 0", tr) and satisfied("x >= 0", tr)
    assert not satisfied("x < 0", tr) and satisfied("x <= 0", tr)
    assert satisfied("!(x > 0)", tr) and not satisfied("!(x >= 0)", tr)
    sig = satisfied("x > 0", tr, at="all")
    np.testing.assert_array_equal(sig.values, [False, True])


def test_horizon_error(s1):
    with pytest.raises(stlopt.HorizonError) as info:
        robustness("F[0,2] G[0,3] x > 0", s1)
    assert str(info.value) == (
        "the trace ends at 4 s, but evaluating at t = 0 s needs samples up to 5 s (the "
        "specification's horizon is 5 s); use a longer trace, or at='all' for the clipped signal"
    )
    with pytest.raises(stlopt.HorizonError, match="evaluating at t = 2 s needs samples up to 6 s"):
        robustness("F[0,4] x > 0", s1, at=2.0)


def test_unknown_channel_and_bad_time(s1):
    with pytest.raises(stlopt.UnknownChannelError) as info:
        robustness("F[0,1] (x > 0 & xx > 1)", s1)
    assert str(info.value) == ("unknown channel 'xx' (did you mean 'x'?) in the specification; "
                               "the trace has channels: x")
    with pytest.raises(stlopt.EvaluationError, match=r"t = 0.5 s is not a sample time"):
        robustness("x > 0", s1, at=0.5)
    with pytest.raises(stlopt.EvaluationError, match="at= takes a time"):
        robustness("x > 0", s1, at="everywhere")


def test_nan_from_arithmetic_is_an_error():
    tr = Trace.from_arrays(dt=1.0, x=[0.0, 1.0])
    with pytest.raises(stlopt.EvaluationError, match=r"predicate 'x / x > 0' is not finite"):
        robustness("x / x > 0", tr)


def test_metric_and_param_errors(s1):
    with pytest.raises(stlopt.UnknownNameError, match=r"unknown metric 'spaec' \(did you mean "
                       r"'space'\?\); available metrics: space"):
        robustness("x > 0", s1, metric="spaec")
    with pytest.raises(stlopt.ParameterError, match="metric 'space' takes no parameters, got k=2"):
        robustness("x > 0", s1, k=2)


def test_registry_claims():
    info = stlopt.METRICS["space"]
    assert info.params == {}
    assert info.claims == {"weakly_smooth": False, "sound": True, "converges": False,
                           "shadow_lifting": False, "scale_invariant": True}


def test_demand_driven_reads_only_needed_samples(monkeypatch):
    """F[13,15] at t0 on a ten-minute trace reads no sample after 15 s."""
    reads = []
    original = evaluator._Walker.read

    def spy(self, name, lo, hi):
        reads.append((name, lo, hi))
        return original(self, name, lo, hi)

    monkeypatch.setattr(evaluator._Walker, "read", spy)
    T = 60_000  # ten minutes at 100 Hz
    tr = Trace.from_arrays(dt=0.01, x=np.ones(T), y=np.ones(T))
    robustness("F[3,4] x > 0 & F[13,15] G[0,0.5] (y > 0 & x < 2)", tr)
    assert max(hi for _, _, hi in reads) == 1551  # 15 s + 0.5 s, inclusive
    assert {(lo, hi) for name, lo, hi in reads if name == "x"} == {(300, 401), (1300, 1551)}
    reads.clear()
    robustness("F[3,4] x > 0", tr, at=100.0)
    assert reads == [("x", 10300, 10401)]


def test_batched_equals_loop():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(4, 5, 160)), rng.normal(size=(5, 160))  # y broadcasts over 4
    spec = "G[0,5] (x > -1 | F[1,3] y > 0.5) & (x < 0 U[0,10] y > 1)"
    batch = robustness(spec, Trace.from_arrays(dt=0.1, x=x, y=y), at="all").values
    assert batch.shape == (4, 5, 160)
    for i in range(4):
        for j in range(5):
            one = robustness(spec, Trace.from_arrays(dt=0.1, x=x[i, j], y=y[j]), at="all")
            np.testing.assert_array_equal(batch[i, j], one.values)
    assert robustness(spec, Trace.from_arrays(dt=0.1, x=x, y=y)).shape == (4, 5)


def test_torch_equals_numpy_and_gradients():
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(3, 200)), rng.normal(size=(3, 200))
    spec = "F[0,2] (x > 0.1 & G[0,1] y < 1) | (x >= 0 U[0.5,3] abs(y) * 2 > 1.5)"
    ref = robustness(spec, Trace.from_arrays(dt=0.05, x=x, y=y), at="all").values
    xt = torch.tensor(x, requires_grad=True)
    yt = torch.tensor(y, requires_grad=True)
    sig = robustness(spec, Trace.from_arrays(dt=0.05, x=xt, y=yt), at="all")
    np.testing.assert_allclose(sig.values.detach().numpy(), ref, rtol=0, atol=1e-12)
    value = robustness(spec, Trace.from_arrays(dt=0.05, x=xt, y=yt))
    assert value.shape == (3,)
    value.sum().backward()
    # space robustness is a max/min selection: each batch item's gradient is one +-1 or
    # +-2 entry (the active predicate's coefficient)
    grads = torch.cat([xt.grad, yt.grad], dim=-1)
    assert torch.all((grads != 0).sum(dim=-1) == 1)
    assert set(grads[grads != 0].abs().tolist()) <= {1.0, 2.0}


@pytest.mark.parametrize("metric", ["space", "time"])
def test_linear_until_equals_the_offset_loop(monkeypatch, metric):
    """The O(T) until of min/max semantics (min of a G prefix, an F window and the
    unbounded until) gives exactly the offset loop's values: nested, batched, clipped
    at the trace end, a = 0 and a > 0, until and release, ties included."""
    from stlopt.semantics.base import AggregatorSemantics, MinMaxSemantics

    rng = np.random.default_rng(4)
    T = 300
    x = np.round(np.cumsum(rng.normal(size=(2, T)), axis=-1) * 0.1, 1)
    y = np.round(np.cumsum(rng.normal(size=(2, T)), axis=-1) * 0.1, 1)
    tr = Trace.from_arrays(dt=0.1, x=x, y=y)
    specs = ["x > 0 U[0,2] y > 0", "x > -0.5 U[1.5,4] y > 0.2", "x > 0 R[0.5,3] y < 1",
             "(x > 0 U[0,1] y > 0) U[0.2,0.8] F[0,1] x > y", "G[0,2] (y >= 0 U[3,3] x >= 0)"]
    fast = [robustness(s, tr, metric, at="all").values for s in specs]
    monkeypatch.setattr(MinMaxSemantics, "until", AggregatorSemantics.until)
    for spec, got in zip(specs, fast, strict=True):
        loop = robustness(spec, tr, metric, at="all").values
        np.testing.assert_array_equal(got, loop, err_msg=spec)
