"""AGM at arguments of exactly 0: each operator follows its own definition.

The decision (agm.py's docstring): the paper's branch conditions as written, AND's
arithmetic branch on "some r <= 0", OR's on "some r > 0"; with negation ``-`` an
OR and its De Morgan form ``!(!a & !b)`` then differ where an argument is exactly 0,
deliberately (the formula as written decides). Hand-computed values, and every
route of each operator (n-ary node, long and short windows, until / release, NumPy
and torch) against the naive reference on signals full of exact zeros.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness

from naive import naive_signal

G = math.sqrt(1.5) - 1  # (prod (1 + r))^(1/2) - 1 at (0, 0.5)


def f64(values):
    return torch.tensor(values, dtype=torch.float64)


@pytest.mark.parametrize("mk", [np.array, f64], ids=["numpy", "torch"])
def test_or_and_its_de_morgan_form_differ_at_zero_by_definition(mk):
    tr = Trace.from_arrays(dt=1.0, a=mk([0.0, -0.5]), b=mk([-0.5, 0.0]))

    def agm(spec, **kw):
        return float(robustness(spec, tr, "agm", scale=1.0, **kw))

    # OR(0, -0.5): no argument > 0, the geometric branch 1 - sqrt((1 - 0)(1 + 0.5))
    assert agm("a > 0 | b > 0") == pytest.approx(-G, rel=1e-15)
    assert agm("F[0,1] a > 0") == pytest.approx(-G, rel=1e-15)  # the window: the same
    # !(!a & !b) = -AND(0, 0.5): some argument <= 0, the arithmetic branch (0 + 0) / 2
    assert agm("!(!(a > 0) & !(b > 0))") == 0.0
    assert agm("!G[0,1] !(a > 0)") == 0.0
    tr = Trace.from_arrays(dt=1.0, a=mk([0.0, 0.5]), b=mk([0.5, 0.0]))
    assert float(robustness("a > 0 & b > 0", tr, "agm", scale=1.0)) == 0.0
    assert float(robustness("G[0,1] a > 0", tr, "agm", scale=1.0)) == 0.0
    # !(!a | !b) = -OR(0, -0.5) = sqrt(1.5) - 1 > 0
    assert float(robustness("!(!(a > 0) | !(b > 0))", tr, "agm", scale=1.0)) == \
        pytest.approx(G, rel=1e-15)


@pytest.mark.parametrize("mk", [np.array, f64], ids=["numpy", "torch"])
def test_until_outer_or_at_zero(mk):
    # offsets 0, 1: psi(0) = 0 and AND(psi(1), phi(0)) = AND(-0.5, 1) = -0.25; the OR of
    # (0, -0.25) has no argument > 0: 1 - sqrt((1 - 0)(1 + 0.25))
    tr = Trace.from_arrays(dt=1.0, x=mk([1.0, 1.0]), y=mk([0.0, -0.5]))
    value = float(robustness("x > 0 U[0,1] y > 0", tr, "agm", scale=1.0))
    assert value == pytest.approx(1 - math.sqrt(1.25), rel=1e-15)
    # release is !(!phi U !psi): here minus the until above
    assert float(robustness("x < 0 R[0,1] y < 0", tr, "agm", scale=1.0)) == \
        pytest.approx(math.sqrt(1.25) - 1, rel=1e-15)


SPECS = ["F[0,3] x > 0", "G[0,3] x > 0", "F[0,40] x > 0", "G[2,60] x >= 0",
         "x > 0 | y > 0", "x > 0 | y > 0 | x < 0", "x > 0 & y >= 0 & x < 0.25",
         "!(!(x > 0) & !(y > 0))", "x > 0 U[0,5] y > 0", "x >= 0 R[1,4] y > 0",
         "F[0,3] (x > 0 | y > 0) & G[1,2] (x < 0 | y >= 0)"]


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_every_route_follows_the_definitions_at_zero(backend):
    rng = np.random.default_rng(17)
    T = 300
    x = rng.choice([0.0, 0.0, 0.25, -0.25, -0.5], size=T)  # many exact zeros
    y = rng.choice([0.0, 0.5, -0.5], size=T)
    x[100:160] = 0.0  # windows of zeros only
    y[200:260] = 0.0
    data = {"x": x, "y": y}
    chans = {k: torch.tensor(v) for k, v in data.items()} if backend == "torch" else data
    tr = Trace.from_arrays(dt=0.5, **chans)
    for spec in SPECS:
        got = np.asarray(robustness(spec, tr, "agm", at="all", scale=1.0).values)
        ref = np.array(naive_signal(stlopt.parse(spec), data, 0.5, "agm", scale=1.0))
        assert np.array_equal(np.isinf(got), np.isinf(ref)), spec
        fin = np.isfinite(ref)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-12, atol=1e-15, err_msg=spec)
        first = float(robustness(spec, tr, "agm", scale=1.0))  # few windows: direct
        assert first == pytest.approx(ref[0], rel=1e-12, abs=1e-15), spec
