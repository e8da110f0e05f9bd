"""stlpy's unicycle: forward speed ``v`` and turn rate ``omega`` per time step.

``(px, py, theta)[k+1] = (px, py, theta)[k] + dt (v cos theta, v sin theta, omega)`` (stlpy's
``Unicycle(dt)``, forward Euler, ``dt = 0.1`` s in its NonlinearReachAvoid scenario); the
trace is stlpy's output, the state ``(x, y, theta)``, at the steps ``0..steps``, ``dt``
seconds apart. The heading is a cumulative sum and the positions a cumulative sum of its
cosines and sines, so a rollout is vectorised on NumPy or torch (batched, differentiable).

`UnicycleEnv` takes the controls (``v0, omega0, v1, ..``, bounded by the task);
`UnicycleWaypointsEnv` follows a minimum-jerk waypoint plan by steering towards the
reference one step ahead, ``v`` and ``omega`` saturated at the bounds.
"""

from __future__ import annotations

from typing import Any

import array_api_compat
import numpy as np

from ..trace import Trace
from .base import plan_arrays
from .double_integrator import batch_of_one, exclusive_cumsum, unbatch
from .profile import waypoint_profile

__all__ = ["UnicycleEnv", "UnicycleWaypointsEnv"]

CHANNELS = ("x", "y", "theta")
K_HEADING = 2.0  # turn rate per radian of heading error, times 1/dt


class UnicycleEnv:
    """stlpy's unicycle under one bounded (v, omega) per step."""

    name = "unicycle"
    channels = CHANNELS

    def __init__(self, *, start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 steps: float = 15, dt: float = 0.1,
                 bounds: dict[str, tuple[float, float]] | None = None) -> None:
        self.start = tuple(float(c) for c in start)
        self.steps, self.dt = int(steps), float(dt)
        self.bounds = dict(bounds or {})

    def __repr__(self) -> str:
        return f"{type(self).__name__}(start={self.start}, steps={self.steps}, dt={self.dt})"

    def run(self, params: Any, seed: int | None = None) -> Trace:
        """One episode: a batch of one, unbatched (one code path for both)."""
        return unbatch(self.run_batch(batch_of_one(params), seed))

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        """``N x 2(T+1)`` controls (``v0, omega0, v1, ..``) to a batch of traces."""
        n = 2 * (self.steps + 1)
        if params.ndim != 2 or params.shape[-1] != n:
            raise ValueError(f"expected N x {n} controls (v0, omega0, .. v{self.steps}, "
                             f"omega{self.steps}), got shape {tuple(params.shape)}")
        u = params.reshape(params.shape[0], self.steps + 1, 2)
        return self.rollout(u[..., 0], u[..., 1])

    def rollout(self, v: Any, omega: Any) -> Trace:
        xp = array_api_compat.array_namespace(v)
        x0, y0, th0 = self.start
        theta = th0 + self.dt * exclusive_cumsum(omega)
        x = x0 + self.dt * exclusive_cumsum(v * xp.cos(theta))
        y = y0 + self.dt * exclusive_cumsum(v * xp.sin(theta))
        return Trace.from_arrays(dt=self.dt, bounds=self.bounds, x=x, y=y, theta=theta)


class UnicycleWaypointsEnv(UnicycleEnv):
    """The unicycle steering along a minimum-jerk waypoint plan (durations in seconds)."""

    name = "unicycle-waypoints"

    def __init__(self, *, start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 steps: float = 15, dt: float = 0.1, v_max: float = 10.0,
                 omega_max: float = 5.0, bounds: dict[str, tuple[float, float]] | None = None
                 ) -> None:
        super().__init__(start=start, steps=steps, dt=dt, bounds=bounds)
        self.v_max, self.omega_max = float(v_max), float(omega_max)

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        return self.rollout(*self.controls_batch(params))

    def controls_batch(self, params: Any) -> tuple[Any, Any]:
        """The controls ``(v, omega)`` (each ``N x (T+1)``) the steering law applies to a
        batch of plans: what the controls environment takes to give the same traces."""
        durations, points = plan_arrays(params, ("x", "y"), batched=True)
        xp = array_api_compat.array_namespace(points)
        t = xp.asarray(np.arange(self.steps + 2, dtype=float) * self.dt, dtype=points.dtype)
        start = xp.asarray(np.asarray(self.start[:2]), dtype=points.dtype)
        ref = waypoint_profile(start, points, durations, t)  # N x 2 x (T + 2)
        n = points.shape[0]
        x = xp.full((n,), self.start[0], dtype=points.dtype)
        y = xp.full((n,), self.start[1], dtype=points.dtype)
        th = xp.full((n,), self.start[2], dtype=points.dtype)
        vs, ws = [], []
        for k in range(self.steps + 1):
            dx, dy = ref[:, 0, k + 1] - x, ref[:, 1, k + 1] - y
            err = xp.atan2(dy, dx) - th
            err = xp.atan2(xp.sin(err), xp.cos(err))  # wrapped to (-pi, pi]
            w = xp.clip(K_HEADING * err / self.dt, -self.omega_max, self.omega_max)
            # the reference's distance along the current heading (the step moves along it)
            v = (dx * xp.cos(th) + dy * xp.sin(th)) / self.dt
            v = xp.clip(v, 0.0, self.v_max)
            vs.append(v)
            ws.append(w)
            x, y = x + self.dt * v * xp.cos(th), y + self.dt * v * xp.sin(th)
            th = th + self.dt * w
        return xp.stack(vs, axis=-1), xp.stack(ws, axis=-1)

