"""Time robustness: how long a predicate's truth value persists (Donzé & Maler 2010).

Right time robustness theta+ (``side="right"``, default) measures how far the current
truth value of a predicate extends into the future; theta- (``side="left"``) how far
into the past (docs/semantics.md section 5.2):
``theta+(mu, k) = chi(k) * dt * max{j >= 0 : chi(k..k+j) all equal chi(k)}``,
chi = +1 where the predicate holds (its own strictness) and -1 elsewhere. Composite
formulas use the space recursion. Values are multiples of dt; 0 is inconclusive.
The spans come from the runs' lengths (`_run_spans`, O(T), on NumPy; torch too, as
the values carry no gradient).
The runs are bounded by the trace, so theta+ reads samples up to the end of the
trace (theta- from its start) whatever the formula's horizon: the one metric that is
not demand-driven at its predicates. Piecewise constant: zero gradient.
The seed paper's Table I does not list time robustness: no claims are registered.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .backend import is_torch
from .base import MinMaxSemantics, PredicateContext

if TYPE_CHECKING:
    from .backend import Array, Namespace

__all__ = ["TimeRobustness"]


class TimeRobustness(MinMaxSemantics):
    name = "time"

    def __init__(self, side: str = "right") -> None:
        self.side = side

    def predicate(self, xp: Namespace, value: Array, ctx: PredicateContext) -> Array:
        T = ctx.trace.T
        strict = ctx.predicate.op in (">", "<")
        if self.side == "right":
            v = value if ctx.hi == T else ctx.values(ctx.lo, T)
        else:
            v = value if ctx.lo == 0 else ctx.values(0, ctx.hi)
        if v.shape[-1] == 0:
            return value
        holds = v > 0 if strict else v >= 0
        if is_torch(holds):  # no gradient to keep: the values are counts of samples
            signed = _run_spans(holds.cpu().numpy(), self.side == "right", ctx.trace.dt)
            signed = xp.asarray(signed, dtype=v.dtype, device=v.device)
        else:
            signed = _run_spans(holds, self.side == "right", ctx.trace.dt)
        if self.side == "right":
            return signed[..., : ctx.hi - ctx.lo]
        return signed[..., ctx.lo :]


def _run_spans(holds: np.ndarray, right: bool, dt: float) -> np.ndarray:
    """``+-dt`` times the distance from each sample to the last (``right``) or first
    sample of its run of equal truth values, along the last axis.

    By run lengths: the runs' ends are the few places where the truth value changes
    (or a row ends), and one ``repeat`` spreads each run's end over its samples; no
    per-sample scan."""
    m = holds.shape[-1]
    change = np.empty(holds.shape, dtype=bool)
    if right:  # the last sample of each run
        np.not_equal(holds[..., 1:], holds[..., :-1], out=change[..., :-1])
        change[..., -1] = True
    else:  # the first sample of each run
        np.not_equal(holds[..., 1:], holds[..., :-1], out=change[..., 1:])
        change[..., 0] = True
    flat = holds.reshape(-1)
    marks = np.flatnonzero(change.reshape(-1))
    lengths = np.diff(marks, prepend=-1) if right else np.diff(marks, append=flat.shape[0])
    here = np.repeat(marks, lengths)  # each sample's run end (start)
    span = np.subtract(here, np.arange(flat.shape[0]), dtype=np.float64)
    if not right:
        np.negative(span, out=span)
    sign = np.repeat(np.where(flat[marks], dt, -dt), lengths)
    span *= sign
    return span.reshape(*holds.shape[:-1], m)
