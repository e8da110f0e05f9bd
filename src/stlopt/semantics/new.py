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
monoid: every window is reduced on its own, O(T w) time, as a strided view of the
signal processed in chunks of at most 2^21 elements (batch x outputs x w), which
bounds the memory whatever T. Until is O(T b^2): each inner conjunction over
[k, k+j) is its own windowed AND.
Claims (seed paper Table I): every property (weakly smooth, sound, converges,
shadow-lifting, scale-invariant).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .base import Semantics
from .windows import pad_to, window_view

__all__ = ["NEW"]

_BUDGET = 1 << 15  # elements of one chunk of stacked windows (batch x outputs x w)


def _and_axis(xp: Any, X: Any, nu: float) -> Any:
    """NEW's AND over the last axis of ``X`` (``... x m``); +inf entries are neutral."""
    if isinstance(X, np.ndarray):
        fast = _and_axis_numpy(X, nu)
        if fast is not None:
            return fast
    rmin = xp.min(X, axis=-1)
    r = rmin[..., None]
    neg = r < 0
    with np.errstate(invalid="ignore", over="ignore"):
        safe = xp.where((r == 0) | ~xp.isfinite(r), 1.0, r)
        rt = (X - r) / safe  # <= 0 where r_min < 0, >= 0 where r_min > 0
        e = xp.exp(xp.where(neg, nu, -nu) * rt)  # every weight <= 1
        # the clamp only keeps the unselected branch finite (for autograd)
        term = xp.where(neg, xp.exp(xp.minimum(rt, 0.0)) * e, xp.where(e == 0, 0.0, X * e))
        num, den = xp.sum(term, axis=-1), xp.sum(e, axis=-1)
        ratio = num / xp.where(den == 0, 1.0, den)
        value = xp.where(rmin < 0, rmin * ratio, ratio)
    value = xp.where(rmin == 0, 0.0, value)
    return xp.where(xp.isfinite(rmin), value, rmin)  # +-inf minimum: the value itself


def _and_axis_numpy(X: np.ndarray, nu: float) -> np.ndarray | None:
    """The same AND with the sign branch taken per row, not per element, and the
    exponents folded into one multiply-add: about half the work of the guarded form
    (no autograd to protect). Rows with an infinite entry return None (use the
    guarded form)."""
    rmin = X.min(axis=-1)
    if not np.isfinite(rmin).all() or not np.isfinite(X).all():
        return None
    out = np.zeros(rmin.shape)
    neg, pos = rmin < 0, rmin > 0
    if neg.any():
        Xn, rn = X[neg], rmin[neg][:, None]
        e = np.exp(Xn * (nu / rn) - nu)  # exp(nu rt), rt = X / r_min - 1 <= 0
        t = e * e if nu == 1.0 else np.exp(Xn * ((1.0 + nu) / rn) - (1.0 + nu))
        out[neg] = rn[:, 0] * t.sum(axis=-1) / e.sum(axis=-1)
    if pos.any():
        Xp, rp = X[pos], rmin[pos][:, None]
        e = np.exp(nu - Xp * (nu / rp))  # exp(-nu rt) <= 1
        out[pos] = (Xp * e).sum(axis=-1) / e.sum(axis=-1)
    return out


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
        return _and_axis(xp, xp.stack(list(xp.broadcast_arrays(*xs)), axis=-1), self.nu)

    def and_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return self._and(xp, list(xs))

    def or_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return -self._and(xp, [-x for x in xs])

    # ------------------------------------------------------------- windows
    def _window_and(self, xp: Any, x: Any, w: int, n: int) -> Any:
        """Windowed AND: positions past the end are +inf, which NEW's AND ignores."""
        if w <= 1:
            return pad_to(xp, x, n, math.inf)
        view = window_view(xp, x, w, n, math.inf)  # ... x n x w
        batch = max(1, math.prod(x.shape[:-1]))
        chunk = max(1, _BUDGET // (w * batch))
        if n <= chunk:
            return _and_axis(xp, view, self.nu)
        pieces = [_and_axis(xp, view[..., i : i + chunk, :], self.nu) for i in range(0, n, chunk)]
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
