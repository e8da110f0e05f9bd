"""Soft windows on NumPy: log-sum-exp windows by running sums in blocks (LSE's fast
route).

Inside a block shifted by its largest value every weight ``exp(k (x - top))`` lies in
(exp(-300), 1] when the block spans at most 300/k, so plain cumulative sums serve
each window, with one rescaling per pair of blocks; elsewhere (a wider span, +inf or
NaN) the caller takes its exact route. Checked against the metric's plain definition
by the metric tests (both sides of the hand-over).

Smooth's Boltzmann-mean windows are not here: a mean referenced to a block's largest
value loses the window when that value lies outside it (a log-sum-exp only needs the
window's total weight, which the span bound keeps above exp(-300) of the reference;
a mean needs every weight of its own samples). They take `compiled.boltzmann_windows`
(NumPy) and `smooth._doubling_windows` (torch), each state referenced to its own
samples' maximum.
"""

from __future__ import annotations

import math

import numpy as np

from ..windows import _blocks

__all__ = ["exp_weighted_windows"]

# Largest k * (block max - block min) for `exp_weighted_windows`: every weight is then
# >= exp(-300) relative to its block's largest, and any part that underflows in the
# rescaling is below exp(-400) of the window's total.
_MAX_BLOCK_SPAN = 300.0


def exp_weighted_windows(x: np.ndarray, k: float, w: int, n: int, *, mean: bool = False
                         ) -> np.ndarray | None:
    """Over each window of ``w`` samples (``n`` windows): ``L = log sum exp(k x)``
    (-inf for an empty window). None when some block of ``w`` samples spans more than
    `_MAX_BLOCK_SPAN` / k, or holds +inf or NaN: the caller then takes its exact route
    (LSE's logaddexp scan). ``mean`` (the Boltzmann mean) is no longer served here:
    see the module docstring.

    Inside a block shifted by its largest value, the weights ``exp(k (x - top))`` lie
    in (exp(-300), 1]: plain running sums (cumulative sums, in cache-sized groups of
    blocks), and one rescaling per pair of blocks, give every window, about a third of
    the logaddexp scan's work. A window holds a sample of weight >= exp(-300) relative
    to its reference (the larger shift of its two blocks, whose largest value it
    holds or whose block's values all lie within 300/k of it), so its total never
    underflows and ``L`` is within a few ulps. NumPy only (autograd takes the other
    routes)."""
    if mean:
        raise ValueError("Boltzmann-mean windows: use compiled.boltzmann_windows")
    blocks, length = _blocks(n, w)
    m = min(x.shape[-1], length)
    X = np.full((*x.shape[:-1], length), -math.inf)
    X[..., :m] = x[..., :m]
    if not np.isfinite(x).all() and (np.isnan(x).any() or np.isposinf(x).any()):
        return None
    X = X.reshape(*x.shape[:-1], blocks, w)
    top = X.max(axis=-1)
    low = X.min(axis=-1)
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
    out = np.empty(X.shape)
    group = max(1, _GROUP // w)  # blocks per chunk: its temporaries stay in cache
    for j0 in range(0, blocks, group):
        j1 = min(blocks, j0 + group)
        out[..., j0:j1, :] = _block_windows(X[..., j0 : j1 + 1, :], shift[..., j0 : j1 + 1], k,
                                            fa[..., j0:j1], fb[..., j0:j1], both[..., j0:j1],
                                            j1 - j0)
    return out.reshape(*x.shape[:-1], length)[..., :n]


_GROUP = 1 << 15  # samples per chunk of `_block_windows`


def _block_windows(X: np.ndarray, shift: np.ndarray, k: float, fa: np.ndarray, fb: np.ndarray,
                   both: np.ndarray, g: int) -> np.ndarray:
    """Log-sum-exps of the windows that start in blocks ``0 .. g-1`` of ``X`` (``... x
    g(+1) x w``: the block after them too, unless they end the signal; ``fa``, ``fb``
    for each block that has its successor). Window ``j w + p`` (p >= 1) is block j
    from p, then block j+1 up to p-1, rescaled by ``fa`` and ``fb`` to the larger of
    the two blocks' shifts; window ``j w`` is block j."""
    Y = X - shift[..., None]  # <= 0; -inf for -inf
    Y *= k  # k (x - shift)
    E = np.exp(Y, out=Y)  # in (exp(-300), 1]; 0 for -inf
    nxt = X.shape[-2] - 1  # blocks with a successor in X (g, or g - 1 at the end)
    den = np.cumsum(E[..., :g, ::-1], axis=-1)[..., ::-1]  # block j from p
    pE = np.cumsum(E[..., 1:, :-1], axis=-1)  # block j+1 up to p-1, for p >= 1
    den[..., :nxt, 1:] *= fa[..., :nxt, None]
    pE *= fb[..., :nxt, None]
    den[..., :nxt, 1:] += pE
    if nxt < g:
        den[..., nxt:, 1:] = 0.0  # the last block's later windows start past n
    empty = den == 0  # no weight: every value -inf, or past the end
    ref = np.broadcast_to(shift[..., :g, None], den.shape).copy()  # den's unit: exp(k ref)
    ref[..., :nxt, 1:] = both[..., :nxt, None]
    with np.errstate(divide="ignore"):
        L = np.log(den)
    L += k * ref
    L[empty] = -math.inf
    return L
