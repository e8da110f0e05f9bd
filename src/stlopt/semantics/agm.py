"""AGM robustness: arithmetic-geometric mean (Mehdipour, Vasile & Belta 2019).

Predicates are normalised to [-1, 1] first: each is divided by a scale, by default
the largest |f| over the box of the trace's (or task's) channel bounds, found by
interval arithmetic over the predicate's expression (exact for predicates linear in
each channel, the usual ``x > c``; an upper bound otherwise, which still keeps values
in [-1, 1]). ``scale=`` sets one scale for every predicate, ``scales=`` a scale per
predicate (keyed by its text, as printed). Values still outside [-1, 1] are clipped
and counted: a `NormalizationWarning` says how many, never silently.

With ``[r]- = min(r, 0)``, ``[r]+ = max(r, 0)`` and m arguments (docs/semantics.md section 5.5):
``AND(r) = (1/m) sum [r_i]-`` if some r_i <= 0, else ``(prod (1 + r_i))^(1/m) - 1``;
``OR(r) = (1/m) sum [r_i]+`` if some r_i > 0, else ``1 - (prod (1 - r_i))^(1/m)``.
Both are additive: an n-ary node and a window need the count of arguments, whether
the branch condition holds for one of them (the min <= 0 for AND, the max > 0 for
OR), the sum of the clipped parts and the sum of log1p terms. n-ary nodes compute
them elementwise (on NumPy in cache-sized chunks, the log1p terms only where the
geometric branch is taken); windows take the count from the window's length (a
clipped window divides by the samples it has), AND's condition from the O(T)
sliding min, OR's from the clipped sum itself (a sum of [r]+ is > 0 exactly when
some r > 0) and the two sums from O(T) sliding sums. Until and release carry the
same quantities as a monoid state (`_SUMS`). Geometric means as
``expm1(mean(log1p(.)))``.
Arguments of exactly 0 (a decision): the branch conditions are kept as the paper
writes them, AND's arithmetic branch on "some r_i <= 0", OR's on "some r_i > 0". With
negation ``-`` the two operators are then not De Morgan duals where an argument is
exactly 0 (everywhere else they are), and the formula as written decides the value:
``a | b`` at (0, -0.5) takes OR's geometric branch, ``1 - sqrt(1.5) = -0.2247``, while
``!(!a & !b)`` is ``-AND(0, 0.5) = 0`` (AND's arithmetic branch); ``a & b`` at (0, 0.5)
is 0, while ``!(!a | !b)`` is ``sqrt(1.5) - 1 = +0.2247``. Rewriting one form into the
other would change the value, so the evaluator does none (no NNF for AGM); every
route of one operator (n-ary node, window, until / release, NumPy and torch) follows
that operator's definition at 0 (tested). A consequence, also the paper's: at an
argument exactly 0 the sign can contradict Boolean satisfaction (``x > 0`` is false at
0, ``x >= 0`` true), the soundness counter-examples of Table I at a predicate of 0.
Claims (seed paper Table I): weakly smooth, sound, shadow-lifting; not convergent,
not scale-invariant. (Measured: discontinuous where an argument crosses 0.)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

import array_api_compat
import numpy as np

from ..errors import EvaluationError
from ..stl.ast import Abs, BinOp, Const, Expr, Formula, Neg, Predicate, Var
from ..stl.printer import to_text
from ..stl.transforms import channels as formula_channels
from ..stl.transforms import predicates
from .backend import chunked, same_numpy
from .base import Aggregator, AggregatorSemantics, PredicateContext
from .windows import ADD, Monoid, sliding_min, sliding_op

if TYPE_CHECKING:
    from ..trace import Trace
    from .backend import Array, Namespace

__all__ = ["AGM", "NormalizationWarning", "expression_range"]

_SUMS = Monoid((0.0, 0.0, 0.0, 0.0), (ADD, ADD, ADD, ADD))


class NormalizationWarning(UserWarning):
    """AGM clipped predicate values that fell outside [-1, 1] after scaling; ``count``
    says how many, ``predicate`` of which predicate (its text), ``keys`` one per bound
    its channels left (``x < 0.7 | x>``): a command line shows a warning only when it
    has a key not shown before, however many evaluations clip (a monitor evaluates
    every chunk)."""

    def __init__(self, message: str, count: int = 0, predicate: str = "",
                 keys: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.count = count
        self.predicate = predicate
        self.keys = keys or (predicate,)


def _left_bounds(xp: Namespace, ctx: PredicateContext) -> tuple[str, list[str]]:
    """Which channel of the predicate left which of its bounds, and by how much, on
    the samples the predicate was read on ("" when none did: the scale was given too
    small); and the bounds left (``x<``, ``y>``)."""
    out: list[str] = []
    sides: list[str] = []
    for ch in sorted(formula_channels(ctx.predicate)):
        lo_hi = ctx.trace.bounds.get(ch)
        if lo_hi is None:
            continue
        v = ctx.trace[ch][..., ctx.lo:ctx.hi]
        low, high = float(xp.min(v)), float(xp.max(v))
        lo, hi = lo_hi
        if low < lo:
            out.append(f"channel {ch} fell to {low:.6g}, {lo - low:.3g} below its lower "
                       f"bound {lo:g}")
            sides.append(f"{ch}<")
        if high > hi:
            out.append(f"channel {ch} rose to {high:.6g}, {high - hi:.3g} above its upper "
                       f"bound {hi:g}")
            sides.append(f"{ch}>")
    return "; ".join(out), sides


def _and_lift(xp: Namespace, r: Array) -> tuple[Array, ...]:
    return (xp.ones_like(r), xp.astype(r <= 0, r.dtype), *_terms(xp, r, True))


def _expm1(xp: Namespace, z: Array) -> Array:
    """``expm1(z)``, +inf at +inf without an infinite local derivative: the backward
    pass of ``where`` would multiply it by the zero gradient of an unselected branch
    (NaN). The log1p sums are +inf exactly when an argument is infinite (a clipped
    window's identity at the trace end)."""
    finite = xp.isfinite(z)
    return xp.where(finite, xp.expm1(xp.where(finite, z, 0.0)), z)


def _and_finish(xp: Namespace, s: tuple[Array, ...]) -> Array:
    count, nonpos, neg, logs = s
    return xp.where(count == 0, math.inf, _agm_value(xp, True, count, nonpos > 0, neg, logs))


def _or_lift(xp: Namespace, r: Array) -> tuple[Array, ...]:
    return (xp.ones_like(r), xp.astype(r > 0, r.dtype), *_terms(xp, r, False))


def _or_finish(xp: Namespace, s: tuple[Array, ...]) -> Array:
    count, pos, total, logs = s
    return xp.where(count == 0, -math.inf, _agm_value(xp, False, count, pos > 0, total, logs))


def _agm_value(xp: Namespace, is_and: bool, count: Array, arithmetic: Array, clipped: Array,
               logs: Array) -> Array:
    """The definition, once: where ``arithmetic`` (AND: some argument <= 0; OR: some
    argument > 0), the mean of the clipped parts; elsewhere the geometric mean,
    ``expm1(mean log1p)``, of ``1 + r`` (AND) or ``1 - r`` (OR)."""
    m = xp.maximum(count, 1.0) if not isinstance(count, int) else count
    geometric = _expm1(xp, logs / m)
    return xp.where(arithmetic, clipped / m, geometric if is_and else -geometric)


def _terms(xp: Namespace, r: Array, is_and: bool) -> tuple[Array, Array]:
    """The clipped part and the log1p term of each value: ``([r]-, log1p([r]+))`` for
    AND, ``([r]+, log1p(-[r]-))`` for OR."""
    if is_and:
        return xp.minimum(r, 0.0), xp.log1p(xp.maximum(r, 0.0))
    return xp.maximum(r, 0.0), xp.log1p(-xp.minimum(r, 0.0))


def _nary(xp: Namespace, xs: Iterable[Array], is_and: bool) -> Array:
    """AND / OR of the children (m of them): their extremum decides the branch, then
    the mean of the clipped parts or the geometric mean through log1p."""
    xs = list(xs)
    if len(xs) == 1:
        return xs[0]

    def combine(*rs: Array) -> Array:
        pick = xp.minimum if is_and else xp.maximum
        ext = rs[0]
        for r in rs[1:]:
            ext = pick(ext, r)
        clip = xp.minimum if is_and else xp.maximum
        clipped = clip(rs[0], 0.0)
        for r in rs[1:]:
            clipped = clipped + clip(r, 0.0)
        m = len(rs)
        # the geometric branch: every argument > 0 (AND) or <= 0 (OR), so the log1p
        # terms are log1p(r) and log1p(-r); where no output takes it, skip them
        geo = ext > 0 if is_and else ext <= 0
        if (isinstance(ext, np.ndarray) and ext.ndim == 1 and not geo.all()
                and all(np.shape(r) == ext.shape for r in rs)):
            value = clipped / m
            where = np.flatnonzero(geo)
            if where.size:
                logs = sum(_terms(np, r[where], is_and)[1] for r in rs)
                value[where] = _agm_value(np, is_and, m, False, clipped[where], logs)
            return value
        logs = sum(_terms(xp, r, is_and)[1] for r in rs)
        return _agm_value(xp, is_and, m, xp.logical_not(geo), clipped, logs)

    return chunked(combine, xs) if same_numpy(xs) else combine(*xs)


def _window(xp: Namespace, x: Array, w: int, n: int, is_and: bool) -> Array:
    """AND / OR over windows of ``w`` samples, ``n`` outputs; past the end of ``x`` a
    window counts only the samples it has, and an empty one is the identity."""
    T = x.shape[-1]
    count = xp.clip(T - xp.arange(n, dtype=x.dtype, device=array_api_compat.device(x)), 0, w)
    numpy = isinstance(x, np.ndarray)
    c, g = (chunked(lambda r: _terms(np, r, is_and), [x], outs=2) if numpy
            else _terms(xp, x, is_and))
    clipped = sliding_op(xp, c, w, n, ADD)
    del c
    logs = sliding_op(xp, g, w, n, ADD)
    del g
    # AND's branch needs the minimum (a 0 is "<= 0" but adds nothing to the sum);
    # OR's is "some r > 0", exactly "the sum of the [r]+ is > 0" (no cancellation)
    extreme = sliding_min(xp, x, w, n) if is_and else clipped

    def value(count: Array, extreme: Array, clipped: Array, logs: Array) -> Array:
        v = _agm_value(xp, is_and, count, extreme <= 0 if is_and else extreme > 0, clipped,
                       logs)
        return xp.where(count == 0, math.inf if is_and else -math.inf, v)

    count = xp.broadcast_to(count, extreme.shape)
    parts = [count, extreme, clipped, logs]
    return chunked(value, parts) if numpy and same_numpy(parts) else value(*parts)


def expression_range(e: Expr, bounds: Mapping[str, tuple[float, float]]) -> tuple[float, float]:
    """Interval arithmetic: a range that contains ``e`` over the box ``bounds``."""
    if isinstance(e, Var):
        return bounds[e.name]
    if isinstance(e, Const):
        return e.value, e.value
    if isinstance(e, Neg):
        lo, hi = expression_range(e.operand, bounds)
        return -hi, -lo
    if isinstance(e, Abs):
        lo, hi = expression_range(e.operand, bounds)
        if lo >= 0:
            return lo, hi
        if hi <= 0:
            return -hi, -lo
        return 0.0, max(-lo, hi)
    assert isinstance(e, BinOp)
    a, b = expression_range(e.left, bounds), expression_range(e.right, bounds)
    if e.op == "+":
        return a[0] + b[0], a[1] + b[1]
    if e.op == "-":
        return a[0] - b[1], a[1] - b[0]
    if e.op == "*":
        products = [x * y for x in a for y in b]
        return min(products), max(products)
    if b[0] <= 0 <= b[1]:
        return -math.inf, math.inf
    quotients = [x / y for x in a for y in b]
    return min(quotients), max(quotients)


class AGM(AggregatorSemantics):
    name = "agm"

    def __init__(self, scale: float | None = None,
                 scales: Mapping[str, float] | None = None) -> None:
        self.scale = scale
        self.scales = dict(scales or {})
        self.conj = Aggregator(_SUMS, _and_lift, _and_finish)
        self.disj = Aggregator(_SUMS, _or_lift, _or_finish)

    def prepare(self, formula: Formula, trace: Trace) -> dict[Predicate, float]:
        """Every predicate's scale, fixed before evaluating (and what is missing named)."""
        texts = {to_text(p): p for p in predicates(formula)}
        unknown = sorted(set(self.scales) - set(texts))
        if unknown:
            raise EvaluationError(
                f"scales= names predicate(s) not in the formula: {', '.join(map(repr, unknown))}"
                f"; its predicates are {', '.join(map(repr, texts))}"
            )
        return {p: self._scale_for(p, text, trace) for text, p in texts.items()}

    def _scale_for(self, p: Predicate, text: str, trace: Trace) -> float:
        if text in self.scales:
            return float(self.scales[text])
        if self.scale is not None:
            return float(self.scale)
        from ..stl.transforms import channels

        missing = sorted(channels(p) - set(trace.bounds))
        if missing:
            raise EvaluationError(
                f"AGM normalises each predicate to [-1, 1] but predicate {text!r} reads "
                f"channel {missing[0]!r}, which has no bounds; give the trace bounds="
                f"{{{missing[0]!r}: (lo, hi)}} (or the task's channel bounds), or a scale "
                "with scale=... or scales={...}"
            )
        lo, hi = expression_range(BinOp("-", p.lhs, p.rhs), trace.bounds)
        scale = max(abs(lo), abs(hi))
        if not (math.isfinite(scale) and scale > 0):
            raise EvaluationError(
                f"cannot bound predicate {text!r} over the channel bounds (range "
                f"[{lo:g}, {hi:g}]); give it an explicit scale with scales={{{text!r}: ...}}"
            )
        return scale

    def and_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        return _nary(xp, xs, is_and=True)

    def or_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        return _nary(xp, xs, is_and=False)

    def always(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return _window(xp, x, w, n, is_and=True)

    def eventually(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return _window(xp, x, w, n, is_and=False)

    def predicate(self, xp: Namespace, value: Array, ctx: PredicateContext) -> Array:
        r = value / ctx.prepared[ctx.predicate]
        if r.shape == () or r.shape[-1] == 0 or (bool(xp.max(r) <= 1.0)
                                                  and bool(xp.min(r) >= -1.0)):
            return r  # nothing to clip (two reductions, no temporary)
        outside = int(xp.sum(xp.astype(xp.abs(r) > 1.0, xp.int64)))
        if outside:
            text = to_text(ctx.predicate)
            why, sides = _left_bounds(xp, ctx)
            why = why or (f"its scale {ctx.prepared[ctx.predicate]:g} is smaller than the "
                          "predicate's values reach")
            warnings.warn(NormalizationWarning(
                f"AGM clipped {outside} value(s) of predicate {text!r} to [-1, 1]: {why}",
                outside, text, tuple(f"{text} | {side}" for side in sides or ["scale"])),
                stacklevel=2)
            r = xp.clip(r, -1.0, 1.0)
        return r

    def __repr__(self) -> str:
        return f"AGM(scale={self.scale}, scales={self.scales})"
