"""Averaged temporal robustness (Akazaki & Hasuo 2015, AvSTL), non-nested fragment.

Eventually and always average their running extremum over the window r_0..r_{N-1}
(metrics.md section 7): with ``M_j = max(r_0..r_j)``, ``F = (1/N) sum_j [M_j]+`` if
``M_{N-1} > 0`` else ``M_{N-1}``; with ``m_j = min(r_0..r_j)``, ``G = m_{N-1}`` if
``m_{N-1} > 0`` else ``(1/N) sum_j [m_j]-``. Satisfying an eventually early, or
violating an always late, scores better; N = 1 is space robustness. Boolean operators
and predicates as in space robustness.

Fragment: F and G whose operand has no temporal operator, boolean operators above
them; until, release and nested temporal operators are refused by `check` with the
operator's position. Cost: a window of w samples takes w vectorised passes, O(T w):
the running-extremum sum is not a monoid, so the O(T) block scheme does not apply
(an O(T) algorithm needs a sequential next-greater-element pass; see the README).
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
from .base import MinMaxSemantics
from .windows import pad_to

__all__ = ["Avg"]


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
        def walk(f: Formula, inside: Formula | None) -> None:
            if isinstance(f, (Until, Release)):
                op = "until" if isinstance(f, Until) else "release"
                raise EvaluationError(
                    f"metric 'avg' is defined for eventually and always only; the formula uses "
                    f"{op} at {_where(formula, f)}: {to_text(f)!r}"
                )
            if is_temporal(f):
                if inside is not None:
                    raise EvaluationError(
                        "metric 'avg' does not support nested temporal operators: "
                        f"{to_text(f)!r} at {_where(formula, f)} is inside "
                        f"{to_text(inside)!r}"
                    )
                inside = f
            for c in children(f):
                walk(c, inside)

        walk(formula, None)

    def _running(self, xp: Any, x: Any, w: int, n: int, *, is_max: bool) -> Any:
        m = x.shape[-1]
        pick = xp.maximum if is_max else xp.minimum
        run = None
        acc = None
        count = max(0, min(n, m))  # outputs with at least one sample in their window
        if count == 0:
            shape = (*x.shape[:-1], n)
            return xp.full(shape, -math.inf if is_max else math.inf, dtype=x.dtype)
        counts = None
        for j in range(w):
            c = max(0, min(count, m - j))  # outputs whose window has offset j
            if c == 0:
                break
            cur = x[..., j : j + c]
            if run is None:
                run = cur
            else:
                run = xp.concat([pick(run[..., :c], cur), run[..., c:]], axis=-1)
            part = xp.maximum(run[..., :c], 0.0) if is_max else xp.minimum(run[..., :c], 0.0)
            part = pad_to(xp, part, count, 0.0)
            acc = part if acc is None else acc + part
            ones = xp.astype(xp.arange(count) < c, x.dtype)
            counts = ones if counts is None else counts + ones
        mean = acc / counts
        value = xp.where(run > 0, mean, run) if is_max else xp.where(run > 0, run, mean)
        return pad_to(xp, value, n, -math.inf if is_max else math.inf)

    def eventually(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return self._running(xp, x, w, n, is_max=True)

    def always(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return self._running(xp, x, w, n, is_max=False)


def _where(root: Formula, node: Formula) -> str:
    trail = _path(root, node)
    return "the top" if not trail else " > ".join(trail)
