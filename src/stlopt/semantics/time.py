"""Time robustness: how long a predicate's truth value persists (Donzé & Maler 2010).

Right time robustness theta+ (``side="right"``, default) measures how far the current
truth value of a predicate extends into the future; theta- (``side="left"``) how far
into the past (metrics.md section 3):
``theta+(mu, k) = chi(k) * dt * max{j >= 0 : chi(k..k+j) all equal chi(k)}``,
chi = +1 where the predicate holds (its own strictness) and -1 elsewhere. Composite
formulas use the space recursion. Values are multiples of dt; 0 is inconclusive.
The runs are bounded by the trace, so theta+ reads samples up to the end of the
trace (theta- from its start) whatever the formula's horizon: the one metric that is
not demand-driven at its predicates. Piecewise constant: zero gradient.
The seed paper's Table I does not list time robustness: no claims are registered.
"""

from __future__ import annotations

from typing import Any

from .backend import cummax, cummin
from .base import MinMaxSemantics, PredicateContext

__all__ = ["TimeRobustness"]


class TimeRobustness(MinMaxSemantics):
    name = "time"

    def __init__(self, side: str = "right") -> None:
        self.side = side

    def predicate(self, xp: Any, value: Any, ctx: PredicateContext) -> Any:
        T = ctx.trace.T
        dt = ctx.trace.dt
        strict = ctx.predicate.op in (">", "<")
        if self.side == "right":
            v = value if ctx.hi == T else ctx.values(ctx.lo, T)
        else:
            v = value if ctx.lo == 0 else ctx.values(0, ctx.hi)
        holds = v > 0 if strict else v >= 0
        m = v.shape[-1]
        idx = xp.arange(m)
        if m == 0:
            return value
        same_next = holds[..., 1:] == holds[..., :-1]
        if self.side == "right":
            # last index of each run: i where the value changes after i (or m - 1)
            last = xp.concat([xp.logical_not(same_next),
                              xp.ones((*holds.shape[:-1], 1), dtype=xp.bool)], axis=-1)
            end = xp.where(last, idx, m)
            end = xp.flip(cummin(xp.flip(end, axis=-1)), axis=-1)
            span = xp.astype(end - idx, v.dtype) * dt
            return xp.where(holds, span, -span)[..., : ctx.hi - ctx.lo]
        first = xp.concat([xp.ones((*holds.shape[:-1], 1), dtype=xp.bool),
                           xp.logical_not(same_next)], axis=-1)
        start = cummax(xp.where(first, idx, -1))
        span = xp.astype(idx - start, v.dtype) * dt
        return xp.where(holds, span, -span)[..., ctx.lo :]
