"""The planar environment: the end effector tracks the minimum-jerk reference
through second-order dynamics.

``p'' = wn^2 (r - p) - 2 zeta wn p' + a`` per axis (natural frequency ``wn`` = 8
rad/s, damping ratio ``zeta`` = 0.7, docs/semantics.md section 8), starting at rest at
home; ``a`` is
optional Gaussian execution noise (an acceleration, std ``noise`` m/s^2, piecewise
constant at the simulation rate), drawn from ``seed``. The system is linear and
time-invariant, so an episode is a convolution of the input with the exact
zero-order-hold impulse response at the simulation rate (default 100 Hz, the input
held at its mid-step value: within 1 micrometre of a 100 kHz Euler integration): one FFT
per batch on NumPy or on torch, where it is differentiable with respect to the
parameters (the gradient optimiser's environment). The trace is subsampled to
``rate`` Hz.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import array_api_compat
import numpy as np

from ..trace import Trace
from .base import plan_arrays, sample_counts
from .profile import waypoint_profile

__all__ = ["PlanarEnv"]


@lru_cache(maxsize=16)
def _impulse_response(wn: float, zeta: float, h: float, n: int) -> np.ndarray:
    """Position response at steps 1..n to a unit acceleration held over step 0 (ZOH)."""
    A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    vals, vecs = np.linalg.eig(A * h)
    Ad = np.real(vecs @ np.diag(np.exp(vals)) @ np.linalg.inv(vecs))
    Bd = np.linalg.solve(A, (Ad - np.eye(2)) @ np.array([0.0, 1.0]))
    out = np.empty(n)
    state = Bd
    for k in range(n):
        out[k] = state[0]
        state = Ad @ state
    return out


class PlanarEnv:
    """Second-order tracking of a minimum-jerk waypoint reference in (x, y)."""

    name = "planar"
    channels = ("x", "y")

    def __init__(
        self,
        *,
        home: tuple[float, float] = (0.5, 0.0),
        duration: float = 16.0,
        rate: float = 100.0,
        sim_rate: float = 100.0,
        wn: float = 8.0,
        zeta: float = 0.7,
        noise: float = 0.0,
        bounds: dict[str, tuple[float, float]] | None = None,
    ) -> None:
        self.home = home
        self.duration, self.rate, self.sim_rate = float(duration), float(rate), float(sim_rate)
        self.wn, self.zeta, self.noise = float(wn), float(zeta), float(noise)
        self.bounds = dict(bounds or {})
        self.sub, self.n_out = sample_counts(duration, rate, sim_rate, "sim_rate")
        self.n_sim = (self.n_out - 1) * self.sub + 1

    def __repr__(self) -> str:
        return (f"PlanarEnv(wn={self.wn}, zeta={self.zeta}, noise={self.noise}, "
                f"duration={self.duration}, rate={self.rate})")

    def run(self, params: Any, seed: int | None = None) -> Trace:
        """One episode of a `WaypointPlan` (or the paper layout's parameter vector)."""
        durations, waypoints = plan_arrays(params, self.channels, batched=False)
        tr = self._run(durations[None], waypoints[None], seed)
        return Trace.from_arrays(dt=tr.dt, bounds=tr.bounds,
                                 **{k: v[0] for k, v in tr.channels.items()})

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        """A batch of plans (``N x S`` durations), or ``N x P`` parameter vectors."""
        durations, waypoints = plan_arrays(params, self.channels, batched=True)
        return self._run(durations, waypoints, seed)

    def _run(self, durations: Any, waypoints: Any, seed: int | None) -> Trace:
        xp = array_api_compat.array_namespace(waypoints)
        dtype = waypoints.dtype
        h = 1.0 / self.sim_rate
        # the input is held over each step at its mid-step value: the hold's lag of
        # h/2 cancels, leaving an O(h^2) error (under 1 um at 100 Hz, against 0.5 mm)
        t = xp.asarray((np.arange(self.n_sim) + 0.5) * h, dtype=dtype)
        home = xp.asarray(np.asarray(self.home), dtype=dtype)
        ref = waypoint_profile(home, waypoints, durations, t)  # N x 2 x n_sim
        u = (self.wn ** 2) * (ref - home[:, None])
        if self.noise > 0:
            rng = np.random.default_rng(seed)
            a = rng.normal(0.0, self.noise, size=tuple(u.shape))
            u = u + xp.asarray(a, dtype=dtype)
        resp = _impulse_response(self.wn, self.zeta, h, self.n_sim)
        pos = home[:, None] + _causal_conv(xp, u, xp.asarray(resp, dtype=dtype))
        pos = pos[..., :: self.sub]
        return Trace.from_arrays(dt=1.0 / self.rate, x=pos[:, 0], y=pos[:, 1],
                                 bounds=self.bounds)


def _causal_conv(xp: Any, u: Any, h: Any) -> Any:
    """``y[k] = sum_{j < k} h[k - j - 1] u[j]`` (the input acts from the next step on)."""
    n = u.shape[-1]
    size = 1 << math.ceil(math.log2(2 * n))
    if array_api_compat.is_torch_array(u):
        import torch

        y = torch.fft.irfft(torch.fft.rfft(u, n=size) * torch.fft.rfft(h, n=size), n=size)
    else:
        y = np.fft.irfft(np.fft.rfft(u, n=size) * np.fft.rfft(h, n=size), n=size)
    zero = xp.zeros((*u.shape[:-1], 1), dtype=u.dtype)
    return xp.concat([zero, y[..., : n - 1]], axis=-1)
