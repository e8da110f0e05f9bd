"""The Panda's joint trajectory: the IK path of each segment, time-scaled within the
datasheet limits, and the servo commands that follow it.

A waypoint plan is a sequence of straight moves, each a minimum-jerk profile of
``d_i`` seconds: along segment i the reference is ``p(sigma)`` with ``sigma =
s(phi)``, ``phi = (t - b_i) / d_i``. The joint path ``q_i(phi)`` (IK at K phases,
a clamped cubic spline between them: ``q'`` is 0 at both ends, as the profile's is)
depends on the waypoints only. Running a segment in ``T`` seconds instead of ``d_i``
scales every joint quantity by a power of ``y = 1 / T``:

    velocity  q' y,   acceleration  q'' y^2,   jerk  q''' y^3,
    torque    alpha y^2 + D q' y + g,   alpha = M(q) q'' + C(q, q') q'

(``'`` is d/dphi; D the joints' passive viscous damping, zero in this model: see
`panda_model`; g gravity). Each is checked at M phases against the Panda's datasheet
limits (with a margin for what the sampling and the servo add), which gives in closed
form the shortest ``T`` that respects all of them. A segment too fast for the arm is
run in that time instead of ``d_i``: the same path, the same minimum-jerk shape,
later. Later segments start when it ends, so the lag accumulates and is kept in the
trace (the specification judges it); the arm never runs ahead of the reference. The
joint positions stay in their ranges by construction: IK keeps the path inside them
and timing does not move it.

This is the synchronised point-to-point motion of industrial controllers (a move
slowed until its most loaded joint is within its limits) rather than toppra's
time-optimal parameterisation. toppra would lag less (it slows only where a limit
binds, where this slows the whole segment for its worst instant), but its path
acceleration is bang-bang (unbounded jerk, which the servos turn into tracking error)
and its torque constraint calls back into Python at every grid point; here jerk is a
constraint like the others, the result is still a minimum-jerk move, and the scaling
of a whole batch is a few array operations.

The torque checked is the motor's: what the servo gives plus gravity, which the
model compensates outside the actuators but a real Panda's motors carry. The servos
get the joint target plus their velocity gain's share of the target velocity and the
torque the trajectory needs, over their position gain (``ctrl = q + (kv qdot + tau)
/ kp``: computed-torque feed-forward through a PD position servo), so they follow
within a fraction of a millimetre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .panda_kinematics import ARM

__all__ = ["Limits", "DATASHEET", "JointTrajectory", "scale_segments", "dynamics_terms",
           "gravity_torque", "MARGIN"]


@dataclass(frozen=True)
class Limits:
    """Per-joint limits (7 each): rad/s, rad/s^2, rad/s^3, N m."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    torque: np.ndarray


# Franka Emika Panda datasheet (joint position limits come from the model)
DATASHEET = Limits(
    velocity=np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
    acceleration=np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]),
    jerk=np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]),
    torque=np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]),
)
# the share of each limit a plan may use: the rest is for what happens between the
# checked phases and for the servos' own correction
MARGIN = 0.9


