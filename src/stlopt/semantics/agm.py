"""AGM robustness: arithmetic-geometric mean (Mehdipour, Vasile & Belta 2019).

Predicates are normalised to [-1, 1] first: each is divided by a scale, by default
the largest |f| over the box of the trace's (or task's) channel bounds, found by
interval arithmetic over the predicate's expression (exact for predicates linear in
each channel, the usual ``x > c``; an upper bound otherwise, which still keeps values
in [-1, 1]). ``scale=`` sets one scale for every predicate, ``scales=`` a scale per
predicate (keyed by its text, as printed). Values still outside [-1, 1] are clipped
and counted: a `NormalizationWarning` says how many, never silently.

With ``[r]- = min(r, 0)``, ``[r]+ = max(r, 0)`` and m arguments (metrics.md section 6):
``AND(r) = (1/m) sum [r_i]-`` if some r_i <= 0, else ``(prod (1 + r_i))^(1/m) - 1``;
``OR(r) = (1/m) sum [r_i]+`` if some r_i > 0, else ``1 - (prod (1 - r_i))^(1/m)``.
Both are carried as additive states (count, count of the branch condition, sum of the
clipped parts, sum of log1p terms), so windows take the O(T) block scheme with sums,
and a clipped window divides by the samples it has. Geometric means as
``expm1(mean(log1p(.)))``.
Claims (seed paper Table I): weakly smooth, sound, shadow-lifting; not convergent,
not scale-invariant. (Measured: discontinuous where an argument crosses 0.)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

from ..errors import EvaluationError
from ..spec.ast import Abs, BinOp, Const, Expr, Formula, Neg, Predicate, Var
from ..spec.printer import to_text
from ..spec.transforms import predicates
from .base import Aggregator, AggregatorSemantics, PredicateContext
from .windows import ADD, Monoid

__all__ = ["AGM", "NormalizationWarning", "expression_range"]

_SUMS = Monoid((0.0, 0.0, 0.0, 0.0), (ADD, ADD, ADD, ADD))


class NormalizationWarning(UserWarning):
    """AGM clipped predicate values that fell outside [-1, 1] after scaling; ``count``
    says how many."""

    def __init__(self, message: str, count: int = 0) -> None:
        super().__init__(message)
        self.count = count


def _and_lift(xp: Any, r: Any) -> tuple[Any, ...]:
    one = xp.ones_like(r)
    return (one, xp.astype(r <= 0, r.dtype), xp.minimum(r, 0.0), xp.log1p(xp.maximum(r, 0.0)))


def _and_finish(xp: Any, s: tuple[Any, ...]) -> Any:
    count, nonpos, neg, logs = s
    m = xp.maximum(count, 1.0)
    value = xp.where(nonpos > 0, neg / m, xp.expm1(logs / m))
    return xp.where(count == 0, math.inf, value)


def _or_lift(xp: Any, r: Any) -> tuple[Any, ...]:
    one = xp.ones_like(r)
    return (one, xp.astype(r > 0, r.dtype), xp.maximum(r, 0.0), xp.log1p(-xp.minimum(r, 0.0)))


def _or_finish(xp: Any, s: tuple[Any, ...]) -> Any:
    count, pos, total, logs = s
    m = xp.maximum(count, 1.0)
    value = xp.where(pos > 0, total / m, -xp.expm1(logs / m))
    return xp.where(count == 0, -math.inf, value)


def expression_range(e: Expr, bounds: Mapping[str, tuple[float, float]]) -> tuple[float, float]:
    """Interval arithmetic: a range that contains ``e`` over the box ``bounds``."""
    if isinstance(e, Var):
        return bounds[e.name]
    if isinstance(e, Const):
        return e.value, e.value
    if isinstance(e, Neg):
        lo, hi = expression_range(e.operand, bounds)
        return -hi, -lo
    if isinstance(e, Abs):
        lo, hi = expression_range(e.operand, bounds)
        if lo >= 0:
            return lo, hi
        if hi <= 0:
            return -hi, -lo
        return 0.0, max(-lo, hi)
    assert isinstance(e, BinOp)
    a, b = expression_range(e.left, bounds), expression_range(e.right, bounds)
    if e.op == "+":
        return a[0] + b[0], a[1] + b[1]
    if e.op == "-":
        return a[0] - b[1], a[1] - b[0]
    if e.op == "*":
        products = [x * y for x in a for y in b]
        return min(products), max(products)
    if b[0] <= 0 <= b[1]:
        return -math.inf, math.inf
    quotients = [x / y for x in a for y in b]
    return min(quotients), max(quotients)


class AGM(AggregatorSemantics):
    name = "agm"

    def __init__(self, scale: float | None = None,
                 scales: Mapping[str, float] | None = None) -> None:
        self.scale = scale
        self.scales = dict(scales or {})
        self.conj = Aggregator(_SUMS, _and_lift, _and_finish)
        self.disj = Aggregator(_SUMS, _or_lift, _or_finish)
        self._scale_of: dict[Predicate, float] = {}
        self.clipped = 0

    def check(self, formula: Formula, trace: Any) -> None:
        """Fix every predicate's scale before evaluating (and name what is missing)."""
        self._scale_of = {}
        self.clipped = 0
        texts = {to_text(p): p for p in predicates(formula)}
        unknown = sorted(set(self.scales) - set(texts))
        if unknown:
            raise EvaluationError(
                f"scales= names predicate(s) not in the formula: {', '.join(map(repr, unknown))}"
                f"; its predicates are {', '.join(map(repr, texts))}"
            )
        for text, p in texts.items():
            self._scale_of[p] = self._scale_for(p, text, trace)

    def _scale_for(self, p: Predicate, text: str, trace: Any) -> float:
        if text in self.scales:
            return float(self.scales[text])
        if self.scale is not None:
            return float(self.scale)
        from ..spec.transforms import channels

        missing = sorted(channels(p) - set(trace.bounds))
        if missing:
            raise EvaluationError(
                f"AGM normalises each predicate to [-1, 1] but predicate {text!r} reads "
                f"channel {missing[0]!r}, which has no bounds; give the trace bounds="
                f"{{{missing[0]!r}: (lo, hi)}} (or the task's channel bounds), or a scale "
                "with scale=... or scales={...}"
            )
        lo, hi = expression_range(BinOp("-", p.lhs, p.rhs), trace.bounds)
        scale = max(abs(lo), abs(hi))
        if not (math.isfinite(scale) and scale > 0):
            raise EvaluationError(
                f"cannot bound predicate {text!r} over the channel bounds (range "
                f"[{lo:g}, {hi:g}]); give it an explicit scale with scales={{{text!r}: ...}}"
            )
        return scale

    def predicate(self, xp: Any, value: Any, ctx: PredicateContext) -> Any:
        r = value / self._scale_of[ctx.predicate]
        outside = int(xp.sum(xp.astype(xp.abs(r) > 1.0, xp.int64)))
        if outside:
            self.clipped += outside
            warnings.warn(NormalizationWarning(
                f"AGM clipped {outside} value(s) of predicate {to_text(ctx.predicate)!r} "
                "to [-1, 1]: the trace leaves the channel bounds (or the scale is too small)",
                outside), stacklevel=2)
            r = xp.clip(r, -1.0, 1.0)
        return r

    def __repr__(self) -> str:
        return f"AGM(scale={self.scale}, scales={self.scales})"
