"""What the simulated Panda did, measured against its limits and its reference.

One function for the tests and the bench: `check_motion` runs a batch of plans with
the 500 Hz joint state kept and measures, per episode,

- the height error: the largest distance of the gripper site from its plane (plans in
  x, y; NaN for plans in x, y, z);
- the path error: the largest distance of the traced site from the reference path
  (the straight segments between the waypoints), whatever the timing;
- the time lag: the largest delay of the arm against the reference (the time
  scaling's, `JointTrajectory.reference_time`);
- the tracking error: the largest distance from the reference at the same time (lag
  and path error together, `PandaEnv.tracking_error`);
- per limit and joint, the 500 Hz samples beyond it and the largest value over it:
  joint position (the model's range), velocity, acceleration, jerk (finite
  differences of the simulated velocities) and motor torque (the servo's demand before
  MuJoCo clips it at the force range, plus gravity, which the model compensates
  outside the actuators but a real Panda's motors carry; gravity at the trace rate,
  interpolated).

`summary` turns a check into the rows the bench prints.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import plan_arrays
from .panda_timing import DATASHEET, Limits, gravity_torque

__all__ = ["MotionCheck", "check_motion", "measure", "summary", "LIMITS"]

LIMITS = ("position", "velocity", "acceleration", "jerk", "torque")


@dataclass(frozen=True)
class MotionCheck:
    """Per-episode measurements of N episodes (see the module docstring)."""

    height_error: np.ndarray  # N, m (NaN: the plan moves in z)
    path_error: np.ndarray  # N, m
    lag: np.ndarray  # N, s
    tracking_error: np.ndarray  # N, m
    scaled: np.ndarray  # N, bool: some segment ran slower than requested
    violations: dict[str, np.ndarray]  # limit -> N x 7 samples beyond it
    peaks: dict[str, np.ndarray]  # limit -> N x 7 largest |value| / limit (position:
    # the largest excursion beyond the range, rad; <= 0 when inside)

    def __len__(self) -> int:
        return int(self.path_error.shape[0])


def _path_distance(site: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance of each site position (``N x T x 3``) to the polyline through
    ``points`` (``N x (S + 1) x 3``): ``N x T``."""
    a, b = points[:, None, :-1, :], points[:, None, 1:, :]  # N x 1 x S x 3
    ab = b - a
    p = site[:, :, None, :]
    length2 = np.maximum((ab * ab).sum(-1), 1e-300)
    u = np.clip(((p - a) * ab).sum(-1) / length2, 0.0, 1.0)
    return np.linalg.norm(p - (a + u[..., None] * ab), axis=-1).min(axis=-1)


def check_motion(env: Any, params: Any, *, limits: Limits = DATASHEET,
                 chunk: int = 32) -> MotionCheck:
    """Run N plans (``N x P`` parameters or a batch of plans) on `PandaEnv` ``env``
    and measure them (``chunk`` episodes at a time: the 500 Hz state of an episode is
    about 1 MB)."""
    from .panda import _numpy

    inputs = _numpy(params)
    durations, waypoints = plan_arrays(inputs, env.channels, batched=True)
    parts = []
    for lo in range(0, durations.shape[0], chunk):
        plan = _rows(inputs, lo, chunk)
        parts.append(_check(env, plan, waypoints[lo: lo + chunk], limits))
    return MotionCheck(**{k: (np.concatenate([getattr(p, k) for p in parts])
                              if not isinstance(getattr(parts[0], k), dict) else
                              {n: np.concatenate([getattr(p, k)[n] for p in parts])
                               for n in getattr(parts[0], k)})
                          for k in MotionCheck.__dataclass_fields__})


def _rows(inputs: Any, lo: int, n: int) -> Any:
    from ..tasks.parameterization import WaypointPlan

    if isinstance(inputs, WaypointPlan):
        return WaypointPlan(inputs.durations[lo: lo + n], inputs.points[lo: lo + n],
                            inputs.axes)
    return inputs[lo: lo + n]


def _check(env: Any, plan: Any, waypoints: np.ndarray, limits: Limits) -> MotionCheck:
    ep = env.simulate(plan, detail=True)
    t_out = np.arange(env.n_out) / env.rate
    traj = ep.trajectory
    return measure(env.model, site=ep.site, reference=ep.reference,
                   points=env._points(waypoints),
                   height=env.height if waypoints.shape[-1] == 2 else None,
                   lag=(t_out - traj.reference_time(t_out)).max(axis=-1),
                   scaled=(traj.durations > traj.requested * (1 + 1e-12)).any(axis=-1),
                   qpos=ep.qpos, qvel=ep.qvel,
                   demand=env.kp * (ep.ctrl - ep.qpos) - env.kv * ep.qvel,
                   h=1.0 / env.control_rate, sub=env.sub, lower=env.chain.lower,
                   upper=env.chain.upper, limits=limits)