def dynamics_terms(model: Any, q: np.ndarray, qp: np.ndarray, qpp: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``alpha = M(q) qpp + C(q, qp) qp`` and gravity ``g(q)`` (``... x 7`` each) by
    MuJoCo's recursive Newton-Euler, one posture at a time (fingers open, at rest)."""
    import mujoco

    data = mujoco.MjData(model)
    flat = q.reshape(-1, ARM), qp.reshape(-1, ARM), qpp.reshape(-1, ARM)
    alpha = np.empty_like(flat[0])
    grav = np.empty_like(flat[0])
    out = np.zeros(model.nv)
    data.qpos[ARM:] = 0.04
    for i in range(flat[0].shape[0]):
        data.qpos[:ARM] = flat[0][i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        data.qvel[:] = 0.0
        mujoco.mj_comVel(model, data)
        mujoco.mj_rne(model, data, 0, out)
        grav[i] = out[:ARM]
        data.qvel[:ARM] = flat[1][i]
        data.qacc[:] = 0.0
        data.qacc[:ARM] = flat[2][i]
        mujoco.mj_comVel(model, data)
        mujoco.mj_rne(model, data, 1, out)
        alpha[i] = out[:ARM] - grav[i]
    return alpha.reshape(q.shape), grav.reshape(q.shape)


def gravity_torque(model: Any, q: np.ndarray) -> np.ndarray:
    """The joint torques ``... x 7`` that hold postures ``q`` (``... x 7``) against
    gravity (fingers open)."""
    import mujoco

    data = mujoco.MjData(model)
    flat = q.reshape(-1, ARM)
    grav = np.empty_like(flat)
    out = np.zeros(model.nv)
    data.qpos[ARM:] = 0.04
    for i in range(flat.shape[0]):
        data.qpos[:ARM] = flat[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_comVel(model, data)
        mujoco.mj_rne(model, data, 0, out)
        grav[i] = out[:ARM]
    return grav.reshape(q.shape)


def _first_crossing(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The smallest y > 0 with ``a y^2 + b y = c`` (inf if none), elementwise."""
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b + 4.0 * a * c
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        quad = np.stack([(-b - root) / (2.0 * a), (-b + root) / (2.0 * a)])
        lin = c / b
    linear = np.abs(a) < 1e-12
    cands = np.where(linear, np.stack([lin, np.full_like(lin, np.nan)]), quad)
    cands = np.where(np.isfinite(cands) & (cands > 0), cands, np.inf)
    return cands.min(axis=0)


def scale_segments(requested: np.ndarray, qp: np.ndarray, qpp: np.ndarray,
                   qppp: np.ndarray, alpha: np.ndarray, grav: np.ndarray,
                   damping: np.ndarray, limits: Limits = DATASHEET,
                   margin: float = MARGIN) -> np.ndarray:
    """The duration of each segment (``... x S``): its requested one, or the shortest
    within ``margin`` of every limit. The phase derivatives, ``alpha`` and gravity are
    ``... x S x M x 7`` at M phases of the segment."""
    v, a, j, tau = (margin * x for x in (limits.velocity, limits.acceleration, limits.jerk,
                                         limits.torque))
    with np.errstate(divide="ignore"):
        y = np.minimum.reduce([v / np.abs(qp), np.sqrt(a / np.abs(qpp)),
                               np.cbrt(j / np.abs(qppp))])
    beta = damping * qp
    # actuator torque (the servo's share: gravity is compensated by the model) and
    # motor torque (with gravity, what the real arm's motors would give); a posture
    # whose gravity alone exceeds the limit is beyond what timing can fix
    for offset in (np.zeros_like(grav), grav):
        held = np.abs(offset) < tau
        up = _first_crossing(alpha, beta, np.where(held, tau - offset, np.inf))
        down = _first_crossing(alpha, beta, np.where(held, -tau - offset, -np.inf))
        y = np.minimum(y, np.where(held, np.minimum(up, down), np.inf))
    y_max = y.min(axis=(-1, -2))
    with np.errstate(divide="ignore"):
        shortest = np.where(y_max > 0, 1.0 / y_max, np.inf)
    return np.maximum(requested, shortest)


@dataclass(frozen=True)
class JointTrajectory:
    """Time-scaled joint trajectories of a batch of episodes (``...`` below): per
    segment a clamped cubic spline ``q_i(phi)`` through K phase knots, the torque
    terms at M phases, and the requested and the executed segment durations."""

    knots: np.ndarray  # K phases, 0..1
    coef: np.ndarray  # 4 x (K - 1) x ... x S x 7 (scipy's piecewise-polynomial layout)
    alpha: np.ndarray  # ... x S x M x 7, at M evenly spaced phases
    requested: np.ndarray  # ... x S, seconds
    durations: np.ndarray  # ... x S, seconds (>= requested)
    damping: np.ndarray  # 7: the joints' passive damping
    gain: np.ndarray  # 7: the servos' position gain kp
    velocity_gain: np.ndarray  # 7: and velocity gain kv (on the tracking error)
    q_start: np.ndarray  # 7

    @property
    def lag(self) -> np.ndarray:
        """Delay (s) at the end of each segment against the reference (``... x S``)."""
        return np.cumsum(self.durations - self.requested, axis=-1)

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(segment index, phase, moving) for times ``t`` (T) in each episode."""
        ends = np.cumsum(self.durations, axis=-1)  # ... x S
        S = ends.shape[-1]
        seg = (t[..., None] >= ends[..., None, :]).sum(axis=-1)  # ... x T
        moving = seg < S
        seg = np.minimum(seg, S - 1)
        begin = np.take_along_axis(ends - self.durations, seg, axis=-1)
        dur = np.take_along_axis(self.durations, seg, axis=-1)
        phase = np.where(moving, np.clip((t - begin) / dur, 0.0, 1.0), 1.0)
        return seg, phase, moving

    def reference_time(self, t: np.ndarray) -> np.ndarray:
        """The reference's time at the arm's place on the path at times ``t``: ``t``
        minus the lag (``... x T``); once the plan is done the arm is on time."""
        seg, phase, moving = self._locate(t)
        begins = np.cumsum(self.requested, axis=-1) - self.requested
        ref = (np.take_along_axis(begins, seg, axis=-1)
               + phase * np.take_along_axis(self.requested, seg, axis=-1))
        return np.where(moving, ref, t)

    def commands(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joint targets, servo commands) at times ``t`` (T), each ``... x T x 7``:
        the command adds the velocity gain's share of the target velocity and the
        torque the motion needs, over the position gain."""
        seg, phase, _ = self._locate(t)
        batch, S = self.durations.shape[:-1], self.durations.shape[-1]
        # the row of (episode, segment) in tables laid out episode-major, then segment
        row = (np.arange(int(np.prod(batch)), dtype=np.intp).reshape(batch)[..., None] * S
               + seg)
        # the spline's coefficients of each knot interval as one contiguous row of 4 x 7
        # (one gather per time instead of one per coefficient and index array)
        K = self.knots.shape[0]
        coef = np.moveaxis(self.coef, (0, 1), (-2, -3)).reshape(-1, 4 * ARM)
        idx = np.minimum((phase * (K - 1)).astype(np.intp), K - 2)
        c = np.take(coef, row * (K - 1) + idx, axis=0).reshape(*idx.shape, 4, ARM)
        u = (phase - self.knots[idx])[..., None]
        q = ((c[..., 0, :] * u + c[..., 1, :]) * u + c[..., 2, :]) * u + c[..., 3, :]
        qp = (3.0 * c[..., 0, :] * u + 2.0 * c[..., 1, :]) * u + c[..., 2, :]
        # the torque terms, linear between the checked phases: value and step per row
        M = self.alpha.shape[-2]
        steps = np.concatenate([self.alpha[..., :-1, :], np.diff(self.alpha, axis=-2)],
                               axis=-1).reshape(-1, 2 * ARM)
        x = phase * (M - 1)
        i0 = np.minimum(x.astype(np.intp), M - 2)
        a = np.take(steps, row * (M - 1) + i0, axis=0)
        alpha = a[..., :ARM] + (x - i0)[..., None] * a[..., ARM:]
        dur = np.take_along_axis(self.durations, seg, axis=-1)[..., None]
        qdot = qp / dur
        tau = alpha / dur**2 + self.damping * qdot
        return q, q + (tau + self.velocity_gain * qdot) / self.gain
