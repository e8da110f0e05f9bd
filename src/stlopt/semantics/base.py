"""The `Semantics` protocol: what a robustness metric supplies to the evaluator.

A metric is a value, not a branch in the evaluator: it provides its n-ary AND / OR,
its windowed ALWAYS / EVENTUALLY / UNTIL, negation, and an optional predicate
override. The evaluator (`evaluator.py`) is the only code that walks the formula and
calls these hooks; it hands every hook arrays of layout ``batch_shape x n`` (time
last) and the array namespace ``xp`` they belong to, so one implementation serves
NumPy and torch.

Most metrics need only say what their AND and OR are, as an `Aggregator` (a monoid
over a small state, e.g. (count, sum) for a mean): `AggregatorSemantics` then derives
the n-ary operators, the O(T) windows (`windows.sliding`) and until from them. NEW,
whose AND depends on the minimum of its arguments, and avg, whose window is not a
monoid, override the hooks directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .windows import (
    MAX,
    MIN,
    Monoid,
    State,
    pad_to,
    sliding,
    sliding_max,
    sliding_min,
    window_view,
)

if TYPE_CHECKING:
    from ..stl.ast import Formula, Predicate
    from ..trace import Trace
    from .backend import Array, Namespace

__all__ = ["Semantics", "Aggregator", "AggregatorSemantics", "MinMaxSemantics",
           "PredicateContext", "position"]


def position(root: Formula, node: Formula) -> str:
    """Where ``node`` sits in ``root``, for messages: ``"the top"`` or the path of
    ``Class[child index]`` steps from the root, e.g. ``"Eventually[0] > Or[1]"``."""
    from ..stl.transforms import children

    def path(f: Formula, trail: tuple[str, ...]) -> tuple[str, ...] | None:
        if f is node:
            return trail
        for i, c in enumerate(children(f)):
            found = path(c, (*trail, f"{type(f).__name__}[{i}]"))
            if found is not None:
                return found
        return None

    trail = path(root, ())
    return "the top" if not trail else " > ".join(trail)


class PredicateContext:
    """What a predicate override may need beyond its raw value on ``[lo, hi)``:
    the predicate node, the trace, ``values(a, b)``, the raw values on any other
    sample range (time robustness looks past ``hi`` to the end of the current run),
    and ``prepared``, what the metric's `Semantics.prepare` returned for this
    evaluation (AGM: each predicate's scale)."""

    __slots__ = ("predicate", "trace", "lo", "hi", "values", "prepared")

    def __init__(self, predicate: Predicate, trace: Trace, lo: int, hi: int,
                 values: Callable[[int, int], Array], prepared: object = None) -> None:
        self.predicate, self.trace, self.lo, self.hi = predicate, trace, lo, hi
        self.values, self.prepared = values, prepared


class Semantics:
    """Base class of a metric's operators. Subclasses override the hooks they change.

    ``needs_nnf``: the evaluator rewrites the formula into negation normal form
    first (no ``Not`` reaches the metric). Window hooks receive the child's values on
    the samples the parent needs, and return ``n`` values where output ``i`` is the
    operator over child positions ``i .. i + w - 1``; positions past the end of the
    child's values are missing (the window is clipped; an empty one gives the identity).
    """

    name: ClassVar[str] = "?"
    needs_nnf: ClassVar[bool] = False
    # the largest |predicate value| the metric's arithmetic represents (k r must not
    # overflow in LSE, say); beyond it the evaluator refuses instead of returning inf
    max_magnitude: float = math.inf

    def check(self, formula: Formula, trace: Trace) -> None:
        """Refuse formulas or traces the metric cannot evaluate (before any work), on
        the formula as the user wrote it (so positions in messages are theirs)."""

    def prepare(self, formula: Formula, trace: Trace) -> object:
        """What this evaluation needs fixed before the walk, computed on the formula the
        hooks will see (after the NNF where ``needs_nnf``); handed to the predicate hook
        as ``ctx.prepared``. A `Semantics` keeps no state between evaluations: one
        instance may evaluate many traces, from several threads."""
        return None

    def predicate(self, xp: Namespace, value: Array, ctx: PredicateContext) -> Array:
        return value

    def neg(self, xp: Namespace, x: Array) -> Array:
        return -x

    def and_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        """n-ary AND; ``xs`` yields the children's values lazily, in order (call
        ``list(xs)`` when the metric needs them all at once)."""
        raise NotImplementedError

    def or_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        raise NotImplementedError

    def always(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        raise NotImplementedError

    def eventually(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        raise NotImplementedError

    def until(self, xp: Namespace, left: Array, right: Array, a: int, b: int, n: int) -> Array:
        """``left`` holds child values from sample 0 of the output, ``right`` from sample ``a``.

        Output ``i``: OR over ``j in [a, b]`` of AND(right[i + j - a], AND of left[i .. i+j-1]),
        the inner AND skipped at ``j = 0`` (strict until, docs/semantics.md section 3); offsets
        past the end of ``right`` are left out of the OR.
        """
        raise NotImplementedError

    def release(self, xp: Namespace, left: Array, right: Array, a: int, b: int, n: int) -> Array:
        """``phi R psi``, by its definition ``!(!phi U !psi)``. Metrics evaluated on the
        negation normal form override this with the direct dual, so that no negation
        reappears above a temporal operator."""
        return self.neg(xp, self.until(xp, self.neg(xp, left), self.neg(xp, right), a, b, n))


@dataclass(frozen=True)
class Aggregator:
    """An n-ary operator as a monoid: ``finish(combine(lift(r_1), ..., lift(r_m)))``.

    ``lift`` turns values into states (tuples of arrays), ``finish`` states into
    values; the identity state is the empty set, which finishes to the operator's
    identity (-inf for OR, +inf for AND).
    """

    monoid: Monoid
    lift: Callable[[Namespace, Array], State]
    finish: Callable[[Namespace, State], Array]

    def reduce(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        state: State | None = None
        for x in xs:
            s = self.lift(xp, x)
            state = s if state is None else self.monoid.combine(xp, state, s)
        assert state is not None, "n-ary operators have at least one child"
        return self.finish(xp, state)

    def window(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return self.finish(xp, sliding(xp, self.lift(xp, x), w, n, self.monoid))

    def pad(self, xp: Namespace, state: State, n: int) -> State:
        return tuple(pad_to(xp, s, n, f) for s, f in zip(state, self.monoid.identity,
                                                         strict=True))


class AggregatorSemantics(Semantics):
    """A metric defined by its AND and OR aggregators (``conj``, ``disj``)."""

    conj: Aggregator
    disj: Aggregator

    def and_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        return self.conj.reduce(xp, xs)

    def or_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        return self.disj.reduce(xp, xs)

    def always(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return self.conj.window(xp, x, w, n)

    def eventually(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return self.disj.window(xp, x, w, n)

    def until(self, xp: Namespace, left: Array, right: Array, a: int, b: int, n: int) -> Array:
        return _until_loop(xp, self.conj, self.disj, left, right, a, b, n, math.inf)

    def release(self, xp: Namespace, left: Array, right: Array, a: int, b: int, n: int) -> Array:
        if not self.needs_nnf:
            return super().release(xp, left, right, a, b, n)
        # the direct dual: AND over the window of OR(psi, OR of phi over [k, k'))
        return _until_loop(xp, self.disj, self.conj, left, right, a, b, n, -math.inf)


# Elements of one state component's (offsets x outputs) matrix up to which until and
# release take the offsets as an axis (`_until_offsets_axis`) instead of a Python loop
# over them: a value at one time (the optimiser's case, n = 1, b ~ 1000) then costs
# ~ 4 log2(b) NumPy calls instead of ~ 15 b. 2^16 elements: half a MB per component
# (AGM's states have four, the scan's temporaries a few more), and beyond it, many
# outputs, the loop's calls are long enough that their overhead no longer counts.
_OFFSETS_AXIS_BUDGET = 1 << 16


def _until_loop(xp: Namespace, inner_op: Aggregator, outer_op: Aggregator, left: Array,
                right: Array, a: int, b: int, n: int, left_fill: float) -> Array:
    """Until (inner AND, outer OR) or the release dual (inner OR, outer AND).

    O(n * b): one pass per offset j, the inner operator carried as a monoid state.
    Offsets past the end of ``right`` are left out of the outer operator. Few outputs
    take `_until_offsets_axis` (the same values, up to rounding); the loop below is
    the definition it is tested against (`_until_offsets_loop`).
    """
    fast = _until_offsets_axis(inner_op, outer_op, left, right, a, b, n, left_fill)
    if fast is not None:
        return fast
    return _until_offsets_loop(xp, inner_op, outer_op, left, right, a, b, n, left_fill)


def _until_offsets_loop(xp: Namespace, inner_op: Aggregator, outer_op: Aggregator, left: Array,
                        right: Array, a: int, b: int, n: int, left_fill: float) -> Array:
    """`_until_loop` as one pass per offset j: O(n * b) in b + 1 Python steps."""
    left = pad_to(xp, left, n + b, left_fill)
    valid_right = right.shape[-1]
    inner: State | None = None
    outer: State | None = None
    for j in range(b + 1):
        if j >= a:
            k = j - a
            count = max(0, min(n, valid_right - k))  # outputs whose offset j exists
            if count:
                r = right[..., k : k + count]
                if inner is None:
                    term = r
                else:  # binary AND(psi, AND(phi...)): not flattened (AGM is not associative)
                    inner_value = inner_op.finish(xp, tuple(s[..., :count] for s in inner))
                    term = inner_op.reduce(xp, (r, inner_value))
                state = outer_op.pad(xp, outer_op.lift(xp, term), n)
                outer = state if outer is None else outer_op.monoid.combine(xp, outer, state)
        step = inner_op.lift(xp, left[..., j : j + n])
        inner = step if inner is None else inner_op.monoid.combine(xp, inner, step)
    if outer is None:  # no offset of the window lies inside the trace: the identity
        shape = (*right.shape[:-1], n)
        return outer_op.finish(xp, outer_op.pad(xp, outer_op.lift(
            xp, xp.zeros((*shape[:-1], 0), dtype=right.dtype)), n))
    return outer_op.finish(xp, outer)


def _until_offsets_axis(inner_op: Aggregator, outer_op: Aggregator, left: Array, right: Array,
                        a: int, b: int, n: int, left_fill: float) -> Array:
    """`_until_loop` with the offsets as an axis: the same terms, combined in another order.

    NumPy only, finite or infinite but not NaN values, and at most
    `_OFFSETS_AXIS_BUDGET` elements per (offsets x outputs) matrix; else None (the
    loop). With ``K`` the offsets that reach ``right`` for output 0 (the loop's
    others add nothing to any output):

    - the inner operator's states over ``left[i .. i + j - 1]`` for every offset j, as
      a Hillis-Steele prefix scan along the offsets axis: ``ceil(log2 K)`` combines of
      the states with themselves shifted by 1, 2, 4, ..., ``combine(earlier, later)``
      so that non-commutative rounding keeps the loop's order of samples;
    - the terms, the binary inner AND(right, inner) as in the loop (not flattened);
    - the outer operator as a pairwise tree over the offsets axis, the offsets past
      the end of ``right`` for an output (``i + k >= len(right)``) and the odd one out
      of a level replaced by the identity state, which every combine leaves exactly
      unchanged (the loop leaves those offsets out).

    The loop folds left to right; the scan and the tree group the same combinations
    otherwise, so values agree up to rounding (tests/semantics/test_until_vectorised.py:
    relative and absolute 1e-12 against `_until_offsets_loop`).
    """
    if not (isinstance(left, np.ndarray) and isinstance(right, np.ndarray)) or n < 1:
        return None
    valid_right = right.shape[-1]
    K = min(b - a + 1, valid_right)  # offsets a .. a + K - 1
    batch = math.prod(np.broadcast_shapes(left.shape[:-1], right.shape[:-1]))
    if K < 1 or batch * n * (b + 1) > _OFFSETS_AXIS_BUDGET:
        return None
    if np.isnan(left).any() or np.isnan(right).any():
        return None  # the loop's NaN, which the evaluator reports
    left = pad_to(np, left, n + b, left_fill)
    first = max(a, 1)  # offsets first .. a + K - 1 have an inner operator over j samples
    rows = a + K - first
    # the offsets' terms, offsets x outputs: right[i + k] (0 past its end: masked below)
    R = window_view(np, right, n, K, 0.0)  # ... x K x n, row k = right[k : k + n]
    terms = []
    if a == 0:
        terms.append(R[..., :1, :])  # offset 0: psi alone
    if rows:
        # L[..., j, i] = left[i + j], j = 0 .. a + K - 2: the samples the inner states take
        L = np.ascontiguousarray(window_view(np, left, n, a + K - 1, left_fill))
        states = _prefix_scan(inner_op.monoid, inner_op.lift(np, L))
        inner = inner_op.finish(np, tuple(s[..., first - 1 :, :] for s in states))
        # binary AND(psi, AND(phi...)): not flattened (AGM is not associative)
        terms.append(inner_op.reduce(np, (np.ascontiguousarray(R[..., K - rows :, :]), inner)))
    term = terms[0] if len(terms) == 1 else np.concatenate(
        [np.broadcast_to(t, (*np.broadcast_shapes(*(u.shape[:-2] for u in terms)),
                             *t.shape[-2:])) for t in terms], axis=-2)
    outside = (np.arange(K)[:, None] + np.arange(n)[None, :]) >= valid_right  # K x n
    state = tuple(np.where(outside, e, s) for s, e in zip(outer_op.lift(np, term),
                                                             outer_op.monoid.identity,
                                                             strict=True))
    state = _tree_reduce(outer_op.monoid, state)
    return outer_op.finish(np, state)


def _prefix_scan(monoid: Monoid, states: State) -> State:
    """Inclusive prefix combinations along axis -2 (Hillis-Steele): after the step of
    shift ``d``, row ``j`` holds rows ``max(0, j - 2d + 1) .. j`` combined, earlier
    rows first; ``ceil(log2 m)`` steps for ``m`` rows."""
    m = states[0].shape[-2]
    d = 1
    while d < m:
        later = monoid.combine(np, tuple(s[..., :-d, :] for s in states),
                               tuple(s[..., d:, :] for s in states))
        states = tuple(np.concatenate([np.broadcast_to(s[..., :d, :], (*c.shape[:-2], d,
                                                                        c.shape[-1])), c],
                                      axis=-2)
                       for s, c in zip(states, later, strict=True))
        d *= 2
    return states


def _tree_reduce(monoid: Monoid, states: State) -> State:
    """The combination of all rows along axis -2 (at least one), pairwise level by
    level, an odd row out paired with the identity state; the axis is dropped."""
    while states[0].shape[-2] > 1:
        if states[0].shape[-2] % 2:
            states = tuple(np.concatenate([s, np.full((*s.shape[:-2], 1, s.shape[-1]), e)],
                                          axis=-2)
                           for s, e in zip(states, monoid.identity, strict=True))
        states = monoid.combine(np, tuple(s[..., 0::2, :] for s in states),
                                tuple(s[..., 1::2, :] for s in states))
    return tuple(s[..., 0, :] for s in states)


def _fold(xp: Namespace, op: Callable[[Array, Array], Array], np_op: Callable[..., object],
          xs: Iterable[Array]) -> Array:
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


def _identity_lift(xp: Namespace, x: Array) -> State:
    return (x,)


def _identity_finish(xp: Namespace, s: State) -> Array:
    return s[0]


MIN_AGG = Aggregator(Monoid((math.inf,), (MIN,)), _identity_lift, _identity_finish)
MAX_AGG = Aggregator(Monoid((-math.inf,), (MAX,)), _identity_lift, _identity_finish)


class MinMaxSemantics(AggregatorSemantics):
    """Space robustness's recursion: AND = min, OR = max, windows in O(T)."""

    conj = MIN_AGG
    disj = MAX_AGG

    def and_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        return _fold(xp, xp.minimum, np.minimum, xs)

    def or_(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        return _fold(xp, xp.maximum, np.maximum, xs)

    def always(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return sliding_min(xp, x, w, n)

    def eventually(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        return sliding_max(xp, x, w, n)

    def until(self, xp: Namespace, left: Array, right: Array, a: int, b: int, n: int) -> Array:
        """O(T) on NumPy, by min / max distributing over each other: with ``c = b - a``,
        ``rho(i) = min(G[0, a) phi (i), F[0, c] psi (i + a), U(i))``, where ``U`` is the
        unbounded strict until of ``phi`` shifted by ``a`` and ``psi``, over the samples
        given (the offsets a bounded window reaches are among them, which is all the
        identity needs). The same values as the offset loop, which torch keeps
        (autograd) and NaN input takes (to surface as the evaluator's NaN error)."""
        if (not isinstance(left, np.ndarray) or not isinstance(right, np.ndarray)
                or np.isnan(left).any() or np.isnan(right).any()):
            return super().until(xp, left, right, a, b, n)
        from .kernels.compiled import unbounded_until

        width = right.shape[-1]  # right[k] is psi at output k + a
        phi = pad_to(np, left, max(n, width) + a, math.inf)
        head = sliding_min(np, phi, a, n) if a > 0 else np.full((*phi.shape[:-1], n), math.inf)
        reach = sliding_max(np, right, b - a + 1, n)  # -inf where no offset exists
        tail = np.full((*np.broadcast_shapes(phi.shape[:-1], right.shape[:-1]), n), -math.inf)
        m = min(n, width)
        if m:
            tail[..., :m] = unbounded_until(phi[..., a : a + width], right)[..., :m]
        return np.minimum(np.minimum(head, reach), tail)
