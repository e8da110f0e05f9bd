"""Differential test: space robustness against RTAMT's discrete-time offline monitor.

500 random formulas (every operator, nested temporal operators, n-ary and/or,
arithmetic predicates) on random traces; stlopt's signal must equal RTAMT's at every
sample within 1e-9 (both clip windows at the trace end, and both give +-inf for an
empty window, so the comparison covers every sample, infinities included). RTAMT has
no bounded release, so release goes over as its until dual.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

import stlopt
from stlopt.properties.generate import CHANNELS, random_formula, random_trace_arrays
from stlopt.stl.ast import (
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
    Neg,
    Not,
    Or,
    Predicate,
    Release,
    Until,
    Var,
)

rtamt = pytest.importorskip("rtamt")


def _expr(e, dt):
    if isinstance(e, Var):
        return e.name
    if isinstance(e, Const):
        return f"({e.value!r})" if e.value >= 0 else f"(0 - {-e.value!r})"
    if isinstance(e, Neg):
        return f"(0 - {_expr(e.operand, dt)})"
    if isinstance(e, Abs):
        return f"abs({_expr(e.operand, dt)})"
    assert isinstance(e, BinOp)
    return f"({_expr(e.left, dt)} {e.op} {_expr(e.right, dt)})"


def to_rtamt(f, dt: float) -> str:
    """stlopt formula -> RTAMT text, intervals in samples (RTAMT runs at period 1)."""
    def iv(i):
        return f"[{round(i.a / dt)}:{round(i.b / dt)}]"

    r = lambda g: to_rtamt(g, dt)  # noqa: E731
    if isinstance(f, Predicate):
        return f"({_expr(f.lhs, dt)} {f.op} {_expr(f.rhs, dt)})"
    if isinstance(f, Not):
        return f"(not {r(f.child)})"
    if isinstance(f, And):
        return "(" + " and ".join(r(c) for c in f.children) + ")"
    if isinstance(f, Or):
        return "(" + " or ".join(r(c) for c in f.children) + ")"
    if isinstance(f, Always):
        return f"(always{iv(f.interval)} {r(f.child)})"
    if isinstance(f, Eventually):
        return f"(eventually{iv(f.interval)} {r(f.child)})"
    if isinstance(f, Until):
        return f"({r(f.left)} until{iv(f.interval)} {r(f.right)})"
    assert isinstance(f, Release)
    return f"(not ((not {r(f.left)}) until{iv(f.interval)} (not {r(f.right)})))"


def rtamt_signal(f, data: dict, dt: float) -> np.ndarray:
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for c in CHANNELS:
        spec.declare_var(c, "float")
    spec.spec = to_rtamt(f, dt)
    spec.parse()
    T = len(next(iter(data.values())))
    result = spec.evaluate({"time": list(range(T)), **{c: list(v) for c, v in data.items()}})
    return np.array([v for _, v in result], dtype=float)


@pytest.mark.parametrize("chunk", range(5))
def test_space_matches_rtamt(chunk):
    rng = random.Random(chunk)
    nrng = np.random.default_rng(chunk)
    operators: set[str] = set()
    for i in range(100):
        dt = 1.0 if i % 2 else 0.1
        f = random_formula(rng, depth=3, dt=dt)
        T = int(nrng.integers(3, 120))
        data = random_trace_arrays(nrng, T)
        ours = stlopt.robustness(f, stlopt.Trace.from_arrays(dt=dt, **data), at="all").values
        theirs = rtamt_signal(f, data, dt)
        text = stlopt.to_text(f)
        assert ours.shape == theirs.shape, text
        assert np.array_equal(np.isinf(ours), np.isinf(theirs)), text
        finite = np.isfinite(ours)
        np.testing.assert_allclose(ours[finite], theirs[finite], rtol=0, atol=1e-9, err_msg=text)
        np.testing.assert_array_equal(ours[~finite], theirs[~finite], err_msg=text)
        operators.update(type(n).__name__ for n in _nodes(f))
    assert {"Always", "Eventually", "Until", "Release", "And", "Or", "Not"} <= operators


def _nodes(f):
    from stlopt.stl.transforms import children

    yield f
    for c in children(f):
        yield from _nodes(c)
