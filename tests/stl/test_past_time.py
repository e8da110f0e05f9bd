"""Past-time operators (once, historically, since, prev): the language, the evaluator, and
a differential test of space robustness against RTAMT's past-time operators.

RTAMT (discrete time, offline) evaluates ``once``/``historically``/``since``/``prev`` over
the samples before each time, with the empty part of a window at the trace start as the
identity (-inf for once, +inf for historically and for prev at the first sample), as stlopt
does; so the whole signal is compared, infinities included.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

import stlopt
from rtamt_driver import rtamt_signal
from stlopt.errors import EvaluationError, SpecError
from stlopt.properties.generate import random_mixed_formula, random_trace_arrays
from stlopt.stl import channels, nnf
from stlopt.stl.ast import (
    Always,
    And,
    Eventually,
    Formula,
    Historically,
    Not,
    Once,
    Or,
    Predicate,
    Release,
    Since,
    Trigger,
    Until,
)
from stlopt.stl.transforms import children

# ------------------------------------------------------------------ the language


@pytest.mark.parametrize(("text", "expected"), [
    ("O[0, 2] x > 0", "O[0, 2] x > 0"),
    ("once[0:2] x > 0", "O[0, 2] x > 0"),
    ("historically[1:3] x > 0", "H[1, 3] x > 0"),
    ("H [1, 3] x > 0", "H[1, 3] x > 0"),
    ("x > 0 since[0:2] y > 0", "x > 0 S[0, 2] y > 0"),
    ("x > 0 S[0, 2] (y > 0 S[1, 1] z > 0)", "x > 0 S[0, 2] y > 0 S[1, 1] z > 0"),
    ("prev prev x > 0", "prev prev x > 0"),
    ("sprev x > 0", "sprev x > 0"),
    ("x > 0 trigger[0, 1] y > 0", "x > 0 trigger[0, 1] y > 0"),
    ("F[0, 1] O[0, 1] x > 0 & G[0, 2] (x > 0 S[0, 1] y < 1)",
     "F[0, 1] O[0, 1] x > 0 & G[0, 2] (x > 0 S[0, 1] y < 1)"),
])
def test_parse_and_print(text, expected):
    f = stlopt.parse(text)
    assert str(f) == expected
    assert stlopt.parse(str(f)) == f


def test_one_letter_names_stay_channels():
    """O, H and S are operators only before an interval: older specs with such channels read
    as before."""
    f = stlopt.parse("H > 0.5 & O < 1 & S >= 0")
    assert channels(f) == {"H", "O", "S"}
    tr = stlopt.Trace.from_arrays(dt=1.0, H=[1.0], O=[0.0], S=[2.0])
    assert float(stlopt.robustness(f, tr)) == 0.5


def test_nnf_duals():
    assert nnf(stlopt.parse("!O[0, 1] x > 0")) == stlopt.parse("H[0, 1] x <= 0")
    assert nnf(stlopt.parse("!H[0, 1] x > 0")) == stlopt.parse("O[0, 1] x <= 0")
    assert nnf(stlopt.parse("!(x > 0 S[0, 1] y > 0)")) == stlopt.parse(
        "x <= 0 trigger[0, 1] y <= 0")
    assert nnf(stlopt.parse("!prev x > 0")) == stlopt.parse("sprev x <= 0")
    assert nnf(stlopt.parse("!sprev x > 0")) == stlopt.parse("prev x <= 0")


def test_reversed_and_empty_intervals_refused():
    with pytest.raises(SpecError, match="reversed interval"):
        stlopt.parse("O[2, 1] x > 0")
    tr = stlopt.Trace.from_arrays(dt=1.0, x=[1.0, 2.0])
    with pytest.raises(EvaluationError, match=r"O\[0.2, 0.4\] holds no sample"):
        stlopt.robustness("O[0.2, 0.4] x > 0", tr)


# ------------------------------------------------------------------ hand-computed values
X = np.array([0.0, 1.0, 3.0, -1.0, 2.0, 0.5])
Y = np.array([1.0, -1.0, 2.0, 0.0, 1.0, -2.0])
INF = np.inf


@pytest.mark.parametrize(("text", "expected"), [
    ("O[0, 2] x > 0", [0, 1, 3, 3, 3, 2]),
    ("H[1, 3] x > 0", [INF, 0, 0, 0, -1, -1]),  # sample 0 has no past: the identity
    ("O[1, 3] x > 0", [-INF, 0, 1, 3, 3, 3]),
    ("prev x > 0", [INF, 0, 1, 3, -1, 2]),
    ("sprev x > 0", [-INF, 0, 1, 3, -1, 2]),
    # k = 3: max(y3 = 0, min(y2, x3) = -1, min(y1, x2, x3) = -1) = 0
    ("x > 0 S[0, 2] y > 0", [1, 1, 2, 0, 1, 0.5]),
    ("x > 0 S[1, 2] y > 0", [-INF, 1, 1, -1, 0, 0.5]),  # k = 1: min(y0, x1) = 1
    # the future sees the past: F[0, 1] of prev at k reads x at k - 1 and k
    ("F[0, 1] prev x > 0", [INF, 1, 3, 3, 2, 2]),
])
def test_space_values(text, expected):
    tr = stlopt.Trace.from_arrays(dt=1.0, x=X, y=Y)
    got = stlopt.robustness(text, tr, at="all").values
    np.testing.assert_array_equal(got, np.array(expected, dtype=float))


def test_value_at_a_time_reads_the_past():
    """A value at t = 3 reads the samples before it (not a trace starting at t)."""
    tr = stlopt.Trace.from_arrays(dt=1.0, x=X, y=Y)
    assert float(stlopt.robustness("O[0, 2] x > 0", tr, at=3.0)) == 3.0
    assert float(stlopt.robustness("H[0, 3] x > -2", tr, at=5.0)) == 1.0


def test_boolean_satisfaction():
    tr = stlopt.Trace.from_arrays(dt=1.0, x=X, y=Y)
    sat = stlopt.satisfied("O[1, 2] x > 2", tr, at="all").values
    np.testing.assert_array_equal(sat, [False, False, False, True, True, False])


# ------------------------------------------------------------------ every metric
def _mirror(f: Formula) -> Formula:
    """Future <-> past: the formula whose value on the reversed trace is ``f``'s value."""
    swap = {Once: Eventually, Historically: Always, Eventually: Once, Always: Historically,
            Since: Until, Until: Since, Trigger: Release, Release: Trigger}
    if isinstance(f, Predicate):
        return f
    if isinstance(f, Not):
        return Not(_mirror(f.child))
    if isinstance(f, (And, Or)):
        return type(f)(tuple(_mirror(c) for c in f.children))
    if isinstance(f, (Once, Historically, Always, Eventually)):
        return swap[type(f)](f.interval, _mirror(f.child))
    return swap[type(f)](f.interval, _mirror(f.left), _mirror(f.right))


