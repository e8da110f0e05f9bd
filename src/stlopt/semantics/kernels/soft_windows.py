"""Soft windows on NumPy: log-sum-exp and Boltzmann-mean windows by running sums in
blocks (LSE's and smooth's fast route).

Inside a block shifted by its largest value every weight ``exp(k (x - top))`` lies in
(exp(-300), 1] when the block spans at most 300/k, so plain cumulative sums serve
each window, with one rescaling per pair of blocks; elsewhere (a wider span, +inf or
NaN) the caller takes its exact route. Checked against each metric's plain
definition by the metric tests (both sides of the hand-over).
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


def exp_weighted_windows(x: np.ndarray, k: float, w: int, n: int, *, mean: bool
                         ) -> np.ndarray | None:
    """Over each window of ``w`` samples (``n`` windows): ``L = log sum exp(k x)``, or
    with ``mean`` the Boltzmann mean ``m = sum x exp(k x) / sum exp(k x)`` (-inf for
    an empty window). None when some block of ``w`` samples spans
    more than `_MAX_BLOCK_SPAN` / k, or holds +inf or NaN: the caller then takes its
    exact route (LSE's logaddexp scan, smooth's log-domain blocks).

    Inside a block shifted by its largest value, the weights ``exp(k (x - top))`` lie
    in (exp(-300), 1]: plain running sums (cumulative sums, in cache-sized groups of
    blocks), and one rescaling per pair of blocks, give every window, about a third of
    the logaddexp scan's work. The mean sums ``(x - top) exp(k (x - top))``, never
    ``x exp(...)`` (see `_block_windows`): its error is a few ulps of the value
    whatever constant the values sit at. NumPy only (autograd takes the other routes)."""
    blocks, length = _blocks(n, w)
    m = min(x.shape[-1], length)
    X = np.full((*x.shape[:-1], length), -math.inf)
    X[..., :m] = x[..., :m]
    if not np.isfinite(x).all() and (np.isnan(x).any() or np.isposinf(x).any()):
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
    out = np.empty(X.shape)
    group = max(1, _GROUP // w)  # blocks per chunk: its temporaries stay in cache
    for j0 in range(0, blocks, group):
        j1 = min(blocks, j0 + group)
        out[..., j0:j1, :] = _block_windows(X[..., j0 : j1 + 1, :], shift[..., j0 : j1 + 1], k,
                                            fa[..., j0:j1], fb[..., j0:j1], both[..., j0:j1],
                                            j1 - j0, has_neginf, mean)
    return out.reshape(*x.shape[:-1], length)[..., :n]


_GROUP = 1 << 15  # samples per chunk of `_block_windows`


def _block_windows(X: np.ndarray, shift: np.ndarray, k: float, fa: np.ndarray, fb: np.ndarray,
                   both: np.ndarray, g: int, has_neginf: bool, mean: bool) -> np.ndarray:
    """Log-sum-exps (or, with ``mean``, Boltzmann means) of the windows that start in
    blocks ``0 .. g-1`` of ``X`` (``... x g(+1) x w``: the block after them too, unless
    they end the signal; ``fa``, ``fb`` for each block that has its successor). Window
    ``j w + p`` (p >= 1) is block j from p, then block j+1 up to p-1, rescaled by
    ``fa`` and ``fb`` to the larger of the two blocks' shifts; window ``j w`` is
    block j.

    The mean is ``ref + sum (x - ref) E / sum E`` with ``ref`` the window's shift (its
    block's, or the larger of its two blocks'): each term ``(x - shift) E`` lies in
    [-1/(k e), 0], and moving a block's sums to the other reference adds ``(shift -
    ref) fa`` times its weight sum, of the same sign and bound. So no sum holds an
    offset-sized term that cancels (``sum x E / sum E`` at x near -1e30 would)."""
    Y = X - shift[..., None]  # <= 0; -inf for -inf
    Y *= k  # k (x - shift)
    E = np.exp(Y)  # in (exp(-300), 1]; 0 for -inf
    nxt = X.shape[-2] - 1  # blocks with a successor in X (g, or g - 1 at the end)
    a, b = fa[..., :nxt, None], fb[..., :nxt, None]

    def parts(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        suffix = np.cumsum(Z[..., :g, ::-1], axis=-1)[..., ::-1]  # block j from p
        prefix = np.cumsum(Z[..., 1:, :-1], axis=-1)  # block j+1 up to p-1, for p >= 1
        return suffix, prefix

    if not mean:
        den, pE = parts(E)
        den[..., :nxt, 1:] *= a
        pE *= b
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
    with np.errstate(invalid="ignore"):
        R = np.multiply(Y, E, out=Y)  # k (x - shift) E, each in [-1/e, 0]
    if has_neginf:
        R[E == 0] = 0.0  # -inf * 0
    sE, pE = parts(E)
    num, pR = parts(R)  # k times the sums
    body = (..., slice(0, nxt), slice(1, None))  # windows over two blocks
    num[body] *= a
    tmp = sE[body] * ((k * (shift[..., :nxt, None] - both[..., :nxt, None])) * a)  # <= 0
    num[body] += tmp
    pR *= b
    num[body] += pR
    np.multiply(pE, (k * (shift[..., 1 : nxt + 1, None] - both[..., :nxt, None])) * b,
                out=tmp)
    num[body] += tmp
    den = sE
    den[body] *= a
    pE *= b
    den[body] += pE
    if nxt < g:
        num[..., nxt:, 1:] = 0.0  # the last block's later windows start past n
        den[..., nxt:, 1:] = 0.0
    empty = den == 0  # no weight: every value -inf, or past the end
    den *= k
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.divide(num, den, out=num)
    m[..., :, 0] += shift[..., :g]
    m[body] += both[..., :nxt, None]
    m[empty] = -math.inf
    return m


# ------------------------------------------------------------ monoid states
