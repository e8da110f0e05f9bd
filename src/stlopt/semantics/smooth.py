"""Smooth robustness (Gilpin, Kurtz & Lin 2020): Boltzmann mean for OR, LSE for AND.

``OR(r) = sum r_i exp(k1 r_i) / sum exp(k1 r_i)`` (a weighted mean, <= max),
``AND(r) = -(1/k2) log sum exp(-k2 r_i)`` (<= min) (metrics.md section 5). Both
under-approximate, so the value is sound only when negations sit on predicates: the
evaluator works on the negation normal form (``needs_nnf``).

The Boltzmann mean is carried as a monoid state ``(L, m)`` = (log of the total
weight ``k1 r``, weighted mean), combined by ``L = logaddexp(L1, L2)`` and the convex
combination of the means: stable for any |k1 r|, exact for the n-ary mean, and
associative, so windows take the O(T) block scheme. On NumPy, windows take a faster
route where the signal allows it (`_windows_numpy`): in blocks of w samples whose
values span at most 300 / k1, the weights ``exp(k1 (r - block max))`` neither
overflow nor underflow, so plain running sums inside each block (four cumulative
sums) and one rescaling per pair of blocks give every window's mean; elsewhere the
(L, m) monoid.
Claims (seed paper Table I): weakly smooth, sound, converges, scale-invariant; not
shadow-lifting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import Aggregator, AggregatorSemantics
from .lse import soft_min
from .windows import _DIRECT_MAX_N, LOGADDEXP, Monoid, State, _blocks, logsumexp

__all__ = ["Smooth", "boltzmann"]


def _weighted(xp: Any, m: Any, w: Any) -> Any:
    # a zero weight contributes nothing, even for an infinite mean (inf * 0 is nan)
    return xp.where(w == 0, 0.0, m * w)


def _combine(xp: Any, a: State, b: State) -> State:
    (l1, m1), (l2, m2) = a, b
    with np.errstate(invalid="ignore"):
        L = LOGADDEXP.combine(xp, l1, l2)
        w1 = xp.exp(l1 - L)
        w2 = xp.exp(l2 - L)
        m = _weighted(xp, m1, w1) + _weighted(xp, m2, w2)
    # L = +inf: some member is +inf and dominates; L = -inf: every member is -inf (or none)
    m = xp.where(math.inf == L, math.inf, xp.where(-math.inf == L, -math.inf, m))
    return L, m


def _reduce(xp: Any, s: State) -> State:
    Ls, ms = s
    L = logsumexp(xp, Ls)
    with np.errstate(invalid="ignore"):
        w = xp.exp(Ls - L[..., None])
        m = xp.sum(_weighted(xp, ms, w), axis=-1)
    m = xp.where(math.inf == L, math.inf, xp.where(-math.inf == L, -math.inf, m))
    return L, m


_BOLTZMANN = Monoid((-math.inf, -math.inf), combine_fn=_combine, reduce_fn=_reduce)


# Largest k * (block max - block min) for `_windows_numpy`: every weight is then
# >= exp(-300) relative to its block's largest, and any part that underflows in the
# rescaling is below exp(-400) of the window's total.
_MAX_BLOCK_SPAN = 300.0


def _windows_numpy(x: np.ndarray, k: float, w: int, n: int) -> np.ndarray | None:
    """The Boltzmann mean over each window of ``w`` samples (``n`` windows, -inf
    past the end), or None when some block spans more than `_MAX_BLOCK_SPAN` / k
    (or holds +inf / NaN): the caller then takes the monoid."""
    blocks, length = _blocks(n, w)
    m = min(x.shape[-1], length)
    X = np.full((*x.shape[:-1], length), -math.inf)
    X[..., :m] = x[..., :m]
    if np.isnan(X).any() or np.isposinf(X).any():
        return None
    X = X.reshape(*x.shape[:-1], blocks, w)
    top = X.max(axis=-1)
    low = X.min(axis=-1)
    has_neginf = bool(np.isneginf(low).any())
    partial = np.isneginf(low) & np.isfinite(top)  # -inf (zero weight) among finite values
    if partial.any():
        low[partial] = np.where(np.isneginf(X[partial]), math.inf, X[partial]).min(axis=-1)
    finite = np.isfinite(top)
    if np.any(k * (top[finite] - low[finite]) > _MAX_BLOCK_SPAN):
        return None
    shift = np.where(finite, top, 0.0)
    # (a block of -inf only has no weight whatever its shift: it takes no part)
    both = np.maximum(top[..., :-1], top[..., 1:])
    both[~np.isfinite(both)] = 0.0
    fa = np.exp(k * (top[..., :-1] - both))
    fb = np.exp(k * (top[..., 1:] - both))
    mean = np.empty(X.shape)
    group = max(1, _GROUP // w)  # blocks per chunk: its temporaries stay in cache
    for j0 in range(0, blocks, group):
        j1 = min(blocks, j0 + group)
        mean[..., j0:j1, :] = _block_means(X[..., j0 : j1 + 1, :], shift[..., j0 : j1 + 1], k,
                                           fa[..., j0:j1], fb[..., j0:j1], j1 - j0, has_neginf)
    return mean.reshape(*x.shape[:-1], length)[..., :n]


_GROUP = 1 << 15  # samples per chunk of `_block_means`


def _block_means(X: np.ndarray, shift: np.ndarray, k: float, fa: np.ndarray, fb: np.ndarray,
                 g: int, has_neginf: bool) -> np.ndarray:
    """Means of the windows that start in blocks ``0 .. g-1`` of ``X`` (``... x g(+1)
    x w``: the block after them too, unless they end the signal; ``fa``, ``fb`` for
    each block that has its successor). Window ``j w + p``
    (p >= 1) is block j from p, then block j+1 up to p-1, rescaled by ``fa`` and
    ``fb`` to the larger of the two blocks' shifts; window ``j w`` is block j."""
    E = X - shift[..., None]
    E *= k
    np.exp(E, out=E)  # in (exp(-300), 1]; 0 for -inf
    with np.errstate(invalid="ignore"):
        R = X * E
    if has_neginf:
        R[E == 0] = 0.0  # -inf * 0
    suffix_e = np.cumsum(E[..., :g, ::-1], axis=-1)[..., ::-1]
    suffix_r = np.cumsum(R[..., :g, ::-1], axis=-1)[..., ::-1]
    num, den = suffix_r.copy(), suffix_e.copy()
    nxt = X.shape[-2] - 1  # blocks with a successor in X (g, or g - 1 at the end)
    prefix_e = np.cumsum(E[..., 1:, :-1], axis=-1)  # block j+1 up to p-1, for p >= 1
    prefix_r = np.cumsum(R[..., 1:, :-1], axis=-1)
    a, b = fa[..., :nxt, None], fb[..., :nxt, None]
    num[..., :nxt, 1:] = a * suffix_r[..., :nxt, 1:] + b * prefix_r
    den[..., :nxt, 1:] = a * suffix_e[..., :nxt, 1:] + b * prefix_e
    if nxt < g:
        den[..., nxt:, 1:] = 0.0  # the last block's later windows start past n: unread
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = num / den
    mean[den == 0] = -math.inf  # no weight: every value -inf, or past the end
    return mean


@dataclass(frozen=True)
class _BoltzmannMax(Aggregator):
    k: float = 1.0

    def window(self, xp: Any, x: Any, w: int, n: int) -> Any:
        if isinstance(x, np.ndarray) and w > 1 and n > _DIRECT_MAX_N:
            fast = _windows_numpy(x, self.k, w, n)
            if fast is not None:
                return fast
        return super().window(xp, x, w, n)


def boltzmann(k: float) -> Aggregator:
    return _BoltzmannMax(_BOLTZMANN, lambda xp, r: (k * r, r), lambda xp, s: s[1], k=k)


class Smooth(AggregatorSemantics):
    name = "smooth"
    needs_nnf = True

    def __init__(self, k1: float = 10.0, k2: float = 10.0) -> None:
        self.k1, self.k2 = k1, k2
        self.conj = soft_min(k2)
        self.disj = boltzmann(k1)

    def __repr__(self) -> str:
        return f"Smooth(k1={self.k1}, k2={self.k2})"