MIRRORED = ["O[0, 3] x > 0.2", "H[1, 2] (x > 0 | y < 0.5)", "x > -1 S[0, 3] y > 0.4",
            "!(x > 0 S[1, 2] y > 0)", "H[0, 2] O[1, 2] x > y", "O[0, 2] x > 0 & H[0, 1] y < 1"]
PARAMS = {"space": {}, "lse": {"k": 5.0}, "smooth": {"k_or": 5.0, "k_and": 5.0}, "agm": {},
          "new": {"nu": 2.0}}


@pytest.mark.parametrize("metric", sorted(PARAMS))
@pytest.mark.parametrize("text", MIRRORED)
def test_past_is_the_mirrored_future(metric, text):
    """Every window-symmetric metric's past window is its future window on the reversed
    trace: the value at k is the mirrored formula's at T - 1 - k."""
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-1, 1, 12).round(2), rng.uniform(-1, 1, 12).round(2)
    kw = {"bounds": {"x": (-1, 1), "y": (-1, 1)}} if metric == "agm" else {}
    f = stlopt.parse(text)
    ours = stlopt.robustness(f, stlopt.Trace.from_arrays(dt=1.0, x=x, y=y, **kw), metric,
                             at="all", **PARAMS[metric]).values
    rev = stlopt.Trace.from_arrays(dt=1.0, x=x[::-1].copy(), y=y[::-1].copy(), **kw)
    mirrored = stlopt.robustness(_mirror(f), rev, metric, at="all", **PARAMS[metric]).values
    np.testing.assert_allclose(ours, mirrored[::-1], rtol=1e-12, atol=1e-12)
    assert np.isfinite(ours[4:]).all()


def test_avg_refuses_past_time_with_the_reason():
    tr = stlopt.Trace.from_arrays(dt=1.0, x=X)
    with pytest.raises(EvaluationError, match=r"avg.*past-time.*O\[0, 2\]"):
        stlopt.robustness("O[0, 2] x > 0", tr, "avg")


def test_time_robustness_composes_past_windows_by_min_max():
    """Time robustness keeps its predicates (run lengths) and composes by the space
    recursion, so a past window is a max / min over the predicates' time values."""
    tr = stlopt.Trace.from_arrays(dt=1.0, x=X)
    theta = stlopt.robustness("x > 0", tr, "time", at="all").values
    once = stlopt.robustness("O[0, 1] x > 0", tr, "time", at="all").values
    np.testing.assert_array_equal(once, np.maximum(theta, np.r_[-np.inf, theta[:-1]]))


# ------------------------------------------------------------------ RTAMT differential test
rtamt = pytest.importorskip("rtamt")


def _nodes(f: Formula):
    yield f
    for c in children(f):
        yield from _nodes(c)


@pytest.mark.parametrize("chunk", range(4))
def test_past_time_matches_rtamt(chunk):
    """100 % agreement on 100 random past / mixed formulas per chunk."""
    rng = random.Random(1000 + chunk)
    nrng = np.random.default_rng(1000 + chunk)
    seen: set[str] = set()
    for i in range(100):
        dt = 1.0 if i % 2 else 0.1
        f = random_mixed_formula(rng, 3, dt)
        T = int(nrng.integers(3, 80))
        data = random_trace_arrays(nrng, T)
        ours = stlopt.robustness(f, stlopt.Trace.from_arrays(dt=dt, **data), at="all").values
        theirs = rtamt_signal(f, data, dt)
        text = stlopt.to_text(f)
        assert ours.shape == theirs.shape, text
        np.testing.assert_array_equal(np.isinf(ours), np.isinf(theirs), err_msg=text)
        finite = np.isfinite(ours)
        np.testing.assert_allclose(ours[finite], theirs[finite], rtol=0, atol=1e-9,
                                   err_msg=text)
        np.testing.assert_array_equal(ours[~finite], theirs[~finite], err_msg=text)
        seen.update(type(n).__name__ for n in _nodes(f))
    assert {"Once", "Historically", "Since", "Prev"} <= seen
