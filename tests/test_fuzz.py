"""The properties of ``bench/fuzz.py``, on small formulas and traces, for CI.

The full fuzzer (hundreds of thousands of cases, CSV / TOML / CLI mutations, shrinking)
is run by hand; this keeps its core properties in every test run, with Hypothesis:

- every metric, at t0 and as a signal, either returns a value or raises `stlopt.Error`;
  no other exception, no NaN, shapes as documented;
- ``parse(str(phi)) == phi``;
- space, time, avg and new agree in sign with `stlopt.satisfied` (value > 0 means
  satisfied, value < 0 violated), smooth is never positive on a violation (README);
- on torch (float64), every metric's values equal NumPy's (rtol 1e-9, atol 1e-12), and
  the differentiable metrics' gradients hold no NaN (formulas without division: ``x / y``
  with ``y`` crossing 0 gives ``inf`` inside a finite predicate, and autograd NaN there).
"""

from __future__ import annotations

import contextlib
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stlopt
from stlopt.stl.ast import (
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
    Interval,
    Neg,
    Not,
    Or,
    Predicate,
    Release,
    Until,
    Var,
)

METRICS = tuple(stlopt.METRICS)
SOUND = ("space", "time", "avg", "new")
DIFFERENTIABLE = stlopt.METRICS.differentiable()
CHANNELS = ("x", "y")
CONSTANTS = (0.0, 1.0, -1.0, 0.5, 2.0, 0.25, 1e-12, -1e-12, 1e12, -1e12)
VALUES = (0.0, 1.0, -1.0, 0.5, -0.5, 2.0, -2.5, 3.0, 1e-12, -1e-12, 1e12, -1e12)
DTS = (1.0, 0.5, 0.1, 0.25, 1 / 3)

# ---------------------------------------------------------------- strategies
variables = st.sampled_from(CHANNELS).map(Var)
constants = st.sampled_from(CONSTANTS).map(Const)


def _extend(e: st.SearchStrategy) -> st.SearchStrategy:
    return st.one_of(
        e.map(Abs),
        # the parser folds "-3" into Const(-3): Neg(Const) is not a formula it builds
        e.filter(lambda n: not isinstance(n, Const)).map(Neg),
        st.builds(BinOp, st.sampled_from("+-*"), e, e),
        # a divisor that is never the constant 0 (the parser refuses those)
        st.builds(BinOp, st.just("/"), e, variables | constants.filter(lambda c: c.value != 0)),
    )


expressions = st.recursive(variables | constants, _extend, max_leaves=3)
predicates = st.builds(Predicate, expressions, st.sampled_from((">", ">=", "<", "<=")),
                       variables | constants)
# intervals in sample offsets; a case scales them by its dt
offsets = st.tuples(st.integers(0, 4), st.integers(0, 4)).map(
    lambda ab: Interval(float(min(ab)), float(max(ab))))


def _formulas(f: st.SearchStrategy) -> st.SearchStrategy:
    return st.one_of(
        f.map(Not),
        st.lists(f, min_size=2, max_size=3).map(lambda cs: And(tuple(cs))),
        st.lists(f, min_size=2, max_size=3).map(lambda cs: Or(tuple(cs))),
        st.builds(Always, offsets, f),
        st.builds(Eventually, offsets, f),
        st.builds(Until, offsets, f, f),
        st.builds(Release, offsets, f, f),
    )


formulas = st.recursive(predicates, _formulas, max_leaves=5)


def scaled(f, dt: float):
    """``f`` with every interval [a, b] (in samples) turned into [a dt, b dt] seconds."""
    if isinstance(f, Predicate):
        return f
    if isinstance(f, Not):
        return Not(scaled(f.child, dt))
    if isinstance(f, (And, Or)):
        return type(f)(tuple(scaled(c, dt) for c in f.children))
    i = Interval(f.interval.a * dt, f.interval.b * dt)
    if isinstance(f, (Always, Eventually)):
        return type(f)(i, scaled(f.child, dt))
    return type(f)(i, scaled(f.left, dt), scaled(f.right, dt))


@st.composite
def cases(draw):
    dt = draw(st.sampled_from(DTS))
    phi = scaled(draw(formulas), dt)
    T = draw(st.integers(1, 12))
    chans = {c: np.array(draw(st.lists(st.sampled_from(VALUES), min_size=T, max_size=T)))
             for c in CHANNELS}
    bounds = {c: (float(v.min()) - 1.0, float(v.max()) + 1.0) for c, v in chans.items()}
    return phi, chans, dt, bounds


def _has_division(f) -> bool:
    text = stlopt.to_text(f)
    return "/" in text


def _outcome(fn):
    """The value, or None for a `stlopt.Error` (anything else propagates: a failure)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return fn()
        except stlopt.Error:
            return None


# ---------------------------------------------------------------------- tests
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_metrics_printer_and_signs(case):
    phi, chans, dt, bounds = case
    text = stlopt.to_text(phi)
    assert stlopt.parse(text) == phi, text
    tr = stlopt.Trace(chans, dt=dt, bounds=bounds)
    for at in (None, "all"):
        sat = _outcome(lambda at=at: stlopt.satisfied(phi, tr, at=at))
        for m in METRICS:
            out = _outcome(lambda m=m, at=at: stlopt.robustness(phi, tr, m, at=at))
            if out is None:
                continue
            values = np.asarray(out.values if at == "all" else out, dtype=float)
            assert values.shape == ((tr.T,) if at == "all" else ()), (m, at, text)
            assert not np.isnan(values).any(), (m, at, text)
            if sat is None:
                continue
            s = np.asarray(sat.values if at == "all" else sat, dtype=bool)
            if m in SOUND or m == "smooth":
                assert not ((values > 0) & ~s).any(), (m, at, "positive on a violation", text)
            if m in SOUND:
                assert not ((values < 0) & s).any(), (m, at, "negative on a satisfaction", text)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_torch_agrees_with_numpy(case):
    torch = pytest.importorskip("torch")
    phi, chans, dt, bounds = case
    tr = stlopt.Trace(chans, dt=dt, bounds=bounds)
    check_grad = not _has_division(phi)
    for m in METRICS:
        grad = m in DIFFERENTIABLE
        leaves = {c: torch.tensor(v, dtype=torch.float64, requires_grad=grad)
                  for c, v in chans.items()}
        tt = stlopt.Trace(leaves, dt=dt, bounds=bounds)
        terms = []
        for at in (None, "all"):
            ref = _outcome(lambda m=m, at=at: stlopt.robustness(phi, tr, m, at=at))
            with contextlib.nullcontext() if grad else torch.no_grad():
                out = _outcome(lambda m=m, at=at, tt=tt: stlopt.robustness(phi, tt, m, at=at))
            assert (ref is None) == (out is None), (m, at, stlopt.to_text(phi))
            if out is None:
                continue
            tv = out.values if at == "all" else out
            nv = np.asarray(ref.values if at == "all" else ref, dtype=float)
            got = tv.detach().numpy()
            assert ((got == nv) | np.isclose(got, nv, rtol=1e-9, atol=1e-12)).all(), (
                m, at, stlopt.to_text(phi), got, nv)
            terms.append(tv[torch.isfinite(tv)].sum())
        if grad and check_grad and terms:
            loss = sum(terms)
            if loss.requires_grad:
                loss.backward()
                for c, leaf in leaves.items():
                    assert leaf.grad is None or not torch.isnan(leaf.grad).any(), (
                        m, c, stlopt.to_text(phi))
