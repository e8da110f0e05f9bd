"""NEW robustness (Varnai & Dimarogonas 2020, "On robustness metrics for learning
STL tasks"), parameter ``nu > 0``.

AND of r_1..r_m with ``r_min = min r_i`` and ``rt_i = (r_i - r_min) / r_min``
(metrics.md section 8):
``r_min < 0``: ``sum r_min exp(rt_i) exp(nu rt_i) / sum exp(nu rt_i)``;
``r_min > 0``: ``sum r_i exp(-nu rt_i) / sum exp(-nu rt_i)``; ``r_min = 0``: 0.
``OR(r) = -AND(-r)``. Every weight is <= 1 (rt_i <= 0 in the first case, >= 0 in the
second), so nothing overflows; tends to space robustness as nu grows; exactly
scale-invariant.

Cost: the weights depend on the minimum of the whole window, so windows are not a
monoid: a window of w samples takes one pass per offset after an O(T) sliding
minimum, O(T w) time, with memory bounded to a few arrays of ``chunk`` outputs (the
outputs are processed in chunks, which also keeps them in cache). Until is
O(T b^2): each inner conjunction over [k, k+j) is its own windowed AND.
Claims (seed paper Table I): every property (weakly smooth, sound, converges,
shadow-lifting, scale-invariant).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .base import Semantics
from .windows import pad_to, sliding_min

__all__ = ["NEW"]

_CHUNK = 1 << 16


class _Sums:
    """Running numerator and denominator of NEW's AND for a fixed ``r_min``."""

    def __init__(self, xp: Any, rmin: Any, nu: float) -> None:
        self.xp, self.rmin, self.nu = xp, rmin, nu
        self.neg = rmin < 0
        safe = xp.where((rmin == 0) | ~xp.isfinite(rmin), 1.0, rmin)
        self.safe = safe
        self.q = xp.where(self.neg, nu, -nu)
        self.num: Any = None
        self.den: Any = None

    def add(self, r: Any, upto: int | None = None) -> None:
        """Add arguments ``r`` for the first ``upto`` outputs (all when None)."""
        xp = self.xp
        c = r.shape[-1]
        rmin, safe, q, neg = (a[..., :c] for a in (self.rmin, self.safe, self.q, self.neg))
        with np.errstate(invalid="ignore", over="ignore"):
            rt = (r - rmin) / safe
            e = xp.exp(q * rt)
            # rt <= 0 where r_min < 0: the clamp only keeps the other branch finite (autograd)
            term = xp.where(neg, xp.exp(xp.minimum(rt, 0.0)) * e, xp.where(e == 0, 0.0, r * e))
        n = self.rmin.shape[-1]
        if c < n:
            e, term = pad_to(xp, e, n, 0.0), pad_to(xp, term, n, 0.0)
        self.num = term if self.num is None else self.num + term
        self.den = e if self.den is None else self.den + e

    def result(self) -> Any:
        xp, rmin = self.xp, self.rmin
        ratio = self.num / xp.where(self.den == 0, 1.0, self.den)
        with np.errstate(invalid="ignore"):  # inf * 0 where r_min is infinite: replaced below
            value = xp.where(self.neg, rmin * ratio, ratio)
        value = xp.where(rmin == 0, 0.0, value)
        return xp.where(xp.isfinite(rmin), value, rmin)  # +-inf minimum: the value itself


class NEW(Semantics):
    name = "new"

    def __init__(self, nu: float = 1.0) -> None:
        self.nu = nu

    def __repr__(self) -> str:
        return f"NEW(nu={self.nu})"

    # ------------------------------------------------------------- n-ary
    def _and(self, xp: Any, xs: Sequence[Any]) -> Any:
        if len(xs) == 1:
            return xs[0]
        rmin = xs[0]
        for x in xs[1:]:
            rmin = xp.minimum(rmin, x)
        sums = _Sums(xp, rmin, self.nu)
        for x in xs:
            sums.add(x)
        return sums.result()

    def and_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return self._and(xp, list(xs))

    def or_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return -self._and(xp, [-x for x in xs])

    # ------------------------------------------------------------- windows
    def _window_and(self, xp: Any, x: Any, w: int, n: int) -> Any:
        if w <= 1:
            return pad_to(xp, x, n, math.inf)
        rmin_all = sliding_min(xp, x, w, n)
        m = x.shape[-1]
        pieces = []
        for start in range(0, n, _CHUNK):
            stop = min(n, start + _CHUNK)
            rmin = rmin_all[..., start:stop]
            sums = _Sums(xp, rmin, self.nu)
            for j in range(w):
                c = max(0, min(stop, m - j) - start)  # outputs whose window has offset j
                if c == 0:
                    break
                sums.add(x[..., start + j : start + j + c])
            pieces.append(sums.result() if sums.num is not None else rmin)
        if len(pieces) <= 1:
            return pieces[0] if pieces else rmin_all  # n == 0: nothing to compute
        return xp.concat(pieces, axis=-1)

    def always(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return self._window_and(xp, x, w, n)

    def eventually(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return -self._window_and(xp, -x, w, n)

    def until(self, xp: Any, left: Any, right: Any, a: int, b: int, n: int) -> Any:
        terms = []
        valid_right = right.shape[-1]
        for j in range(a, b + 1):
            k = j - a
            count = max(0, min(n, valid_right - k))
            if count == 0:
                break
            r = right[..., k : k + count]
            if j == 0:
                term = r
            else:
                inner = self._window_and(xp, left, j, count)
                term = self._and(xp, [r, inner])
            terms.append(pad_to(xp, term, n, -math.inf))
        if not terms:
            return xp.full((*right.shape[:-1], n), -math.inf, dtype=right.dtype)
        return self.or_(xp, terms)
