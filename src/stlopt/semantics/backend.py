"""Backend helpers: which library an array is from, and NumPy's chunked evaluation.

Everything else in `semantics` is written against the array API standard through
``array_api_compat`` so NumPy and torch share one code path; the NumPy fast routes
of the metrics evaluate their elementwise formulas in cache-sized chunks (`chunked`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import array_api_compat
import numpy as np

__all__ = ["namespace", "is_torch", "chunked", "same_numpy", "CHUNK"]


def namespace(*arrays: Any) -> Any:
    return array_api_compat.array_namespace(*arrays)


def is_torch(x: Any) -> bool:
    return array_api_compat.is_torch_array(x)


CHUNK = 1 << 15  # columns per chunk of `chunked`: a few arrays of it stay in cache


def same_numpy(arrays: list[Any]) -> bool:
    """Whether `chunked` can take these: NumPy arrays, all of one shape."""
    return all(isinstance(a, np.ndarray) for a in arrays) and len({a.shape for a in arrays}) == 1


def chunked(fn: Callable[..., Any], arrays: list[np.ndarray], outs: int = 1) -> Any:
    """``fn`` (elementwise over its 1-D NumPy arguments, ``outs`` results) applied chunk
    by chunk of columns of same-shaped arrays: the many small passes of a metric's
    formula then run in cache instead of streaming T-sized temporaries through memory
    (at T = 1e6, 8 MB each)."""
    shape = arrays[0].shape
    flat = [a.reshape(-1) for a in arrays]
    size = flat[0].shape[0]
    results = [np.empty(size) for _ in range(outs)]
    for c in range(0, size, CHUNK):
        got = fn(*(f[c : c + CHUNK] for f in flat))
        for r, g in zip(results, got if outs > 1 else (got,), strict=True):
            r[c : c + CHUNK] = g
    shaped = [r.reshape(shape) for r in results]
    return shaped if outs > 1 else shaped[0]
