"""The six metrics beyond space: worked examples, naive reference, conventions, numerics."""

from __future__ import annotations

import math
import random
import warnings
import zlib

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness
from stlopt.properties.generate import random_formula, random_trace_arrays
from stlopt.semantics.agm import NormalizationWarning

from naive import Ops, naive_signal

S1 = [1.0, 3.0, -2.0, 4.0, 0.5]
E = {
    "E1": "G[0,4](x >= 0)",
    "E2": "F[0,4](x >= 2)",
    "E4": "x >= 0 & x <= 3 & x >= 0.5",
    "E5": "G[0,2] F[0,2](x >= 2)",
    "E6": "!F[0,4](x >= 2)",
}
TABLE = {  # docs/semantics.md section 7
    "E1": {"lse": -2.131983, "smooth": -2.131983, "new": -1.390294, "avg": -1.2},
    "E2": {"lse": 2.371800, "smooth": 1.560239, "new": 1.412748, "avg": 1.2},
    "E4": {"lse": -0.104131, "smooth": -0.104131, "new": 0.682427, "avg": 0.5},
    "E5": {"lse": 0.594339, "smooth": 0.209165, "new": 1.246174},
    "E6": {"lse": -2.371800, "smooth": -2.371800, "new": -1.412748, "avg": -1.2},
}
PARAMS = {"lse": {"k": 1}, "smooth": {"k_or": 1, "k_and": 1}, "new": {"nu": 1}, "avg": {}}


@pytest.mark.parametrize("name", list(E))
@pytest.mark.parametrize("metric", ["lse", "smooth", "new", "avg"])
def test_worked_examples(name, metric):
    tr = Trace.from_arrays(dt=1.0, x=S1)
    expected = TABLE[name].get(metric)
    if expected is None:
        with pytest.raises(stlopt.EvaluationError, match="nested temporal operators"):
            robustness(E[name], tr, metric)
        return
    assert robustness(E[name], tr, metric, **PARAMS[metric]) == pytest.approx(expected, abs=5e-7)


def test_new_and_examples():
    tr = Trace.from_arrays(dt=1.0, a=[1.0], b=[2.0], c=[4.0])
    assert robustness("a > 0 & b > 0 & c > 0", tr, "new") == pytest.approx(1.364854, abs=1e-6)
    for vals, expected in [([-1, 1, 3], -0.882980), ([-2, 2, 6], -1.765961)]:
        tr = Trace.from_arrays(dt=1.0, a=[vals[0]], b=[vals[1]], c=[vals[2]])
        assert robustness("a > 0 & b > 0 & c > 0", tr, "new") == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("G[0,4](y >= 0)", -0.1),
        ("F[0,4](y >= 0.5)", 0.15),
        ("G[0,1](y >= 0)", 0.479020),
        ("y >= 0 & y <= 0.75 & y >= 0.125", 0.282482),
        ("G[0,2]F[0,2](y >= 0.5)", 0.164679),
    ],
)
def test_agm_examples(spec, expected):
    tr = Trace.from_arrays(dt=1.0, y=np.array(S1) / 4)
    assert robustness(spec, tr, "agm", scale=1.0) == pytest.approx(expected, abs=5e-7)


def test_avg_and_time_examples():
    assert robustness("F[0,4](x >= 2)", Trace.from_arrays(dt=1.0, x=[1, 1.5, -2, 1, 4]),
                      "avg") == pytest.approx(0.4)
    s3 = Trace.from_arrays(dt=1.0, x=[-1, -0.5, 0.5, 1, 2, 1.5, 0.2, -0.3])
    np.testing.assert_array_equal(robustness("x >= 0", s3, "time", at="all").values,
                                  [-1, 0, 4, 3, 2, 1, 0, 0])
    np.testing.assert_array_equal(robustness("x >= 0", s3, "time", side="left", at="all").values,
                                  [0, -1, 0, 1, 2, 3, 4, 0])
    assert robustness("F[0,7] x >= 0", s3, "time") == 4
    assert robustness("G[2,6] x >= 0", s3, "time") == 0
    assert robustness("G[2,5] x >= 0", s3, "time") == 1
    # time robustness is in seconds
    fast = Trace.from_arrays(dt=0.5, x=[-1, -0.5, 0.5, 1, 2, 1.5, 0.2, -0.3])
    assert robustness("F[0,3.5] x >= 0", fast, "time") == 2.0


