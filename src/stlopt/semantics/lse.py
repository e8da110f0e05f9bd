"""LSE robustness: log-sum-exp soft max and min (Pant, Abbas & Mangharam 2017).

``OR(r) = (1/k) log sum exp(k r_i)``, ``AND(r) = -(1/k) log sum exp(-k r_i)``,
negation ``-`` (docs/semantics.md section 5.3). Computed with ``logaddexp`` (stable: no
overflow for |k r| far beyond 1e4), windows by the O(T) block scheme with a
log-cumulative-sum (on NumPy, where the signal allows, by shifted running sums:
`kernels.soft_windows`). n-ary nodes over finite NumPy arrays are reduced
in one go (`_SoftExtremum.reduce`: the extremum, then the shifted sum of
exponentials, in cache-sized column chunks) rather than pairwise. Over-approximates
max and under-approximates min by up to ``log(m)/k``, so it is not sound:
``OR(-0.1, -0.1)`` at k = 1 is +0.5931.
Claims (seed paper Table I): weakly smooth, converges, scale-invariant; not sound,
not shadow-lifting.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .backend import chunked, is_torch, same_numpy
from .base import Aggregator, AggregatorSemantics
from .kernels.soft_windows import exp_weighted_windows
from .windows import (
    _DIRECT_MAX_N,
    LOGADDEXP,
    Monoid,
    logsumexp_windows,
    sliding_max,
    sliding_min,
)

if TYPE_CHECKING:
    from .backend import Array, Namespace

__all__ = ["LSE", "soft_max", "soft_min"]

_LSE = Monoid((-math.inf,), (LOGADDEXP,))


@dataclass(frozen=True)
class _SoftExtremum(Aggregator):
    """``(1/k) log sum exp(k r)`` (``sign`` +1) or its min dual (``sign`` -1)."""

    k: float = 1.0
    sign: float = 1.0

    def reduce(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        xs = list(xs)
        if len(xs) < 3 or not same_numpy(xs):
            return super().reduce(xp, xs)  # pairwise logaddexp
        scale = self.sign * self.k
        pick = np.maximum if self.sign > 0 else np.minimum

        def soft(*cols: np.ndarray) -> np.ndarray:
            ext = cols[0].copy()
            for x in cols[1:]:
                pick(ext, x, out=ext)
            acc = np.zeros(ext.shape)
            tmp = np.empty(ext.shape)
            with np.errstate(invalid="ignore"):  # inf - inf where the extremum is infinite
                for x in cols:
                    np.subtract(x, ext, out=tmp)
                    tmp *= scale
                    np.exp(tmp, out=tmp)  # <= 1, 1 for the extremum, 0 for no weight
                    acc += tmp
                np.log(acc, out=acc)
                acc /= scale
                acc += ext
            inf = np.isinf(ext)  # an infinite extremum is the answer (all -inf, or a +inf)
            acc[inf] = ext[inf]
            return acc

        return chunked(soft, xs)

    def window(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        if is_torch(x):  # finite gradients at the infinities of clipped windows
            scale = self.sign * self.k
            return logsumexp_windows(xp, scale * x, w, n) / scale
        out = None
        if isinstance(x, np.ndarray) and w > 1 and n > _DIRECT_MAX_N:
            fast = exp_weighted_windows(self.sign * x, self.k, w, n, mean=False)
            if fast is not None:
                out = fast / (self.sign * self.k)
        if out is None:
            out = super().window(xp, x, w, n)
        if not isinstance(out, np.ndarray):
            return out
        # the soft max is >= the window's max (the soft min <= its min), exactly; rounding
        # must not cross it: a one-sample window at an exact 0 came out 1.7e-19 > 0 on a
        # violated strict predicate (found by the fuzzer)
        if self.sign > 0:
            return np.maximum(out, sliding_max(np, x, w, n))
        return np.minimum(out, sliding_min(np, x, w, n))


def soft_max(k: float) -> Aggregator:
    return _SoftExtremum(_LSE, lambda xp, r: (k * r,), lambda xp, s: s[0] / k, k=k, sign=1.0)


def soft_min(k: float) -> Aggregator:
    return _SoftExtremum(_LSE, lambda xp, r: (-k * r,), lambda xp, s: -s[0] / k, k=k,
                         sign=-1.0)


class LSE(AggregatorSemantics):
    name = "lse"

    def __init__(self, k: float = 10.0) -> None:
        self.k = k
        self.max_magnitude = 1e300 / max(k, 1.0)  # exp(k r) is taken as k r - shift
        self.conj = soft_min(k)
        self.disj = soft_max(k)

    def __repr__(self) -> str:
        return f"LSE(k={self.k})"
