"""The `Environment` protocol: a task's parameters in, a `Trace` out.

Kept as small as Gymnasium's `Env`: a name, the channels it produces, `run` for one
parameter set and `run_batch` for many. Parameters are the task's physical values
(seconds, metres) in the task's order; the task owns names, bounds and the mapping
from an optimiser's unit box. ``seed`` makes noisy environments deterministic.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..trace import Trace

__all__ = ["Environment", "split_params", "sample_counts"]


@runtime_checkable
class Environment(Protocol):
    name: str
    channels: tuple[str, ...]

    def run(self, params: Any, seed: int | None = None) -> Trace:
        """One episode: ``params`` of shape ``P``; a trace with no batch axes."""
        ...

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        """Many episodes: ``params`` of shape ``N x P``; a trace with batch shape ``(N,)``."""
        ...


def split_params(params: Any, n_segments: int = 3) -> tuple[Any, Any]:
    """``d1..dS, x1, y1, ..., xS, yS`` (``... x 3S``) to durations ``... x S`` and
    waypoints ``... x S x 2``."""
    S = n_segments
    if params.shape[-1] != 3 * S:
        raise ValueError(f"expected {3 * S} parameters (d1..d{S}, x1, y1, ..), got "
                         f"{params.shape[-1]}")
    durations = params[..., :S]
    waypoints = params[..., S:]
    if isinstance(waypoints, np.ndarray):
        waypoints = waypoints.reshape(*waypoints.shape[:-1], S, 2)
    else:
        waypoints = waypoints.reshape(*waypoints.shape[:-1], S, 2)
    return durations, waypoints


def sample_counts(duration: float, rate: float, inner_rate: float, inner: str) -> tuple[int, int]:
    """(inner steps per trace sample, trace samples) for an episode of ``duration`` s
    simulated at ``inner_rate`` Hz and traced at ``rate`` Hz."""
    ratio = inner_rate / rate  # the registry's check: a multiple within rounding
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(f"{inner} ({inner_rate}) must be a multiple of rate ({rate})")
    return round(ratio), round(duration * rate) + 1