def test_until_example_every_metric():
    tr = Trace.from_arrays(dt=1.0, x=[1, 1, -1, 1], y=[-1, -1, 2, -1])
    spec = "(x >= 0) U[0,3] (y >= 0)"
    assert robustness(spec, tr, "space") == 1.0
    signal = naive_signal(stlopt.parse(spec), {"x": tr["x"], "y": tr["y"]}, 1.0, "lse", k=10)
    assert robustness(spec, tr, "lse") == pytest.approx(signal[0], rel=1e-12)


# ------------------------------------------------------------------ naive reference
METRIC_PARAMS = {
    "time": [{}, {"side": "left"}],
    "lse": [{"k": 0.7}, {"k": 5.0}],
    "smooth": [{"k_or": 0.8, "k_and": 3.0}, {"k_or": 6.0, "k_and": 0.5}],
    "agm": [{}],
    "avg": [{}],
    "new": [{"nu": 1.0}, {"nu": 3.5}],
}


def _bounded(data):
    """AGM needs values in [-1, 1]: scale the channels into [-0.5, 0.5]."""
    return {k: v / (2 * max(1e-9, np.abs(v).max())) for k, v in data.items()}


def _param_sets(metric):
    """The parameter sets tried for ``metric``: the hand-picked ones above, or (a metric
    added later, with no entry here) its defaults: every registered metric is checked."""
    return METRIC_PARAMS.get(metric, [{}])


@pytest.mark.parametrize("metric", list(stlopt.METRICS))
def test_fast_kernels_match_naive_reference(metric):
    rng = random.Random(zlib.crc32(metric.encode()) % 1000)  # stable across processes
    nrng = np.random.default_rng(len(metric))
    checked = 0
    while checked < 60:
        f = random_formula(rng, depth=3, dt=0.5)
        if not stlopt.METRICS[metric].accepts(f):
            continue
        T = int(nrng.integers(2, 40))
        data = random_trace_arrays(nrng, T)
        if metric == "agm":
            data = _bounded(data)
            f = _agm_friendly(f)
        params = _param_sets(metric)[checked % len(_param_sets(metric))]
        kw = dict(params)
        if metric == "agm":
            kw["scale"] = 4.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NormalizationWarning)
            fast = robustness(f, Trace.from_arrays(dt=0.5, **data), metric, at="all", **kw).values
        ref = np.array(naive_signal(f, data, 0.5, metric, **kw))
        text = f"{metric} {params} {stlopt.to_text(f)}"
        assert np.array_equal(np.isinf(fast), np.isinf(ref)), text
        fin = np.isfinite(ref)
        np.testing.assert_allclose(fast[fin], ref[fin], rtol=1e-9, atol=1e-12, err_msg=text)
        np.testing.assert_array_equal(fast[~fin], ref[~fin], err_msg=text)
        checked += 1


LONG_SPECS = ["F[0,40] (x >= 0 & y <= 0.5)", "G[2,60] x > 0", "F[5,30] x > y",
              "G[0,20] (x > -0.25 | y < -0.1)", "x > 0 & F[0,70] y >= 0"]


