"""NEW robustness (Varnai & Dimarogonas 2020, "On robustness metrics for learning
STL tasks"), parameter ``nu > 0``: the metric's definition.

AND of r_1..r_m with ``r_min = min r_i`` and ``rt_i = (r_i - r_min) / r_min``
(docs/semantics.md section 5.7):
``r_min < 0``: ``sum r_min exp(rt_i) exp(nu rt_i) / sum exp(nu rt_i)``;
``r_min > 0``: ``sum r_i exp(-nu rt_i) / sum exp(-nu rt_i)``; ``r_min = 0``: 0.
``OR(r) = -AND(-r)``. Every weight is <= 1 (rt_i <= 0 in the first case, >= 0 in the
second), so nothing overflows; tends to space robustness as nu grows; exactly
scale-invariant.

The AND is stated once, `_and_axis`; G is it over each window, F its dual, until
the binary inner AND of section 3. How those are evaluated (the weights depend on
the minimum of the whole window, so windows are not a monoid: NumPy fast forms,
chunking, route selection, the until loop) is `kernels.new_windows`, which takes
`_and_axis` wherever its fast forms do not apply.
Claims (seed paper Table I): every property (weakly smooth, sound, converges,
shadow-lifting, scale-invariant).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from .base import Semantics
from .kernels.new_windows import and_list, until, window_and

__all__ = ["NEW"]


def _and_axis(xp: Any, X: Any, nu: float) -> Any:
    """NEW's AND over the last axis of ``X`` (``... x m``); +inf entries are neutral.
    The guarded form, written for autograd and infinities (torch, and NumPy windows
    clipped at the trace end): no infinity (a +inf entry, an infinite or zero
    minimum) enters the arithmetic, whose backward pass would turn ``0 * inf`` into
    NaN; those cases are selected by `where`, whose unselected branch gets a zero
    gradient."""
    rmin = xp.min(X, axis=-1)
    r = rmin[..., None]
    neg = r < 0
    live_r = xp.isfinite(r) & (r != 0)
    with np.errstate(invalid="ignore", over="ignore"):
        rs = xp.where(live_r, r, 1.0)
        live = xp.isfinite(X) & live_r  # entries with a weight
        Xs = xp.where(live, X, rs)
        rt = (Xs - rs) / rs  # <= 0 where r_min < 0, >= 0 where r_min > 0; 0 if not live
        sign = xp.where(neg, xp.ones_like(rs), -xp.ones_like(rs))  # (two Python scalars
        # would make torch's `where` float32, and nu = 0.3 lose its digits)
        e = xp.where(live, xp.exp((nu * sign) * rt), 0.0)  # every weight <= 1
        term = xp.where(neg, xp.exp(xp.minimum(rt, 0.0)) * e, Xs * e)
        num, den = xp.sum(term, axis=-1), xp.sum(e, axis=-1)
        ratio = num / xp.where(den == 0, 1.0, den)
        value = xp.where(rmin < 0, rmin * ratio, ratio)
    value = xp.where(rmin == 0, 0.0, value)
    return xp.where(xp.isfinite(rmin), value, rmin)  # +-inf minimum: the value itself


class NEW(Semantics):
    name = "new"

    def __init__(self, nu: float = 1.0) -> None:
        self.nu = nu
        # ratios (r - r_min) / r_min and their products with nu stay finite
        self.max_magnitude = 1e150 / max(nu, 1.0)

    def __repr__(self) -> str:
        return f"NEW(nu={self.nu})"

    def and_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return and_list(xp, list(xs), self.nu, _and_axis)

    def or_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return -and_list(xp, [-x for x in xs], self.nu, _and_axis)

    def always(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return window_and(xp, x, w, n, self.nu, _and_axis)

    def eventually(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return -window_and(xp, -x, w, n, self.nu, _and_axis)

    def until(self, xp: Any, left: Any, right: Any, a: int, b: int, n: int) -> Any:
        return until(xp, left, right, a, b, n, self.nu, _and_axis)
