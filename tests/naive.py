"""A naive reference evaluator written straight from docs/semantics.md (sections 3 and 5),
for differential tests.

Plain Python floats and loops, O(T * w) windows, every n-ary operator applied to the
list of its arguments exactly as the formulas read. The operators are each metric's
plain mathematics (`stlopt.semantics.reference`, named by its registry entry), which
shares no code with the kernels and the evaluator, so that agreement means something;
a metric registered from outside (a plug-in, a test's toy) is checked the same way.

``exact=True`` evaluates every operator in mpmath at 60 significant digits on the
predicates' float64 values (computed in float, as stlopt computes them): a reference
whose own rounding error is far below float64's, for precision tests.
"""

from __future__ import annotations

import math

from stlopt.stl.ast import (
    Abs,
    Always,
    And,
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
from stlopt.stl.transforms import nnf

INF = math.inf


class _Float:
    exp, log, log1p, expm1 = math.exp, math.log, math.log1p, math.expm1

    @staticmethod
    def num(v):
        return float(v)


class _Exact:
    def __init__(self):
        import mpmath

        self.mp = mpmath.MPContext()  # its own precision: the global context is untouched
        self.mp.dps = 60
        self.exp, self.log = self.mp.exp, self.mp.log
        self.log1p, self.expm1 = self.mp.log1p, self.mp.expm1

    def num(self, v):
        return self.mp.mpf(float(v))


def Ops(metric: str, exact: bool = False, **p):
    """The metric's plain AND / OR (its registry entry's ``reference`` class)."""
    from stlopt.registry import load
    from stlopt.semantics import METRICS

    return load(METRICS[metric].reference)(_Exact() if exact else _Float(), **p)


def _expr(e, ch, k):
    if isinstance(e, Var):
        return float(ch[e.name][k])
    if isinstance(e, Const):
        return e.value
    if isinstance(e, Neg):
        return -_expr(e.operand, ch, k)
    if isinstance(e, Abs):
        return abs(_expr(e.operand, ch, k))
    a, b = _expr(e.left, ch, k), _expr(e.right, ch, k)
    return {"+": a + b, "-": a - b, "*": a * b, "/": a / b if b else math.nan}[e.op]


def _raw(p, ch, k):
    v = _expr(p.lhs, ch, k) - _expr(p.rhs, ch, k)
    return v if p.op in (">", ">=") else -v


def _holds(p, ch, k):
    v = _raw(p, ch, k)
    return v > 0 if p.op in (">", "<") else v >= 0


def naive_signal(f, ch: dict, dt: float, metric: str, *, scale: float = 1.0, side="right",
                 exact: bool = False, **params) -> list:
    """The robustness signal (clipped windows) of ``f`` under ``metric`` (mpmath
    numbers with ``exact``)."""
    ops = Ops(metric, exact=exact, **params)
    T = len(next(iter(ch.values())))
    if ops.nnf:
        f = nnf(f)

    def off(iv):
        return math.ceil(iv.a / dt - 1e-9), math.floor(iv.b / dt + 1e-9)

    def rho(g, k):
        if isinstance(g, Predicate):
            if ops.from_runs:
                chi = 1.0 if _holds(g, ch, k) else -1.0
                j = 0
                step = 1 if side == "right" else -1
                nxt = k + step
                while 0 <= nxt < T and _holds(g, ch, nxt) == (chi > 0):
                    j += 1
                    nxt += step
                return chi * dt * j
            return ops.m.num(ops.normalise(_raw(g, ch, k), scale))
        if isinstance(g, Not):
            return -rho(g.child, k)
        if isinstance(g, And):
            return ops.AND([rho(c, k) for c in g.children])
        if isinstance(g, Or):
            return ops.OR([rho(c, k) for c in g.children])
        a, b = off(g.interval)
        window = [k + j for j in range(a, b + 1) if k + j < T]
        if isinstance(g, (Always, Eventually)):
            if not window:
                return INF if isinstance(g, Always) else -INF
            return ops.window([rho(g.child, i) for i in window], isinstance(g, Eventually))
        if isinstance(g, Release) and not ops.nnf:
            return -rho(Until(g.interval, Not(g.left), Not(g.right)), k)
        # until; for smooth (NNF) release is the direct dual with AND and OR swapped
        inner, outer = (ops.AND, ops.OR) if isinstance(g, Until) else (ops.OR, ops.AND)
        terms = []
        for i in window:
            right = rho(g.right, i)
            if i == k:
                terms.append(right)
            else:
                terms.append(inner([right, inner([rho(g.left, q) for q in range(k, i)])]))
        if not terms:
            return -INF if isinstance(g, Until) else INF
        return outer(terms)

    return [rho(f, k) for k in range(T)]
