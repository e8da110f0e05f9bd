"""Averaged temporal robustness (Akazaki & Hasuo 2015, AvSTL), non-nested fragment.

Eventually and always average their running extremum over the window r_0..r_{N-1}
(metrics.md section 7): with ``M_j = max(r_0..r_j)``, ``F = (1/N) sum_j [M_j]+`` if
``M_{N-1} > 0`` else ``M_{N-1}``; with ``m_j = min(r_0..r_j)``, ``G = m_{N-1}`` if
``m_{N-1} > 0`` else ``(1/N) sum_j [m_j]-``. Satisfying an eventually early, or
violating an always late, scores better; N = 1 is space robustness. Boolean operators
and predicates as in space robustness.

Fragment: F and G whose operand has no temporal operator, boolean operators above
them; until, release and nested temporal operators are refused by `check` with the
operator's position. Cost: O(T w), each window reduced on its own as a strided view
in chunks of at most 2^21 elements: the running-extremum sum is not a monoid, so the
O(T) block scheme does not apply (an O(T) algorithm needs the nearest larger value
of every sample, a sequential pass; see the README).
A clipped window averages over the N samples it has.
Claims (seed paper Table I): sound, shadow-lifting, scale-invariant; not weakly
smooth, not convergent.
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import EvaluationError
from ..spec.ast import Formula, Release, Until
from ..spec.printer import to_text
from ..spec.transforms import children, is_temporal
from .backend import cummax, cummin
from .base import MinMaxSemantics
from .windows import window_view

_BUDGET = 1 << 15  # elements of one chunk of stacked windows (batch x outputs x w)

__all__ = ["Avg", "in_fragment"]


def _violation(f: Formula, inside: Formula | None = None
               ) -> tuple[Formula, Formula | None] | None:
    """The first node outside avg's fragment (until / release, or a temporal operator
    under another, returned with the operator it is inside), or None."""
    if isinstance(f, (Until, Release)):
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


def _path(f: Formula, target: Formula, trail: tuple[str, ...] = ()) -> tuple[str, ...] | None:
    if f is target:
        return trail
    for i, c in enumerate(children(f)):
        found = _path(c, target, (*trail, f"{type(f).__name__}[{i}]"))
        if found is not None:
            return found
    return None


class Avg(MinMaxSemantics):
    name = "avg"

    def check(self, formula: Formula, trace: Any) -> None:
        found = _violation(formula)
        if found is None:
            return
        node, inside = found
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

    def _running(self, xp: Any, x: Any, w: int, n: int, *, is_max: bool) -> Any:
        fill = -math.inf if is_max else math.inf
        view = window_view(xp, x, w, n, fill)  # ... x n x w; padding never changes the run
        counts = xp.clip(x.shape[-1] - xp.arange(n, dtype=x.dtype), 0, w)  # samples per window
        batch = max(1, math.prod(x.shape[:-1]))
        chunk = max(1, _BUDGET // (w * batch))
        pieces = []
        for i in range(0, n, chunk):
            block = view[..., i : i + chunk, :]
            run = (cummax if is_max else cummin)(block)
            N = counts[i : i + chunk]
            valid = xp.arange(w) < N[:, None]
            part = xp.maximum(run, 0.0) if is_max else xp.minimum(run, 0.0)
            mean = xp.sum(xp.where(valid, part, 0.0), axis=-1) / xp.maximum(N, 1.0)
            last = run[..., -1]
            if is_max:
                pieces.append(xp.where(last > 0, mean, last))
            else:
                pieces.append(xp.where(last > 0, last, mean))
        if not pieces:
            return xp.full((*x.shape[:-1], 0), fill, dtype=x.dtype)
        return pieces[0] if len(pieces) == 1 else xp.concat(pieces, axis=-1)

    def eventually(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return self._running(xp, x, w, n, is_max=True)

    def always(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return self._running(xp, x, w, n, is_max=False)


def _where(root: Formula, node: Formula) -> str:
    trail = _path(root, node)
    return "the top" if not trail else " > ".join(trail)
