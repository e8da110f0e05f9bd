"""Backend helpers: which library an array is from, and NumPy's chunked evaluation.

Everything else in `semantics` is written against the array API standard through
``array_api_compat`` so NumPy and torch share one code path; the NumPy fast routes
of the metrics evaluate their elementwise formulas in cache-sized chunks (`chunked`).
"""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType
from typing import TYPE_CHECKING, TypeAlias

import array_api_compat
import numpy as np

if TYPE_CHECKING:
    import torch

__all__ = ["namespace", "is_torch", "chunked", "same_numpy", "CHUNK", "Array", "Namespace"]

# What the semantics compute on: a NumPy array or a torch tensor (one code path through
# the array API). A string, so that naming it never imports torch.
Array: TypeAlias = "np.ndarray | torch.Tensor"
# An array API namespace (``array_api_compat.numpy`` or ``.torch``): the ``xp`` argument.
Namespace: TypeAlias = ModuleType


def namespace(*arrays: Array) -> Namespace:
    return array_api_compat.array_namespace(*arrays)


def is_torch(x: object) -> bool:
    return array_api_compat.is_torch_array(x)


CHUNK = 1 << 15  # columns per chunk of `chunked`: a few arrays of it stay in cache


def same_numpy(arrays: list[Array]) -> bool:
    """Whether `chunked` can take these: NumPy arrays, all of one shape."""
    return all(isinstance(a, np.ndarray) for a in arrays) and len({a.shape for a in arrays}) == 1


def chunked(fn: Callable[..., np.ndarray | tuple[np.ndarray, ...]], arrays: list[np.ndarray],
            outs: int = 1) -> np.ndarray | list[np.ndarray]:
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
