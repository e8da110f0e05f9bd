"""Sliding-window kernels over the last (time) axis.

``sliding_max(xp, x, w, n)[..., i] = max(x[..., i : i + w])`` for ``i < n``, where
positions past the end of ``x`` hold the identity (-inf): that is how the robustness
*signal* clips windows at the trace end (metrics.md section 1).

Both kernels use the van Herk / Gil-Werman scheme, three passes over the data
whatever ``w`` is: cut the padded signal into blocks of ``w``, take running maxima
forward (prefix) and backward (suffix) inside each block, and every window is the
max of one block's suffix and the next block's prefix. On NumPy with moderate ``w``
the running maxima are taken across blocks, one vectorised ufunc call per position
in the block (``w`` calls over ``T / w`` elements each), which is about twice as
fast as ``ufunc.accumulate`` along short rows; wide windows and torch use the
cumulative max along the block.
"""

from __future__ import annotations

import math
from typing import Any

import array_api_compat
import numpy as np

from .backend import cummax, cummin

__all__ = ["sliding_max", "sliding_min", "pad_to"]

# Across-blocks costs ~3w ufunc calls of T/w elements: worth it only when both the
# call count is bounded and each call has enough elements to amortise its overhead.
_ACROSS_BLOCKS_MAX_W = 1024
_ACROSS_BLOCKS_MIN_B = 64


def pad_to(xp: Any, x: Any, length: int, fill: float) -> Any:
    """``x`` cut or padded with ``fill`` along the last axis to exactly ``length``."""
    m = x.shape[-1]
    if m >= length:
        return x[..., :length]
    device = array_api_compat.device(x)
    pad = xp.full((*x.shape[:-1], length - m), fill, dtype=x.dtype, device=device)
    return xp.concat([x, pad], axis=-1)


def _blocks(n: int, w: int) -> tuple[int, int]:
    blocks = math.ceil((n + w - 1) / w)
    return blocks, blocks * w


def _numpy_across_blocks(x: np.ndarray, w: int, n: int, fill: float, uf: np.ufunc) -> np.ndarray:
    batch = x.shape[:-1]
    b, length = _blocks(n, w)
    m = min(x.shape[-1], length)
    # The result buffer first holds the padded input (one fresh T-sized array fewer:
    # at T = 1e6 zeroing new pages costs as much as the arithmetic). Column p of the
    # input is read before the output overwrites it.
    out = np.empty((*batch, length), dtype=x.dtype)
    out[..., :m] = x[..., :m]
    out[..., m:] = fill
    X = out.reshape(*batch, b, w)  # X[..., j, p] = x[j * w + p], then the result
    suffix = np.empty((*batch, w, b), dtype=x.dtype)  # suffix[..., p, j]
    suffix[..., w - 1, :] = X[..., :, w - 1]
    for p in range(w - 2, -1, -1):
        uf(suffix[..., p + 1, :], X[..., :, p], out=suffix[..., p, :])
    # window j*w+p (p >= 1): suffix of block j from p, prefix of block j+1 up to p-1.
    # The prefix is carried as one running row; the last block's p >= 1 windows start
    # at or past n and are never read.
    run = X[..., 1:, 0].copy()
    nxt = np.empty_like(run)
    X[..., :, 0] = suffix[..., 0, :]  # a window that starts a block is that block
    for p in range(1, w):
        uf(run, X[..., 1:, p], out=nxt)
        uf(suffix[..., p, : b - 1], run, out=X[..., : b - 1, p])
        run, nxt = nxt, run
    return out.reshape(*batch, length)[..., :n]


def _along_blocks(xp: Any, x: Any, w: int, n: int, fill: float, cum: Any, pick: Any) -> Any:
    b, length = _blocks(n, w)
    padded = pad_to(xp, x, length, fill)
    shaped = (*padded.shape[:-1], b, w)
    prefix = xp.reshape(cum(xp.reshape(padded, shaped)), padded.shape)
    # suffix maxima: running maxima of the reversed signal, reversed back
    rev = xp.flip(padded, axis=-1)
    suffix = xp.flip(xp.reshape(cum(xp.reshape(rev, shaped)), padded.shape), axis=-1)
    return pick(suffix[..., :n], prefix[..., w - 1 : w - 1 + n])


def _sliding(xp: Any, x: Any, w: int, n: int, fill: float, cum: Any, pick: Any,
             uf: np.ufunc) -> Any:
    if w <= 1:
        return pad_to(xp, x, n, fill)
    if isinstance(x, np.ndarray) and w <= _ACROSS_BLOCKS_MAX_W and n >= _ACROSS_BLOCKS_MIN_B * w:
        return _numpy_across_blocks(x, w, n, fill, uf)
    return _along_blocks(xp, x, w, n, fill, cum, pick)


def sliding_max(xp: Any, x: Any, w: int, n: int) -> Any:
    """Max over each window of ``w`` samples, ``n`` windows, -inf past the end."""
    return _sliding(xp, x, w, n, -math.inf, cummax, xp.maximum, np.maximum)


def sliding_min(xp: Any, x: Any, w: int, n: int) -> Any:
    """Min over each window of ``w`` samples, ``n`` windows, +inf past the end."""
    return _sliding(xp, x, w, n, math.inf, cummin, xp.minimum, np.minimum)
