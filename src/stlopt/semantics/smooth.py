"""Smooth robustness (Gilpin, Kurtz & Lin 2020): Boltzmann mean for OR, LSE for AND.

``OR(r) = sum r_i exp(k1 r_i) / sum exp(k1 r_i)`` (a weighted mean, <= max),
``AND(r) = -(1/k2) log sum exp(-k2 r_i)`` (<= min) (metrics.md section 5). Both
under-approximate, so the value is sound only when negations sit on predicates: the
evaluator works on the negation normal form (``needs_nnf``).

The Boltzmann mean is carried as a monoid state ``(L, m)`` = (log of the total
weight ``k1 r``, weighted mean), combined by ``L = logaddexp(L1, L2)`` and the convex
combination of the means: stable for any |k1 r|, exact for the n-ary mean, and
associative, so windows take the O(T) block scheme. On NumPy, windows take a faster
route where the signal allows it (`windows.exp_weighted_windows`: plain running sums
of shifted weights in blocks); elsewhere the (L, m) monoid.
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
from .windows import _DIRECT_MAX_N, LOGADDEXP, Monoid, State, exp_weighted_windows, logsumexp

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


def _reduce(xp: Any, s: State) -> State:
    Ls, ms = s
    L = logsumexp(xp, Ls)
    with np.errstate(invalid="ignore"):
        w = xp.exp(Ls - L[..., None])
        m = xp.sum(_weighted(xp, ms, w), axis=-1)
    m = xp.where(math.inf == L, math.inf, xp.where(-math.inf == L, -math.inf, m))
    return L, m


_BOLTZMANN = Monoid((-math.inf, -math.inf), combine_fn=_combine, reduce_fn=_reduce)


@dataclass(frozen=True)
class _BoltzmannMax(Aggregator):
    k: float = 1.0

    def window(self, xp: Any, x: Any, w: int, n: int) -> Any:
        if isinstance(x, np.ndarray) and w > 1 and n > _DIRECT_MAX_N:
            fast = exp_weighted_windows(x, self.k, w, n, mean=True)
            if fast is not None:
                return fast[1]
        return super().window(xp, x, w, n)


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
