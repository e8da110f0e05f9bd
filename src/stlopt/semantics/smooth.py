"""Smooth robustness (Gilpin, Kurtz & Lin 2020): Boltzmann mean for OR, LSE for AND.

``OR(r) = sum r_i exp(k1 r_i) / sum exp(k1 r_i)`` (a weighted mean, <= max),
``AND(r) = -(1/k2) log sum exp(-k2 r_i)`` (<= min) (metrics.md section 5). Both
under-approximate, so the value is sound only when negations sit on predicates: the
evaluator works on the negation normal form (``needs_nnf``).

The Boltzmann mean is carried as a monoid state ``(L, m)`` = (log of the total
weight ``k1 r``, weighted mean), combined by ``L = logaddexp(L1, L2)`` and the convex
combination of the means: stable for any |k1 r|, exact for the n-ary mean and for
until / release. Windows, O(T): on NumPy where the signal allows it, plain running
sums of shifted weights in blocks (`windows.exp_weighted_windows`); elsewhere and on
torch, three log-sum-exp windows (`_split_windows`).
Claims (seed paper Table I): weakly smooth, sound, converges, scale-invariant; not
shadow-lifting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import Aggregator, AggregatorSemantics
from .lse import soft_min
from .windows import (
    _DIRECT_MAX_N,
    LOGADDEXP,
    Monoid,
    State,
    exp_weighted_windows,
    sliding_op,
)

__all__ = ["Smooth", "boltzmann"]


def _weighted(xp: Any, m: Any, w: Any) -> Any:
    # a zero weight contributes nothing, even for an infinite mean (inf * 0 is nan)
    return xp.where(w == 0, 0.0, m * w)


def _combine(xp: Any, a: State, b: State) -> State:
    (l1, m1), (l2, m2) = a, b
    with np.errstate(invalid="ignore"):
        L = LOGADDEXP.combine(xp, l1, l2)
        w1 = xp.exp(l1 - L)
        w2 = xp.exp(l2 - L)
        m = _weighted(xp, m1, w1) + _weighted(xp, m2, w2)
    # L = +inf: some member is +inf and dominates; L = -inf: every member is -inf (or none)
    m = xp.where(math.inf == L, math.inf, xp.where(-math.inf == L, -math.inf, m))
    return L, m


_BOLTZMANN = Monoid((-math.inf, -math.inf), combine_fn=_combine)


def _split_windows(xp: Any, x: Any, k: float, w: int, n: int) -> Any:
    """The Boltzmann mean over each window as three log-sum-exp windows, O(T) on every
    backend and differentiable: ``L = log sum exp(k r)`` and the logs of the positive
    and negative parts of ``sum r exp(k r)`` (``k r + log |r|`` over the r of each
    sign), so ``m = exp(N+ - L) - exp(N- - L)``. A +inf value dominates (m = +inf);
    -inf values have no weight; no weight at all is -inf."""
    finite = xp.isfinite(x)
    mag = xp.abs(x)
    logmag = xp.log(xp.where(finite & (mag > 0), mag, 1.0))  # safe for autograd
    kx = k * x
    pos = xp.where(finite & (x > 0), kx + logmag, -math.inf)
    neg = xp.where(finite & (x < 0), kx + logmag, -math.inf)
    L = sliding_op(xp, kx, w, n, LOGADDEXP)
    up = sliding_op(xp, pos, w, n, LOGADDEXP)
    down = sliding_op(xp, neg, w, n, LOGADDEXP)
    with np.errstate(invalid="ignore"):
        shift = xp.where(xp.isfinite(L), L, 0.0)
        m = xp.exp(up - shift) - xp.exp(down - shift)
    return xp.where(math.inf == L, math.inf, xp.where(-math.inf == L, -math.inf, m))


@dataclass(frozen=True)
class _BoltzmannMax(Aggregator):
    k: float = 1.0

    def window(self, xp: Any, x: Any, w: int, n: int) -> Any:
        if isinstance(x, np.ndarray) and w > 1 and n > _DIRECT_MAX_N:
            fast = exp_weighted_windows(x, self.k, w, n, mean=True)
            if fast is not None:
                return fast
        return _split_windows(xp, x, self.k, w, n)


def boltzmann(k: float) -> Aggregator:
    return _BoltzmannMax(_BOLTZMANN, lambda xp, r: (k * r, r), lambda xp, s: s[1], k=k)


class Smooth(AggregatorSemantics):
    name = "smooth"
    needs_nnf = True

    def __init__(self, k1: float = 10.0, k2: float = 10.0) -> None:
        self.k1, self.k2 = k1, k2
        self.conj = soft_min(k2)
        self.disj = boltzmann(k1)

    def __repr__(self) -> str:
        return f"Smooth(k1={self.k1}, k2={self.k2})"
