"""Averaged temporal robustness (Akazaki & Hasuo 2015, AvSTL), non-nested fragment.

Eventually and always average their running extremum over the window r_0..r_{N-1}
(docs/semantics.md section 5.6): with ``M_j = max(r_0..r_j)``, ``F = (1/N) sum_j [M_j]+`` if
``M_{N-1} > 0`` else ``M_{N-1}``; with ``m_j = min(r_0..r_j)``, ``G = m_{N-1}`` if
``m_{N-1} > 0`` else ``(1/N) sum_j [m_j]-``. Satisfying an eventually early, or
violating an always late, scores better; N = 1 is space robustness. Boolean operators
and predicates as in space robustness.

Fragment: F and G whose operand has no temporal operator, boolean operators above
them; until, release, past-time operators (the running extremum has a direction in
time that the paper gives only for future windows) and nested temporal operators are
refused by `check` with the
operator's position. Cost: O(T) whatever the window, by the compiled kernel
`kernels.compiled.running_max_sums` (the running-extremum sum is not a monoid: it
needs each sample's next larger value, a stack scan); the window's extremum (the
other branch) is the O(T) sliding max / min. A clipped window averages over the N
samples it has. On torch the value is computed on NumPy and has no gradient (a
clear error if one is asked).
Claims (seed paper Table I): sound, shadow-lifting, scale-invariant; not weakly
smooth, not convergent.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import EvaluationError
from ..stl.ast import Formula, Release, Until
from ..stl.printer import to_text
from ..stl.transforms import children, is_past, is_temporal
from .backend import is_torch
from .base import MinMaxSemantics, position
from .kernels.compiled import running_max_sums
from .windows import sliding_max, sliding_min

if TYPE_CHECKING:
    from ..trace import Trace
    from .backend import Array, Namespace

__all__ = ["Avg", "in_fragment"]

_BIG = float(np.finfo(np.float64).max)


def _violation(f: Formula, inside: Formula | None = None
               ) -> tuple[Formula, Formula | None] | None:
    """The first node outside avg's fragment (until / release, or a temporal operator
    under another, returned with the operator it is inside), or None."""
    if isinstance(f, (Until, Release)) or is_past(f):
        return f, inside
    if is_temporal(f):
        if inside is not None:
            return f, inside
        inside = f
    for c in children(f):
        found = _violation(c, inside)
        if found is not None:
            return found
    return None


def in_fragment(f: Formula) -> bool:
    """Whether avg can evaluate ``f`` (what `Avg.check` enforces, as a yes / no)."""
    return _violation(f) is None


class Avg(MinMaxSemantics):
    name = "avg"

    def check(self, formula: Formula, trace: Trace) -> None:
        found = _violation(formula)
        if found is None:
            return
        node, inside = found
        if is_past(node):
            raise EvaluationError(
                f"metric 'avg' has no past-time operators: its average of running extrema "
                f"is ordered in time (from the evaluation time forward, so an early "
                f"satisfaction scores better), and the paper defines no order for a window "
                f"behind it; the formula uses the past-time {to_text(node)!r} at "
                f"{_where(formula, node)}")
        if isinstance(node, (Until, Release)):
            op = "until" if isinstance(node, Until) else "release"
            raise EvaluationError(
                f"metric 'avg' is defined for eventually and always only; the formula uses "
                f"{op} at {_where(formula, node)}: {to_text(node)!r}"
            )
        assert inside is not None
        raise EvaluationError(
            "metric 'avg' does not support nested temporal operators: "
            f"{to_text(node)!r} at {_where(formula, node)} is inside {to_text(inside)!r}"
        )

    def _running(self, xp: Namespace, x: Array, w: int, n: int, *, is_max: bool) -> Array:
        """F (``is_max``) or G over windows of ``w`` samples, ``n`` outputs.

        The mean of the running maximum of ``[r]+`` for F; for G, the running minimum
        of r is ``-`` the running maximum of ``-r``, so the same kernel on ``[-r]+``."""
        if is_torch(x):
            if x.requires_grad:
                raise EvaluationError(
                    "metric 'avg' has no gradient in stlopt (its running extremum is "
                    "piecewise constant, Table I: not weakly smooth); evaluate it on NumPy "
                    "or under torch.no_grad()")
            value = self._running(np, x.detach().cpu().numpy(), w, n, is_max=is_max)
            return xp.asarray(value, dtype=x.dtype, device=x.device)
        x = np.asarray(x, dtype=np.float64)
        if not np.isfinite(x).all():
            raise EvaluationError(
                "metric 'avg' needs finite values under its temporal operators; the "
                "operand evaluated to +-inf or NaN (an overflow in a predicate?)")
        T = x.shape[-1]
        extreme = (sliding_max(np, x, w, n) if is_max else sliding_min(np, x, w, n))
        if T == 0 or n == 0:
            return extreme
        p = np.maximum(x, 0.0) if is_max else np.maximum(-x, 0.0)
        # sums of up to w values near the float maximum overflow (G[0,10] x > 1e306 gave
        # -inf where space gives -1e306): scaled by a power of two, exactly, when they could
        e = int(np.frexp(p.max())[1]) if p.size and p.max() > _BIG / max(w, 1) else 0
        sums = running_max_sums(np.ldexp(p, -e) if e else p, w, n)  # ... x min(n, T)
        m = sums.shape[-1]
        mean = sums / np.minimum(w, T - np.arange(m))
        if e:
            mean = np.ldexp(mean, e)  # a mean never exceeds the largest value: finite
        if not is_max:
            mean = -mean
        head = extreme[..., :m]
        head = np.where(head > 0, mean, head) if is_max else np.where(head > 0, head, mean)
        return np.concatenate([head, extreme[..., m:]], axis=-1)

    def eventually(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return self._running(xp, x, w, n, is_max=True)

    def always(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return self._running(xp, x, w, n, is_max=False)


def _where(root: Formula, node: Formula) -> str:
    return position(root, node)
