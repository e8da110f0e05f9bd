"""A naive reference evaluator written straight from docs/semantics.md (sections 3 and 5),
for differential tests.

Plain Python floats and loops, O(T * w) windows, every n-ary operator applied to the
list of its arguments exactly as the formulas read. Deliberately shares no code with
stlopt.semantics, so that agreement means something.

``exact=True`` evaluates every operator in mpmath at 60 significant digits on the
predicates' float64 values (computed in float, as stlopt computes them): a reference
whose own rounding error is far below float64's, for precision tests.
"""

from __future__ import annotations

import math

from stlopt.spec.ast import (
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
from stlopt.spec.transforms import nnf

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


def _smooth_k(p, new, old):
    """smooth's sharpness by its role (``k_or`` / ``k_and``) or by its old alias."""
    return p.get(new, p.get(old, 10.0))


class Ops:
    def __init__(self, metric: str, exact: bool = False, **p):
        self.metric, self.p = metric, p
        self.m = _Exact() if exact else _Float()

    def _lse(self, vals):  # log sum exp, shifted by the max
        m = max(vals)
        if m in (INF, -INF):
            return m
        return m + self.m.log(sum(self.m.exp(v - m) for v in vals))

    def AND(self, r):
        m = self.metric
        if m in ("space", "time", "avg"):
            return min(r)
        if m in ("lse", "smooth"):
            k = self.p.get("k", 10.0) if m == "lse" else _smooth_k(self.p, "k_and", "k2")
            return -self._lse([-k * v for v in r]) / k
        if m == "agm":
            if any(v <= 0 for v in r):
                return sum(min(v, 0.0) for v in r) / len(r)
            return self.m.exp(sum(self.m.log1p(v) for v in r) / len(r)) - 1
        if m == "new":
            nu = self.p.get("nu", 1.0)
            rmin = min(r)
            if rmin in (INF, -INF):
                return rmin
            if rmin == 0:
                return 0.0
            rt = [(v - rmin) / rmin if v != INF else (INF if rmin > 0 else -INF) for v in r]
            if rmin < 0:
                num = sum(rmin * self.m.exp(t) * self.m.exp(nu * t) for t in rt)
                den = sum(self.m.exp(nu * t) for t in rt)
            else:
                ws = [self.m.exp(-nu * t) for t in rt]
                num = sum(v * w for v, w in zip(r, ws, strict=True) if w > 0)
                den = sum(ws)
            return num / den
        raise ValueError(m)

    def OR(self, r):
        m = self.metric
        if m in ("space", "time", "avg"):
            return max(r)
        if m == "lse":
            k = self.p.get("k", 10.0)
            return self._lse([k * v for v in r]) / k
        if m == "smooth":
            k = _smooth_k(self.p, "k_or", "k1")
            top = max(r)
            if top in (INF, -INF):
                return top
            ws = [self.m.exp(k * (v - top)) for v in r]
            return sum(v * w for v, w in zip(r, ws, strict=True) if w > 0) / sum(ws)
        if m == "agm":
            if any(v > 0 for v in r):
                return sum(max(v, 0.0) for v in r) / len(r)
            return 1 - self.m.exp(sum(self.m.log1p(-v) for v in r) / len(r))
        if m == "new":
            return -self.AND([-v for v in r])
        raise ValueError(m)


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
    if metric == "smooth":
        f = nnf(f)

    def off(iv):
        return math.ceil(iv.a / dt - 1e-9), math.floor(iv.b / dt + 1e-9)

    def rho(g, k):
        if isinstance(g, Predicate):
            if metric == "time":
                chi = 1.0 if _holds(g, ch, k) else -1.0
                j = 0
                step = 1 if side == "right" else -1
                nxt = k + step
                while 0 <= nxt < T and _holds(g, ch, nxt) == (chi > 0):
                    j += 1
                    nxt += step
                return chi * dt * j
            v = _raw(g, ch, k)
            return ops.m.num(max(-1.0, min(1.0, v / scale)) if metric == "agm" else v)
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
            vals = [rho(g.child, i) for i in window]
            if metric == "avg":
                return _avg(vals, isinstance(g, Eventually))
            return ops.AND(vals) if isinstance(g, Always) else ops.OR(vals)
        if isinstance(g, Release) and metric != "smooth":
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


def _avg(vals, is_f):
    N = len(vals)
    run = []
    for v in vals:
        run.append(v if not run else (max(run[-1], v) if is_f else min(run[-1], v)))
    last = run[-1]
    if is_f:
        return sum(max(m, 0.0) for m in run) / N if last > 0 else last
    return last if last > 0 else sum(min(m, 0.0) for m in run) / N