def measure(model: Any, *, site: np.ndarray, reference: np.ndarray, points: np.ndarray,
            height: float | None, lag: np.ndarray, scaled: np.ndarray, qpos: np.ndarray,
            qvel: np.ndarray, demand: np.ndarray, h: float, sub: int, lower: np.ndarray,
            upper: np.ndarray, limits: Limits = DATASHEET) -> MotionCheck:
    """The measurements of N episodes from their arrays: traced and reference site
    positions (``N x T x 3``, T at the trace rate), the plans' points (``N x (S + 1)
    x 3``), the plane's height (None: plans in 3-D), the lag (N, s) and whether any
    segment was time-scaled (N), and at the control rate (step ``h``, ``sub`` steps
    per trace sample) joint positions and velocities and the servos' force demand
    before clipping (``N x n x 7``). Also the measure of a controller other than
    `PandaEnv`'s (the bench's copy of the previous one)."""
    heights = (np.abs(site[..., 2] - height).max(axis=-1) if height is not None
               else np.full(site.shape[0], np.nan))
    path = _path_distance(site, points).max(axis=-1)
    tracking = np.linalg.norm(site - reference, axis=-1).max(axis=-1)
    acc = np.diff(qvel, axis=-2) / h
    jerk = np.diff(acc, axis=-2) / h
    # gravity at the trace rate, linearly interpolated to the control rate
    grav_out = gravity_torque(model, qpos[:, ::sub])
    k = np.arange(qpos.shape[-2])
    i0 = np.minimum(k // sub, grav_out.shape[-2] - 1)
    i1 = np.minimum(i0 + 1, grav_out.shape[-2] - 1)
    w = ((k - i0 * sub) / sub)[:, None]
    motor = demand + (1.0 - w) * grav_out[:, i0] + w * grav_out[:, i1]
    beyond = np.maximum(qpos - upper, lower - qpos)  # > 0 outside the range
    violations = {"position": (beyond > 0).sum(axis=-2)}
    peaks = {"position": beyond.max(axis=-2)}
    for name, values, limit in (("velocity", qvel, limits.velocity),
                                ("acceleration", acc, limits.acceleration),
                                ("jerk", jerk, limits.jerk), ("torque", motor, limits.torque)):
        ratio = np.abs(values) / limit
        violations[name] = (ratio > 1.0).sum(axis=-2)
        peaks[name] = ratio.max(axis=-2)
    return MotionCheck(heights, path, lag, tracking, scaled, violations, peaks)


def summary(check: MotionCheck) -> list[tuple[str, str]]:
    """(measure, value) rows: errors and lag as max / 99th percentile / median, and per
    limit the episodes and samples beyond it and the largest value against it."""
    rows: list[tuple[str, str]] = [("episodes", f"{len(check)}")]

    def stats(x: np.ndarray, scale: float, unit: str) -> str:
        x = x[np.isfinite(x)] * scale
        if not x.size:
            return "n/a"
        return (f"max {x.max():.2f} {unit}, p99 {np.percentile(x, 99):.2f}, "
                f"median {np.median(x):.2f}")

    rows.append(("height error (planar plans)", stats(check.height_error, 1e3, "mm")))
    over = int((check.height_error > 0.01).sum())
    rows.append(("  episodes beyond 1 cm", f"{over}"))
    rows.append(("path error", stats(check.path_error, 1e3, "mm")))
    rows.append(("time lag", stats(check.lag, 1.0, "s")))
    rows.append(("  episodes time-scaled", f"{int(check.scaled.sum())}"
                 if np.isfinite(check.lag).any() else "n/a"))
    rows.append(("tracking error (same time)", stats(check.tracking_error, 1e3, "mm")))
    for name in LIMITS:
        v, p = check.violations[name], check.peaks[name]
        joint = int(np.argmax(p.max(axis=0)))
        worst = (f"largest excursion {p.max() * 1e3:+.1f} mrad (joint {joint + 1})"
                 if name == "position" else
                 f"peak {100 * p.max():.0f}% of the limit (joint {joint + 1})")
        rows.append((f"{name} limit", f"{int((v.sum(axis=1) > 0).sum())} episodes, "
                     f"{int(v.sum())} samples beyond; {worst}"))
    return rows