@pytest.mark.parametrize("metric", list(stlopt.METRICS))
def test_long_windows_match_naive_reference(metric):
    """Windows of tens of samples over hundreds of outputs (the kernels' fast routes
    start there), on a signal with runs of each sign, exact zeros and ties."""
    nrng = np.random.default_rng(7)
    T = 400
    steps = nrng.choice([-1, 0, 1], size=T) * 0.01
    runs = np.repeat(nrng.choice([-0.3, 0.0, 0.2, 0.45], size=T // 50 + 1), 50)[:T]
    x = np.round(runs + np.cumsum(steps) * 0.1, 3)
    y = np.round(0.4 * np.sin(np.arange(T) / 17.0), 3)
    x[100:140] = 0.0  # the predicate x >= 0 is exactly 0 over whole windows
    data = {"x": x, "y": y}
    if metric == "agm":
        data = _bounded(data)
    for spec in LONG_SPECS[:2] if metric == "time" else LONG_SPECS:  # naive time is O(T^2)
        f = stlopt.parse(spec)
        if metric == "agm":
            f = _agm_friendly(f)
        for params in _param_sets(metric):
            kw = dict(params, **({"scale": 4.0} if metric == "agm" else {}))
            fast = robustness(f, Trace.from_arrays(dt=0.5, **data), metric, at="all", **kw).values
            ref = np.array(naive_signal(f, data, 0.5, metric, **kw))
            text = f"{metric} {params} {spec}"
            np.testing.assert_array_equal(np.isinf(fast), np.isinf(ref), err_msg=text)
            fin = np.isfinite(ref)
            np.testing.assert_allclose(fast[fin], ref[fin], rtol=1e-9, atol=1e-12, err_msg=text)
            # the same trace in a batch beside its reversal: the fast routes' batch loops
            batch = {k: np.stack([v, v[::-1]]) for k, v in data.items()}
            both = robustness(f, Trace.from_arrays(dt=0.5, **batch), metric, at="all",
                              **kw).values
            np.testing.assert_allclose(both[0], fast, rtol=1e-12, atol=1e-14, err_msg=text)
            rev = robustness(f, Trace.from_arrays(dt=0.5, **{k: v[1] for k, v in batch.items()}),
                             metric, at="all", **kw).values
            np.testing.assert_allclose(both[1], rev, rtol=1e-12, atol=1e-14, err_msg=text)


def _agm_friendly(f):
    """AGM's branches switch at exactly 0, where rounding decides: keep predicates'
    constants off the trace's grid of values (they are multiples of 0.005)."""
    from stlopt.stl.ast import BinOp, Const, Predicate

    def walk(g):
        from stlopt.stl.transforms import map_children

        if isinstance(g, Predicate):
            return Predicate(BinOp("+", g.lhs, Const(0.0123)), g.op, g.rhs)
        return map_children(g, walk)

    return walk(f)


# ------------------------------------------------------------------ API contract
@pytest.mark.parametrize("metric", list(stlopt.METRICS))
def test_batched_equals_unbatched_and_signal_starts_at_value(metric):
    rng = np.random.default_rng(7)
    x = rng.normal(size=(3, 50)) * 0.3
    y = rng.normal(size=(3, 50)) * 0.3
    spec = "F[0,1] (x > 0.1 & y < 0.2) | G[0.5,2] (x + y > -0.3)"
    kw = {"scale": 2.0} if metric == "agm" else {}
    batch = robustness(spec, Trace.from_arrays(dt=0.1, x=x, y=y), metric, at="all", **kw).values
    for i in range(3):
        one = robustness(spec, Trace.from_arrays(dt=0.1, x=x[i], y=y[i]), metric, at="all", **kw)
        np.testing.assert_allclose(batch[i], one.values, rtol=1e-13, atol=1e-15)
        first = robustness(spec, Trace.from_arrays(dt=0.1, x=x[i], y=y[i]), metric, **kw)
        assert first == pytest.approx(float(one.values[0]), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("metric", list(stlopt.METRICS))
def test_numpy_equals_torch(metric):
    rng = np.random.default_rng(8)
    x, y = rng.normal(size=(2, 300)) * 0.3, rng.normal(size=(2, 300)) * 0.3
    spec = "F[0,2] (x > 0.1 & y < 0.4) | !(G[0.5,3] abs(y) * 2 > 0.15)"
    if metric != "avg":
        spec += (" | F[0,1] G[0,1] y < 0.4 | (x > 0 U[0, 1] y > 0.2) & "
                 "(x < 0.3 R[0.2, 0.6] y > -0.5)")
    kw = {"scale": 2.0} if metric == "agm" else {}
    ref = robustness(spec, Trace.from_arrays(dt=0.05, x=x, y=y), metric, at="all", **kw).values
    got = robustness(spec, Trace.from_arrays(dt=0.05, x=torch.tensor(x), y=torch.tensor(y)),
                     metric, at="all", **kw).values
    np.testing.assert_allclose(got.numpy(), ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("metric", "kw"), [("lse", {"k": 3.0}),
                                            ("smooth", {"k_or": 2.0, "k_and": 4.0}),
                                            ("new", {"nu": 2.0}), ("agm", {"scale": 3.0})])
def test_gradients_match_finite_differences(metric, kw):
    rng = np.random.default_rng(9)
    x0 = torch.tensor(rng.uniform(0.2, 0.9, size=40), dtype=torch.float64, requires_grad=True)
    y0 = torch.tensor(rng.uniform(0.2, 0.9, size=40), dtype=torch.float64, requires_grad=True)
    spec = "F[0,1] (x > 0.1 & y < 1.5) & G[0,2] (x + y > 0.05) & (x > 0 U[0,1] y > 0.1)"

    def fn(x, y):
        return robustness(spec, Trace.from_arrays(dt=0.1, x=x, y=y), metric, **kw)

    assert torch.autograd.gradcheck(fn, (x0, y0), eps=1e-6, atol=1e-6)


# ------------------------------------------------------------------ conventions
@pytest.mark.parametrize("metric", ["smooth", "lse"])
def test_soft_windows_far_from_zero_and_across_their_fast_route_limit(metric):
    """Windows of values near -100 at k = 10 (a weight of exp(-1000) if the shift
    were 0), and k on both sides of the block span where the NumPy route hands over
    to the monoid, for always and eventually."""
    nrng = np.random.default_rng(5)
    x = -100 + np.round(nrng.normal(size=300), 2)
    for k in (10.0, 30.0, 2000.0):
        kw = {"k_or": k, "k_and": k} if metric == "smooth" else {"k": k}
        for spec in ("F[0,20] x > 0", "F[3,45] x > -100", "G[0,30] x < -99"):
            got = robustness(spec, Trace.from_arrays(dt=0.5, x=x), metric, at="all",
                             **kw).values
            ref = np.array(naive_signal(stlopt.parse(spec), {"x": x}, 0.5, metric, **kw))
            np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
            fin = np.isfinite(ref)
            np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-9, atol=1e-12,
                                       err_msg=f"{spec} k={k}")


def test_avg_kernel_error_is_relative_to_the_window():
    """Huge values just outside a window must not cost the window's tiny values
    their digits (the prefix-sum differences are local to the window)."""
    from stlopt.semantics.kernels.compiled import running_max_sums

    rng = np.random.default_rng(3)
    p = rng.uniform(0, 1e-6, size=300)
    p[::37] = 1e12
    w = 25
    got = running_max_sums(p, w, 300)
    ref = [math.fsum(max(p[k:j + 1]) for j in range(k, min(k + w, 300))) for k in range(300)]
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=0)
    # windows longer than the signal, one-sample windows, more outputs than samples
    np.testing.assert_allclose(running_max_sums(p[:10], 50, 20),
                               [math.fsum(np.maximum.accumulate(p[k:10])) for k in range(10)])
    np.testing.assert_array_equal(running_max_sums(p[:10], 1, 10), p[:10])


def test_avg_on_torch_gives_values_but_refuses_gradients():
    x = torch.tensor([1.0, 1.5, -2.0, 1.0, 4.0], dtype=torch.float64)
    assert float(robustness("F[0,4](x >= 2)", Trace.from_arrays(dt=1.0, x=x), "avg")) == \
        pytest.approx(0.4)
    x.requires_grad_(True)
    with pytest.raises(stlopt.EvaluationError, match="metric 'avg' has no gradient"):
        robustness("F[0,4](x >= 2)", Trace.from_arrays(dt=1.0, x=x), "avg")


def test_smooth_uses_negation_normal_form():
    tr = Trace.from_arrays(dt=1.0, x=S1)
    # !F(x >= 2) is evaluated as G(x < 2): the soft min of 2 - x, not minus a Boltzmann mean
    direct = robustness("G[0,4](x < 2)", tr, "smooth", k_or=1, k_and=1)
    assert robustness("!F[0,4](x >= 2)", tr, "smooth", k_or=1, k_and=1) == direct
    # sound on a violated spec: negative, where -Boltzmann would be the weaker -1.56
    assert direct == pytest.approx(-2.371800, abs=1e-6)


def test_avg_rejects_until_and_nesting_with_position():
    tr = Trace.from_arrays(dt=1.0, x=S1, y=S1)
    with pytest.raises(stlopt.EvaluationError) as info:
        robustness("x > 0 & (x > 0 U[0,1] y > 0)", tr, "avg")
    assert str(info.value) == ("metric 'avg' is defined for eventually and always only; the "
                               "formula uses until at And[1]: 'x > 0 U[0, 1] y > 0'")
    with pytest.raises(stlopt.EvaluationError) as info:
        robustness("F[0,1] (x > 0 | G[0,2] y > 0)", tr, "avg")
    assert str(info.value) == ("metric 'avg' does not support nested temporal operators: "
                               "'G[0, 2] y > 0' at Eventually[0] > Or[1] is inside "
                               "'F[0, 1] (x > 0 | G[0, 2] y > 0)'")
    with pytest.raises(stlopt.EvaluationError, match="uses release at the top"):
        robustness("x > 0 R[0,1] y > 0", tr, "avg")


def test_agm_needs_bounds_or_scales_and_reports_clipping():
    tr = Trace.from_arrays(dt=1.0, x=S1, y=S1, bounds={"x": (-2.0, 4.0)})
    with pytest.raises(stlopt.EvaluationError) as info:
        robustness("x > 0 & y > 1", tr, "agm")
    assert str(info.value).startswith("AGM normalises each predicate to [-1, 1] but predicate "
                                      "'y > 1' reads channel 'y', which has no bounds")
    # scale from bounds: max |x - 1| over [-2, 4] is 3
    value = robustness("G[0,4] x > 1", tr, "agm")
    assert value == pytest.approx(np.mean(np.minimum((np.array(S1) - 1) / 3, 0)))
    assert robustness("x > 0 & y > 1", tr, "agm", scales={"y > 1": 3.0}) == pytest.approx(0.0)
    with pytest.warns(NormalizationWarning, match=r"AGM clipped 2 value\(s\) of predicate "
                      r"'y > 0' to \[-1, 1\]"):
        robustness("G[0,4] y > 0", tr, "agm", scale=2.5)
    with pytest.raises(stlopt.EvaluationError, match="scales= names predicate"):
        robustness("x > 0", tr, "agm", scales={"z > 0": 1.0})


def test_parameter_errors_list_valid_ones():
    tr = Trace.from_arrays(dt=1.0, x=S1)
    with pytest.raises(stlopt.ParameterError) as info:
        robustness("x > 0", tr, "lse", kk=3)
    assert str(info.value) == ("unknown parameter 'kk' for metric 'lse' (did you mean 'k'?); "
                               "valid parameters: k (default 10.0, a finite number > 0)")
    with pytest.raises(stlopt.ParameterError, match="parameter 'nu' of metric 'new' must be a "
                       "finite number > 0, got -1"):
        robustness("x > 0", tr, "new", nu=-1)
    with pytest.raises(stlopt.ParameterError, match="must be one of right, left, got 'up'"):
        robustness("x > 0", tr, "time", side="up")
    with pytest.raises(stlopt.UnknownNameError,
                       match="available metrics: " + ", ".join(stlopt.METRICS)):
        robustness("x > 0", tr, "smoth2")


def test_registry_lists_seven_metrics_with_claims():
    built_in = [m for m, info in stlopt.METRICS.items() if isinstance(info.target, str)
                and info.target.startswith("stlopt.")]  # plug-ins may follow them
    assert built_in == ["space", "time", "lse", "smooth", "agm", "avg", "new"]
    assert stlopt.METRICS["lse"].claims["sound"] is False
    assert stlopt.METRICS["agm"].claims["scale_invariant"] is False
    assert stlopt.METRICS["new"].params == {"nu": 1.0}
    assert stlopt.METRICS["smooth"].params == {"k_or": 10.0, "k_and": 10.0}


# ------------------------------------------------------------------ numerics
@pytest.mark.parametrize(("metric", "kw"), [("lse", {"k": 1e4}),
                                            ("smooth", {"k_or": 1e4, "k_and": 1e4}),
                                            ("new", {"nu": 1e4})])
def test_no_overflow_for_large_k_times_robustness(metric, kw):
    x = np.array([1.0, -1.0, 0.5, 2.0, -0.25] * 20)
    tr = Trace.from_arrays(dt=1.0, x=x)
    for spec, space in [("F[0,99] x > 0", 2.0), ("G[0,99] x > 0", -1.0),
                        ("x > 0.5 & x < 3", 0.5)]:
        value = robustness(spec, tr, metric, **kw)
        assert math.isfinite(value)
        assert value == pytest.approx(space, abs=1e-3)  # all tend to space robustness


def test_windows_of_a_million_samples():
    rng = np.random.default_rng(10)
    x = rng.normal(size=1_000_001)
    tr = Trace.from_arrays(dt=1e-5, x=x)
    space = robustness("F[0,10] x > 0", tr)
    for metric, kw in [("lse", {"k": 50.0}), ("smooth", {"k_or": 50.0, "k_and": 50.0}),
                       ("agm", {"scale": 10.0})]:
        value = robustness("F[0,10] x > 0", tr, metric, **kw)
        assert math.isfinite(value)
    # LSE is within log(N)/k above the max
    lse = robustness("F[0,10] x > 0", tr, "lse", k=50.0)
    assert space < lse <= space + math.log(1_000_001) / 50
    # AGM: some value is positive, so the mean of the positive parts of x/10
    agm = robustness("F[0,10] x > 0", tr, "agm", scale=10.0)
    assert agm == pytest.approx(np.maximum(x / 10, 0).mean(), rel=1e-9)


def test_new_at_zero_minimum_and_ties():
    ops = Ops("new", nu=1.0)
    tr = Trace.from_arrays(dt=1.0, a=[0.0, 2.0, -1.0], b=[3.0, 2.0, -1.0])
    sig = robustness("a >= 0 & b >= 0", tr, "new", at="all").values
    assert sig[0] == 0.0  # r_min = 0
    assert sig[1] == pytest.approx(2.0)  # ties: the common value
    assert sig[2] == pytest.approx(-1.0)
    assert ops.AND([2.0, 2.0]) == pytest.approx(2.0)
    # continuity through r_min = 0
    eps = 1e-9
    near = Trace.from_arrays(dt=1.0, a=[eps, -eps], b=[1.0, 1.0])
    values = robustness("a >= 0 & b >= 0", near, "new", at="all").values
    assert np.all(np.abs(values) < 1e-8)


@pytest.mark.parametrize("route", ["segmented", "dense", "guarded", "nary"])
@pytest.mark.parametrize("nu", [1.0, 2.5])
def test_new_kernel_routes_match_the_definition(monkeypatch, route, nu):
    """Each of NEW's evaluation routes (`kernels.new_windows`), forced, against the
    plain definition (`reference.NEW`), on signals whose window minimum changes at
    every step, in long runs, and through 0: the windows' full-window routes
    (segmented, dense; clipped windows at the end take the guarded form), the guarded
    form alone (torch's and clipped windows' route) and the n-ary fast route."""
    from stlopt.semantics.kernels import new_windows
    from stlopt.semantics.new import _and_axis

    monkeypatch.setattr(new_windows, "_SEGMENT_COST", 0 if route == "segmented" else 10**9)
    monkeypatch.setattr(new_windows, "_SEGMENT_BUDGET", 256)  # many chunks, runs cut across
    if route == "guarded":
        monkeypatch.setattr(new_windows, "_MIN_FAST_WINDOWS", 10**9)
    AND = Ops("new", nu=nu).AND
    rng = np.random.default_rng(11)
    w = 40
    signals = [np.linspace(-1, 2, 900),  # a new minimum every step
               np.repeat(rng.choice([-2.0, -0.5, 0.0, 0.7, 3.0], size=30), 30),  # long runs
               np.round(rng.normal(size=900), 1)]  # ties
    for x in signals:
        T = x.shape[0]
        if route == "nary":  # w arguments, T - w + 1 columns
            view = np.lib.stride_tricks.sliding_window_view(x, w)
            got = new_windows.and_list(np, list(view.T), nu, _and_axis)
        else:  # every window, clipped at the end
            view = [x[i : i + w] for i in range(T)]
            got = new_windows.window_and(np, x, w, T, nu, _and_axis)
        ref = np.array([AND(list(v)) for v in view])
        np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-14, err_msg=f"{route} {nu}")


