"""Smooth robustness (Gilpin, Kurtz & Lin 2020): Boltzmann mean for OR, LSE for AND.

``OR(r) = sum r_i exp(k_or r_i) / sum exp(k_or r_i)`` (a weighted mean, <= max),
``AND(r) = -(1/k_and) log sum exp(-k_and r_i)`` (<= min) (docs/semantics.md section 5.4). Both
under-approximate, so the value is sound only when negations sit on predicates: the
evaluator works on the negation normal form (``needs_nnf``).

Parameters are named by their role: ``k_or`` sharpens OR and eventually (the
Boltzmann mean), ``k_and`` AND and always (the log-sum-exp soft min). The old names,
the reverse of Gilpin et al.'s numbering, stay accepted as aliases by the registry
with the meaning they always had here: ``k1`` = ``k_or``, ``k2`` = ``k_and``.

Precision: every Boltzmann mean is evaluated as ``M + sum (r - M) w / sum w`` with
``w = exp(k (r - M))`` and ``M`` the largest value *of the samples it combines* (never
from ``sum r exp(k r)``, never relative to a value outside them): each term ``(r - M)
w`` lies in ``[-1/(k e), 0]``, the largest sample has weight 1, so nothing cancels an
offset-sized quantity, no weight of the combined samples underflows next to a value
that is not among them, and the error stays a few ulps of the largest |value|
combined, whatever constant the values sit at (``r`` near -1e30 gives -1e30, not -1)
and whatever lies outside a window (a window of zeros beside 1e12 gives exactly its
own mean). ``D <= 0`` term by term, so no mean exceeds the largest value it combines
(soundness: never above space); windows are also clamped to their minimum, which
only ever undoes rounding. The routes:

- n-ary OR: directly, over the arguments' maximum (`_BoltzmannMax.reduce`);
- until / release: the monoid state ``(M, S, D)`` = (largest value, ``sum w``, ``sum
  (r - M) w``), rescaled on combination to the larger maximum by ``exp(k (M_i - M))``
  (`_combine`);
- a value at one time (few windows): each window directly over its maximum;
- NumPy signals: the block scheme as a compiled scan (`compiled.boltzmann_windows`),
  suffix states referenced to the running suffix maximum, prefix states to the
  running prefix maximum, the two met at the larger: O(T), three ``exp`` a sample;
- torch (and any other array library): the same states over runs of ``2^j`` samples,
  doubled ``log2 w`` times, each window the runs of the set bits of ``w``
  (`_doubling_windows`): O(T log w), differentiable.

(A block's suffix and the next block's prefix referenced to the block's own maximum,
the earlier route, lost every weight of a window that did not hold that maximum: 1.6e8
for a window of 0 beside 1e12.)

Gradients (torch): the references of windows and n-ary nodes are detached (the mean
does not depend on them), so a window's gradient flows through ``S`` and ``D`` only,
with constant factors in [0, 1] (until's ``_combine`` keeps ``M`` attached: its total
derivative is zero); infinities (the identities of clipped windows at the trace end)
never reach ``exp`` or a division in the backward pass, so every gradient is finite,
and zero where a value does not depend on an input.
Claims (seed paper Table I): weakly smooth, sound, converges, scale-invariant; not
shadow-lifting.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .backend import chunked, is_torch, same_numpy
from .base import Aggregator, AggregatorSemantics
from .kernels.compiled import boltzmann_windows
from .lse import soft_min
from .windows import (
    _DIRECT_MAX_N,
    Monoid,
    State,
    pad_to,
    sliding_max,
    window_view,
)

if TYPE_CHECKING:
    from .backend import Array, Namespace

__all__ = ["Smooth", "boltzmann"]


def _detach(x: Array) -> Array:
    return x.detach() if is_torch(x) else x


def _mean_over(xp: Namespace, X: Array, k: float, axis: int) -> Array:
    """The Boltzmann mean over ``axis`` of ``X``: ``M + sum (r - M) w / sum w`` with
    ``M`` the maximum; +inf if some value is +inf, -inf if every value is -inf (or
    none), and -inf values take no weight."""
    with np.errstate(invalid="ignore"):
        M = _detach(xp.max(X, axis=axis, keepdims=True))
        finite_m = xp.isfinite(M)
        ref = xp.where(finite_m, M, 0.0)
        valid = xp.isfinite(X) & finite_m
        y = xp.where(valid, X - ref, 0.0)  # <= 0
        w = xp.where(valid, xp.exp(k * y), 0.0)
        num = xp.sum(y * w, axis=axis)
        den = xp.sum(w, axis=axis)
        Mv = xp.squeeze(M, axis=axis)
        value = xp.squeeze(ref, axis=axis) + num / xp.where(den > 0, den, 1.0)
    return xp.where(xp.isfinite(Mv), value, Mv)


def _indicator(xp: Namespace, cond: Array, like: Array) -> Array:
    """``cond`` as 1.0 / 0.0 in ``like``'s dtype (torch's ``where`` of two Python
    scalars would give float32)."""
    return xp.where(cond, xp.ones_like(like), xp.zeros_like(like))


def _lift(xp: Namespace, r: Array, k: float) -> State:
    return r, _indicator(xp, r > -math.inf, r), xp.zeros_like(r)


def _combine(xp: Namespace, a: State, b: State, k: float) -> State:
    """``(M, S, D)`` states: largest value, ``sum exp(k (r - M))`` and ``sum (r - M)
    exp(k (r - M))`` (the empty set is ``(-inf, 0, 0)``)."""
    (m1, s1, d1), (m2, s2, d2) = a, b
    M = xp.maximum(m1, m2)

    def part(mi: Array, si: Array, di: Array) -> tuple[Array, Array]:
        # a finite gap to the new maximum; else the weight is 1 (this side holds the
        # maximum, +inf included) or 0 (-inf, or a finite side beside +inf)
        live = xp.isfinite(mi) & xp.isfinite(M) & (mi != M)
        gap = xp.where(live, mi - xp.where(live, M, 0.0), 0.0)
        f = xp.where(live, xp.exp(k * gap), _indicator(xp, mi == M, gap))
        return f * si, f * (di + gap * si)

    sa, da = part(m1, s1, d1)
    sb, db = part(m2, s2, d2)
    return M, sa + sb, da + db


def _finish(xp: Namespace, s: State) -> Array:
    M, S, D = s
    with np.errstate(invalid="ignore"):
        value = xp.where(xp.isfinite(M), M, 0.0) + D / xp.where(S > 0, S, 1.0)
    return xp.where(xp.isfinite(M), value, M)


def _doubling_windows(xp: Namespace, x: Array, k: float, w: int, n: int) -> Array:
    """The Boltzmann mean over each window of ``w`` samples (``n`` windows, clipped at
    the end of ``x``), O(T log w), differentiable: torch's route (NumPy takes the
    compiled scan, `compiled.boltzmann_windows`, the same states in sequence).

    States ``(M, lo, S, D)`` of runs of samples: their largest and smallest finite
    value, ``S = sum exp(k (r - M))`` and ``D = sum (r - M) exp(k (r - M))`` over the
    finite ones, always referenced to the run's own maximum. Runs of ``2^j`` samples
    come from two runs of ``2^(j-1)`` (`_meet`: both moved to the larger maximum by
    the factors ``exp(k (M_i - M)) <= 1``), and each window is the runs of the set
    bits of ``w`` laid end to end: ``floor(log2 w) + popcount(w) - 1`` meets. So
    every weight is relative to a value of the window (its largest has weight 1, ``S
    >= 1``), each term of ``D`` lies in ``[-1/(k e), 0]``, nothing cancels, and ``M +
    D / S`` is within a few ulps of the exact mean whatever lies outside the window.

    Gradients: ``M`` and ``lo`` are detached (the mean does not depend on the
    reference), so the gradient flows through ``S`` and ``D`` only, a backward pass
    of products with constant factors in [0, 1] and gaps >= -1e300; a run without
    finite values (-inf, +inf, NaN, past the end) has weight 0 and, as its ``M``, the
    row's least finite value (no infinity in any state). +inf, NaN and empty windows
    are set afterwards by ``where`` from indicator windows."""
    length = n + w - 1
    raw = pad_to(xp, x, length, -math.inf)
    ref = _detach(raw)
    with np.errstate(invalid="ignore", over="ignore"):
        valid = xp.isfinite(ref)
        lo = xp.where(valid, ref, math.inf)
        base = xp.min(lo, axis=-1, keepdims=True)  # below every run's maximum
        M = xp.where(valid, ref, xp.where(xp.isfinite(base), base, 0.0))
        y = xp.where(valid, raw, 0.0) - xp.where(valid, ref, 0.0)  # 0, with raw's gradient
        S = xp.where(valid, xp.exp(k * y), 0.0)  # 1: the run's maximum
        state = (M, lo, S, y * S)
        acc = None
        off, span = 0, 1
        while span <= w:
            if w & span:
                part = tuple(s[..., off : off + n] for s in state)
                acc = part if acc is None else _meet(xp, acc, part, k)
                off += span
            if 2 * span <= w:  # runs of 2 span samples, from those of span
                state = _meet(xp, tuple(s[..., :-span] for s in state),
                              tuple(s[..., span:] for s in state), k)
            span *= 2
        assert acc is not None
        M, lo, S, D = acc
        some = S > 0
        m = M + D / xp.where(some, S, 1.0)  # <= M: every term of D is <= 0
        m_value = _detach(m)
        low = some & (m_value < lo)
        m = m + xp.where(low, lo - xp.where(low, m_value, 0.0), 0.0)  # rounding: >= lo
        out = xp.where(some, m, -math.inf)
        for bad, fill in ((ref == math.inf, math.inf), (xp.isnan(ref), math.nan)):
            if bool(xp.any(bad)):  # +inf dominates its windows, NaN propagates (over +inf)
                hit = sliding_max(xp, _indicator(xp, bad, ref), w, n) > 0
                out = xp.where(hit, fill, out)
    return out


_GAP_FLOOR = -1e300  # gaps below this weigh exp(k * gap) = 0 anyway; keeps gap * S finite


def _meet(xp: Namespace, a: tuple[Array, ...], b: tuple[Array, ...], k: float) -> tuple[Array, ...]:
    """Two runs' ``(M, lo, S, D)`` states (see `_doubling_windows`) as one, both moved
    to the larger maximum: ``S = fa Sa + fb Sb``, ``D = fa Da + fb Db + fa ga Sa + fb
    gb Sb`` with the gaps ``g = M_i - M <= 0`` and ``f = exp(k g)`` (one side's gap is
    0). Every term is <= 0 in ``D`` and >= 0 in ``S``."""
    (ma, la, sa, da), (mb, lb, sb, db) = a, b
    M = xp.maximum(ma, mb)
    if is_torch(M):
        import torch

        ga, gb = torch.clamp_min(ma - M, _GAP_FLOOR), torch.clamp_min(mb - M, _GAP_FLOOR)
        fa, fb = torch.exp(k * ga), torch.exp(k * gb)
        S = torch.addcmul(fa * sa, fb, sb)
        D = torch.addcmul(torch.addcmul(torch.addcmul(fa * da, fb, db), fa * ga, sa),
                          fb * gb, sb)
        return M, torch.minimum(la, lb), S, D
    ga, gb = xp.clip(ma - M, min=_GAP_FLOOR), xp.clip(mb - M, min=_GAP_FLOOR)
    fa, fb = xp.exp(k * ga), xp.exp(k * gb)
    return (M, xp.minimum(la, lb), fa * sa + fb * sb,
            fa * da + fb * db + fa * ga * sa + fb * gb * sb)


@dataclass(frozen=True)
class _BoltzmannMax(Aggregator):
    k: float = 1.0

    def reduce(self, xp: Namespace, xs: Iterable[Array]) -> Array:
        xs = list(xs)
        if len(xs) == 1:
            return xs[0]
        if same_numpy(xs):  # in cache-sized column chunks
            return chunked(lambda *cols: _mean_over(np, np.stack(cols), self.k, 0), xs)
        return _mean_over(xp, xp.stack(list(xp.broadcast_arrays(*xs)), axis=0), self.k, 0)

    def window(self, xp: Namespace, x: Array, w: int, n: int) -> Array:
        if w <= 1:
            return pad_to(xp, x, n, -math.inf)
        w = min(w, max(x.shape[-1], 1))  # a window clipped at the trace end: no wider
        if n <= _DIRECT_MAX_N:
            return _mean_over(xp, window_view(xp, x, w, n, -math.inf), self.k, -1)
        if isinstance(x, np.ndarray):
            return boltzmann_windows(x, self.k, w, n)
        return _doubling_windows(xp, x, self.k, w, n)


def boltzmann(k: float) -> Aggregator:
    monoid = Monoid((-math.inf, 0.0, 0.0), combine_fn=lambda xp, a, b: _combine(xp, a, b, k))
    return _BoltzmannMax(monoid, lambda xp, r: _lift(xp, r, k), _finish, k=k)


class Smooth(AggregatorSemantics):
    name = "smooth"
    needs_nnf = True

    def __init__(self, k_or: float = 10.0, k_and: float = 10.0) -> None:
        self.k_or, self.k_and = k_or, k_and
        self.max_magnitude = 1e300 / max(k_or, k_and, 1.0)  # k r must stay finite
        self.conj = soft_min(k_and)
        self.disj = boltzmann(k_or)

    def __repr__(self) -> str:
        return f"Smooth(k_or={self.k_or}, k_and={self.k_and})"
