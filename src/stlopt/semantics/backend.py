"""The few array operations the array API standard lacks, per backend.

Everything else in `semantics` is written against the standard through
``array_api_compat`` so NumPy and torch share one code path; cumulative max/min
(the heart of the O(T) sliding-window kernels) is not in the standard, so it lives
here, the one place that knows about concrete libraries.
"""

from __future__ import annotations

from typing import Any

import array_api_compat
import numpy as np

__all__ = ["namespace", "cummax", "cummin", "is_torch"]


def namespace(*arrays: Any) -> Any:
    return array_api_compat.array_namespace(*arrays)


def is_torch(x: Any) -> bool:
    return array_api_compat.is_torch_array(x)


def cummax(x: Any) -> Any:
    """Running maximum along the last axis."""
    if is_torch(x):
        import torch

        return torch.cummax(x, dim=-1).values
    return np.maximum.accumulate(x, axis=-1)


def cummin(x: Any) -> Any:
    """Running minimum along the last axis."""
    if is_torch(x):
        import torch

        return torch.cummin(x, dim=-1).values
    return np.minimum.accumulate(x, axis=-1)
