"""Sliding-window kernels over the last (time) axis.

``sliding_max(xp, x, w, n)[..., i] = max(x[..., i : i + w])`` for ``i < n``, where
positions past the end of ``x`` hold the identity (-inf): that is how the robustness
*signal* clips windows at the trace end (metrics.md section 1).

The van Herk / Gil-Werman scheme costs three passes over the data whatever ``w`` is:
cut the padded signal into blocks of ``w``, take running maxima forward and backward
inside each block, and every window is the max of one suffix and one prefix.
"""

from __future__ import annotations

import math
from typing import Any

import array_api_compat

from .backend import cummax, cummin

__all__ = ["sliding_max", "sliding_min", "pad_to"]


def pad_to(xp: Any, x: Any, length: int, fill: float) -> Any:
    """``x`` cut or padded with ``fill`` along the last axis to exactly ``length``."""
    m = x.shape[-1]
    if m >= length:
        return x[..., :length]
    device = array_api_compat.device(x)
    pad = xp.full((*x.shape[:-1], length - m), fill, dtype=x.dtype, device=device)
    return xp.concat([x, pad], axis=-1)


def _sliding(xp: Any, x: Any, w: int, n: int, fill: float, cum: Any, pick: Any) -> Any:
    if w <= 1:
        return pad_to(xp, x, n, fill)
    blocks = math.ceil((n + w - 1) / w)
    length = blocks * w
    padded = pad_to(xp, x, length, fill)
    shaped = xp.reshape(padded, (*padded.shape[:-1], blocks, w))
    prefix = xp.reshape(cum(shaped), padded.shape)
    suffix = xp.reshape(xp.flip(cum(xp.flip(shaped, axis=-1)), axis=-1), padded.shape)
    return pick(suffix[..., :n], prefix[..., w - 1 : w - 1 + n])


def sliding_max(xp: Any, x: Any, w: int, n: int) -> Any:
    """Max over each window of ``w`` samples, ``n`` windows, -inf past the end."""
    return _sliding(xp, x, w, n, -math.inf, cummax, xp.maximum)


def sliding_min(xp: Any, x: Any, w: int, n: int) -> Any:
    """Min over each window of ``w`` samples, ``n`` windows, +inf past the end."""
    return _sliding(xp, x, w, n, math.inf, cummin, xp.minimum)
