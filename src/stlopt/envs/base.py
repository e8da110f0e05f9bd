"""The `Environment` protocol: a task's parameters in, a `Trace` out.

Kept as small as Gymnasium's `Env`: a name, the channels it produces, `run` for one
parameter set and `run_batch` for many. Parameters are the task's physical values
(seconds, metres) in the task's order; the task owns names, bounds and the mapping
from an optimiser's unit box. ``seed`` makes noisy environments deterministic.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from ..trace import Trace

__all__ = ["Environment", "split_params", "sample_counts", "plan_arrays"]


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
    return durations, waypoints.reshape(*waypoints.shape[:-1], S, 2)


def plan_arrays(inputs: Any, axes: tuple[str, ...], batched: bool) -> tuple[Any, Any]:
    """(durations ``... x S``, waypoints ``... x S x D``) of a `WaypointPlan`, or of a
    bare parameter array in the paper's layout (``d1..dS, x1, y1, ..``), kept for
    callers that ran environments before parameterisations existed. The plan's axes
    must be a prefix of the environment's (``x, y`` on the Panda: z is its height)."""
    from ..tasks.parameterization import WaypointPlan

    if isinstance(inputs, WaypointPlan):
        if tuple(inputs.axes) != tuple(axes[: len(inputs.axes)]) or len(inputs.axes) < 2:
            raise ValueError(f"waypoints along {', '.join(inputs.axes)}: this environment "
                             f"follows {', '.join(axes[:2])}"
                             + (f" (optionally {', '.join(axes[2:])})" if axes[2:] else ""))
        durations, points = inputs.durations, inputs.points
        ndim = points.ndim - 2
    else:
        if inputs.shape[-1] % 3:
            raise ValueError(f"expected d1..dS, x1, y1, .. (3 per segment), got "
                             f"{inputs.shape[-1]} parameters")
        durations, points = split_params(inputs, inputs.shape[-1] // 3)
        ndim = inputs.ndim - 1
    if ndim != (1 if batched else 0):
        what = "a batch (N plans / N x P parameters)" if batched else "one plan"
        raise ValueError(f"expected {what}, got batch shape {tuple(points.shape[:ndim])}")
    return durations, points


def sample_counts(duration: float, rate: float, inner_rate: float, inner: str) -> tuple[int, int]:
    """(inner steps per trace sample, trace samples) for an episode of ``duration`` s
    simulated at ``inner_rate`` Hz and traced at ``rate`` Hz."""
    ratio = inner_rate / rate  # the registry's check: a multiple within rounding
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(f"{inner} ({inner_rate}) must be a multiple of rate ({rate})")
    return round(ratio), round(duration * rate) + 1