def test_new_with_subnormal_minimum():
    """A window minimum of 1e-310 (nu / r overflows): finite values, the same as the
    guarded form gives, on a trace long enough for the fast route."""
    from stlopt.semantics.new import _and_axis

    x = np.full(300, 0.5)
    x[100], x[200] = -1e-310, 1e-310
    tr = Trace.from_arrays(dt=0.01, x=x)
    got = robustness("G[0,1] x > 0", tr, "new", at="all").values
    view = np.lib.stride_tricks.sliding_window_view(np.r_[x, np.full(100, np.inf)], 101)[:300]
    np.testing.assert_allclose(got, _and_axis(np, view, 1.0), rtol=1e-12, atol=0)
    nary = robustness("x > 0 & x > -1 & x < 2", tr, "new", at="all").values
    assert np.all(np.isfinite(nary)) and nary[100] < 0 < nary[200]


def test_cli_metric_all_prints_seven_rows(tmp_path, capsys):
    from stlopt.cli import main

    path = tmp_path / "t.csv"
    path.write_text("t,x,y\n" + "\n".join(f"{i * 0.5},{0.5 + 0.02 * i},0" for i in range(9)))
    spec = "F[0,2] (x > 0.55 & y < 0.1)"
    assert main(["eval", spec, str(path), "--metric", "all", "--bounds", "x=0:1",
                 "--bounds", "y=-1:1"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = out[2:2 + len(stlopt.METRICS)]
    assert [line.split()[0] for line in rows] == list(stlopt.METRICS)
    assert main(["eval", spec, str(path), "--metric", "all", "--json", "--param", "nu=2",
                 "--bounds", "x=0:1", "--bounds", "y=-1:1"]) == 0
    import json

    data = json.loads(capsys.readouterr().out)
    assert list(data["metrics"]) == list(stlopt.METRICS)
    assert data["metrics"]["new"]["params"] == {"nu": 2.0}
    assert main(["eval", spec, str(path), "--metric", "new", "--param", "nu=2"]) == 0
    assert main(["eval", spec, str(path), "--metric", "agm"]) == 1
    assert "has no bounds" in capsys.readouterr().err


def test_new_on_torch_keeps_float64_parameters():
    """nu = 0.3 is not a float32: torch's weights must use it at double precision (a
    `where` of two Python scalars is float32 on torch)."""
    rng = np.random.default_rng(12)
    x = rng.normal(size=(2, 200))
    spec = "G[0,1] x > -1 & F[0,2] x > 0.5 | x > 0.2 & x < 0.9"
    ref = robustness(spec, Trace.from_arrays(dt=0.05, x=x), "new", at="all", nu=0.3).values
    got = robustness(spec, Trace.from_arrays(dt=0.05, x=torch.tensor(x)), "new", at="all",
                     nu=0.3).values
    np.testing.assert_allclose(got.numpy(), ref, rtol=1e-13, atol=1e-15)
