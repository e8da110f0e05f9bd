"""LSE robustness: log-sum-exp soft max and min (Pant, Abbas & Mangharam 2017).

``OR(r) = (1/k) log sum exp(k r_i)``, ``AND(r) = -(1/k) log sum exp(-k r_i)``,
negation ``-`` (metrics.md section 4). Computed with ``logaddexp`` (stable: no
overflow for |k r| far beyond 1e4), windows by the O(T) block scheme with a
log-cumulative-sum. Over-approximates max and under-approximates min by up to
``log(m)/k``, so it is not sound: ``OR(-0.1, -0.1)`` at k = 1 is +0.5931.
Claims (seed paper Table I): weakly smooth, converges, scale-invariant; not sound,
not shadow-lifting.
"""

from __future__ import annotations

import math

from .base import Aggregator, AggregatorSemantics
from .windows import LOGADDEXP, Monoid

__all__ = ["LSE", "soft_max", "soft_min"]

_LSE = Monoid((-math.inf,), (LOGADDEXP,))


def soft_max(k: float) -> Aggregator:
    return Aggregator(_LSE, lambda xp, r: (k * r,), lambda xp, s: s[0] / k)


def soft_min(k: float) -> Aggregator:
    return Aggregator(_LSE, lambda xp, r: (-k * r,), lambda xp, s: -s[0] / k)


class LSE(AggregatorSemantics):
    name = "lse"

    def __init__(self, k: float = 10.0) -> None:
        self.k = k
        self.conj = soft_min(k)
        self.disj = soft_max(k)

    def __repr__(self) -> str:
        return f"LSE(k={self.k})"
