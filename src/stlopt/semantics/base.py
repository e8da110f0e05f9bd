"""The `Semantics` protocol: what a robustness metric supplies to the evaluator.

A metric is a value, not a branch in the evaluator: it provides its n-ary AND / OR,
its windowed ALWAYS / EVENTUALLY / UNTIL, negation, and an optional predicate
override. The evaluator (`evaluator.py`) is the only code that walks the formula and
calls these hooks; it hands every hook arrays of layout ``batch_shape x n`` (time
last) and the array namespace ``xp`` they belong to, so one implementation serves
NumPy and torch.

`MinMaxSemantics` is the space-robustness recursion (min / max, O(T) windows);
metrics that differ only at the predicates (Boolean, time robustness) subclass it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any, ClassVar

import numpy as np

from .windows import pad_to, sliding_max, sliding_min

__all__ = ["Semantics", "MinMaxSemantics", "PredicateContext"]


class PredicateContext:
    """What a predicate override may need beyond the raw value ``lhs - rhs``."""

    __slots__ = ("predicate", "lhs", "rhs", "trace", "lo", "hi")

    def __init__(self, predicate: Any, lhs: Any, rhs: Any, trace: Any, lo: int, hi: int) -> None:
        self.predicate, self.lhs, self.rhs = predicate, lhs, rhs
        self.trace, self.lo, self.hi = trace, lo, hi


class Semantics:
    """Base class of a metric's operators. Subclasses override the hooks they change.

    ``needs_nnf``: the evaluator rewrites the formula into negation normal form
    first (no ``Not`` reaches the metric). Window hooks receive the child's values on
    the samples the parent needs, and return ``n`` values where output ``i`` is the
    operator over child positions ``i .. i + w - 1`` (missing positions: the identity).
    """

    name: ClassVar[str] = "?"
    needs_nnf: ClassVar[bool] = False

    def predicate(self, xp: Any, value: Any, ctx: PredicateContext) -> Any:
        return value

    def neg(self, xp: Any, x: Any) -> Any:
        return -x

    def and_(self, xp: Any, xs: Iterable[Any]) -> Any:
        """n-ary AND; ``xs`` yields the children's values lazily, in order (call
        ``list(xs)`` when the metric needs them all at once)."""
        raise NotImplementedError

    def or_(self, xp: Any, xs: Iterable[Any]) -> Any:
        raise NotImplementedError

    def always(self, xp: Any, x: Any, w: int, n: int) -> Any:
        raise NotImplementedError

    def eventually(self, xp: Any, x: Any, w: int, n: int) -> Any:
        raise NotImplementedError

    def until(self, xp: Any, left: Any, right: Any, a: int, b: int, n: int) -> Any:
        """``left`` holds child values from sample 0 of the output, ``right`` from sample ``a``.

        Output ``i``: OR over ``j in [a, b]`` of AND(right[i + j - a], AND of left[i .. i+j-1]),
        the inner AND skipped at ``j = 0`` (strict until, metrics.md section 1).
        """
        raise NotImplementedError


def _fold(xp: Any, op: Any, np_op: Any, xs: Iterable[Any]) -> Any:
    """``op`` folded over ``xs``; on NumPy into one fresh buffer (no temporaries).

    Allocation matters here: at T = 1e6 a fresh 8 MB result per pair costs more in
    page faults than the comparison itself. Children arrive lazily, so each is folded
    and freed before the next is computed; only the node's own result is new
    (tensors stay out-of-place for autograd).
    """
    it = iter(xs)
    out = next(it)
    second = next(it, None)
    if second is None:
        return out
    out = op(out, second)
    del second
    if isinstance(out, np.ndarray):
        for x in it:
            np_op(out, x, out=out)
        return out
    for x in it:
        out = op(out, x)
    return out


class MinMaxSemantics(Semantics):
    """Space robustness's recursion: AND = min, OR = max, windows in O(T)."""

    def and_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return _fold(xp, xp.minimum, np.minimum, xs)

    def or_(self, xp: Any, xs: Iterable[Any]) -> Any:
        return _fold(xp, xp.maximum, np.maximum, xs)

    def always(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return sliding_min(xp, x, w, n)

    def eventually(self, xp: Any, x: Any, w: int, n: int) -> Any:
        return sliding_max(xp, x, w, n)

    def until(self, xp: Any, left: Any, right: Any, a: int, b: int, n: int) -> Any:
        # O(n * b): one vectorised pass per offset j, carrying min(left[i .. i+j-1]).
        left = pad_to(xp, left, n + b, math.inf)
        right = pad_to(xp, right, n + b - a, -math.inf)
        running = None
        best = None
        for j in range(b + 1):
            if j >= a:
                r = right[..., j - a : j - a + n]
                term = r if running is None else xp.minimum(r, running)
                best = term if best is None else xp.maximum(best, term)
            cur = left[..., j : j + n]
            running = cur if running is None else xp.minimum(running, cur)
        return best
