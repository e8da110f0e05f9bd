"""Space robustness online in O(1) amortised per sample: the monitor's fast route.

Min and max are the only aggregations whose sliding windows can be kept exactly in
O(1) amortised time with a monotonic deque (Lemire's "ascending minima"), so this
route serves space robustness on formulas of predicates, negation, and / or,
eventually and always; until and release, whose nested windows are not a sliding
min / max, take the monitor's window route instead. Each node emits its values in
sample order as soon as it can: a predicate at once, ``F[a, b]`` at sample ``k`` once
its child's value at ``k + b`` is known. Predicates are computed with the
evaluator's own expression code on the sample's floats, and min / max return one of
their operands, so the values are the offline signal's, bit for bit (checked by
the monitor's differential test).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from ...errors import EvaluationError
from ...stl.ast import Always, And, Eventually, Formula, Not, Or, Predicate
from ...stl.printer import to_text

__all__ = ["streamable", "build"]


def streamable(f: Formula) -> bool:
    """Whether ``f`` has only the operators this route keeps."""
    if isinstance(f, Predicate):
        return True
    if isinstance(f, Not):
        return streamable(f.child)
    if isinstance(f, And | Or):
        return all(streamable(c) for c in f.children)
    if isinstance(f, Always | Eventually):
        return streamable(f.child)
    return False


class _Pred:
    def __init__(self, p: Predicate, expr: Callable[[Any, Mapping[str, float]], float]) -> None:
        self.p, self.expr, self.greater = p, expr, p.op in (">", ">=")

    def step(self, sample: Mapping[str, float]) -> list[float]:
        lhs, rhs = self.expr(self.p.lhs, sample), self.expr(self.p.rhs, sample)
        value = lhs - rhs if self.greater else rhs - lhs
        if value != value or value in (float("inf"), float("-inf")):
            raise EvaluationError(f"predicate {to_text(self.p)!r} is not finite on the sample "
                                  f"{dict(sample)}")
        return [value]


class _Not:
    def __init__(self, child: Any) -> None:
        self.child = child

    def step(self, sample: Mapping[str, float]) -> list[float]:
        return [-v for v in self.child.step(sample)]


class _Bool:
    """n-ary and / or: children run at different delays; pair their values by sample."""

    def __init__(self, children: list[Any], pick: Callable[..., float]) -> None:
        self.children, self.pick = children, pick
        self.pending: list[deque[float]] = [deque() for _ in children]

    def step(self, sample: Mapping[str, float]) -> list[float]:
        for q, c in zip(self.pending, self.children, strict=True):
            q.extend(c.step(sample))
        out = []
        while all(self.pending):
            out.append(self.pick(q.popleft() for q in self.pending))
        return out


class _Window:
    """``F`` / ``G`` over offsets ``[a, b]``: a monotonic deque of the child's values."""

    def __init__(self, child: Any, a: int, b: int, better: Callable[[float, float], bool]
                 ) -> None:
        self.child, self.a, self.b, self.better = child, a, b, better
        self.window: deque[tuple[int, float]] = deque()
        self.i = 0  # index of the child's next value

    def step(self, sample: Mapping[str, float]) -> list[float]:
        out = []
        for v in self.child.step(sample):
            w = self.window
            while w and not self.better(w[-1][1], v):
                w.pop()
            w.append((self.i, v))
            j = self.i - self.b
            if j >= 0:
                while w[0][0] < j + self.a:
                    w.popleft()
                out.append(w[0][1])
            self.i += 1
        return out


def build(f: Formula, dt: float, expr: Callable[[Any, Mapping[str, float]], float]) -> Any:
    """The node tree of ``f``; ``root.step(sample)`` returns the values it determines."""
    from ..evaluator import sample_offsets

    if isinstance(f, Predicate):
        return _Pred(f, expr)
    if isinstance(f, Not):
        return _Not(build(f.child, dt, expr))
    if isinstance(f, And | Or):
        return _Bool([build(c, dt, expr) for c in f.children], min if isinstance(f, And) else max)
    a, b = sample_offsets(f.interval, dt)
    # keep a strictly better value behind an equal newer one out: the newer one lasts longer
    better = (lambda old, new: old > new) if isinstance(f, Eventually) else \
        (lambda old, new: old < new)
    return _Window(build(f.child, dt, expr), a, b, better)
