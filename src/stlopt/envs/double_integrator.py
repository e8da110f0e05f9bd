"""stlpy's 2-D double integrator: one acceleration input per axis per time step.

``p[k+1] = p[k] + v[k]``, ``v[k+1] = v[k] + u[k]`` (stlpy's ``DoubleIntegrator(2)``: unit
time step, ``A = [[I, I], [0, I]]``, ``B = [0; I]``), starting at rest at ``start``; the
trace is stlpy's output ``y = (x, y, vx, vy, ux, uy)`` at the steps ``0..steps`` (one second
apart), so stlpy's scenario specifications read it unchanged. A rollout is two cumulative
sums, on NumPy or torch (batched, differentiable).

Two inputs. `DoubleIntegratorEnv` takes the controls themselves: ``ux0, uy0, .., ux<T>,
uy<T>``, bounded by the task (the gradient optimiser's problem, and stlpy's solvers').
`DoubleIntegratorWaypointsEnv` takes a waypoint plan and tracks its minimum-jerk reference
with a saturated PD law (``|u| <= u_max`` per axis): a few parameters for the black-box
optimisers, on the same dynamics and bounds.
"""

from __future__ import annotations

from typing import Any

import array_api_compat
import numpy as np

from ..trace import Trace
from .base import plan_arrays
from .profile import waypoint_profile

__all__ = ["DoubleIntegratorEnv", "DoubleIntegratorWaypointsEnv", "control_names",
           "exclusive_cumsum", "batch_of_one", "unbatch"]

CHANNELS = ("x", "y", "vx", "vy", "ux", "uy")
# the tracking law's gains: closed-loop poles of the error at z = 0.5 (double), settling in
# a few steps without overshoot at the unit step
KP, KD = 0.25, 1.0


def control_names(steps: int, inputs: tuple[str, ...] = ("ux", "uy")) -> tuple[str, ...]:
    """The parameter names of one control per input per step, ``ux0, uy0, ux1, ..``."""
    return tuple(f"{u}{k}" for k in range(steps + 1) for u in inputs)


def batch_of_one(params: Any) -> Any:
    """One parameter vector or `WaypointPlan` as a batch of one."""
    from ..tasks.parameterization import WaypointPlan

    if isinstance(params, WaypointPlan):
        return WaypointPlan(params.durations[None], params.points[None], params.axes)
    return params[None]


def unbatch(tr: Trace) -> Trace:
    """The only entry of a batch of one trace."""
    return Trace.from_arrays(dt=tr.dt, bounds=tr.bounds,
                             **{k: v[0] for k, v in tr.channels.items()})


def exclusive_cumsum(x: Any) -> Any:
    """``out[..., k] = sum(x[..., :k])`` (zero first): what a state has gathered by step k."""
    if array_api_compat.is_torch_array(x):
        import torch

        c = torch.cumsum(x, dim=-1)
        return torch.cat([torch.zeros_like(c[..., :1]), c[..., :-1]], dim=-1)
    c = np.cumsum(x, axis=-1)
    return np.concatenate([np.zeros_like(c[..., :1]), c[..., :-1]], axis=-1)


class DoubleIntegratorEnv:
    """stlpy's double integrator under one bounded acceleration per axis per step."""

    name = "double-integrator"
    channels = CHANNELS

    def __init__(self, *, start: tuple[float, float] = (0.0, 0.0), steps: float = 10,
                 bounds: dict[str, tuple[float, float]] | None = None) -> None:
        self.start = tuple(float(c) for c in start)
        self.steps = int(steps)
        self.bounds = dict(bounds or {})

    def __repr__(self) -> str:
        return f"{type(self).__name__}(start={self.start}, steps={self.steps})"

    def run(self, params: Any, seed: int | None = None) -> Trace:
        """One episode: a batch of one, unbatched (one code path for both)."""
        return unbatch(self.run_batch(batch_of_one(params), seed))

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        """``N x 2(T+1)`` controls (``ux0, uy0, ux1, ..``) to a batch of traces."""
        n = 2 * (self.steps + 1)
        if params.ndim != 2 or params.shape[-1] != n:
            raise ValueError(f"expected N x {n} controls (ux0, uy0, .. ux{self.steps}, "
                             f"uy{self.steps}), got shape {tuple(params.shape)}")
        u = params.reshape(params.shape[0], self.steps + 1, 2)
        return self.rollout(u[..., 0], u[..., 1])

    def rollout(self, ux: Any, uy: Any) -> Trace:
        """Accelerations ``N x (T+1)`` per axis to the trace of stlpy's output ``y``."""
        out: dict[str, Any] = {}
        for axis, u, p0 in (("x", ux, self.start[0]), ("y", uy, self.start[1])):
            v = exclusive_cumsum(u)
            out[axis] = p0 + exclusive_cumsum(v)
            out[f"v{axis}"] = v
            out[f"u{axis}"] = u
        return Trace.from_arrays(dt=1.0, bounds=self.bounds,
                                 **{k: out[k] for k in CHANNELS})


class DoubleIntegratorWaypointsEnv(DoubleIntegratorEnv):
    """The double integrator tracking a minimum-jerk waypoint plan, ``|u| <= u_max``."""

    name = "double-integrator-waypoints"

    def __init__(self, *, start: tuple[float, float] = (0.0, 0.0), steps: float = 10,
                 u_max: float = 0.5, bounds: dict[str, tuple[float, float]] | None = None
                 ) -> None:
        super().__init__(start=start, steps=steps, bounds=bounds)
        self.u_max = float(u_max)

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        return self.rollout(*self.controls_batch(params))

    def controls_batch(self, params: Any) -> tuple[Any, Any]:
        """The accelerations ``(ux, uy)`` (each ``N x (T+1)``) the tracking law applies to
        a batch of plans: what the controls environment takes to give the same traces
        (a known plan of the waypoint task is a known control sequence of the other)."""
        durations, points = plan_arrays(params, ("x", "y"), batched=True)
        xp = array_api_compat.array_namespace(points)
        t = xp.asarray(np.arange(self.steps + 2, dtype=float), dtype=points.dtype)
        start = xp.asarray(np.asarray(self.start), dtype=points.dtype)
        ref = waypoint_profile(start, points, durations, t)  # N x 2 x (T + 2)
        p = xp.broadcast_to(start, (points.shape[0], 2))
        v = xp.zeros_like(p)
        us = []
        for k in range(self.steps + 1):  # PD on the reference, its acceleration fed forward
            r, r1, r2 = ref[..., k], ref[..., k + 1], ref[..., min(k + 2, self.steps + 1)]
            u = KP * (r - p) + KD * ((r1 - r) - v) + (r2 - 2 * r1 + r)
            u = xp.clip(u, -self.u_max, self.u_max)
            us.append(u)
            p, v = p + v, v + u
        u = xp.stack(us, axis=-1)  # N x 2 x (T + 1)
        return u[:, 0], u[:, 1]
