"""The Franka Panda in MuJoCo: the paper task's end effector on a 7-DOF arm.

The model is gymnasium-robotics' Panda in a scene of our own (`panda_model`). An
episode, for one plan or a batch of them:

1. the task-space reference is the plan's minimum-jerk profile: straight segments in
   (x, y) at ``height`` (0.40 m), or in (x, y, z) from ``height`` at home, with the
   gripper pointing down;
2. the joint path is inverse kinematics of each segment at K phases, batched over
   every segment of every episode (`panda_kinematics`). The reference depends on the
   parameters only, so this is done once, before any dynamics. The gripper tilts
   where the position is out of reach with it pointing down (the far corners of the
   paper task's box), so the height is kept;
3. each segment is time-scaled within the Panda's datasheet limits (joint velocity,
   acceleration, jerk, torque; `panda_timing`): a segment too fast for the arm runs
   slower along the same path, and later segments start later. The arm lags in time
   instead of leaving the path (before, on too-fast segments the servos of joints 2
   and 4 saturated and the gripper left its plane by up to 0.2 m);
4. MuJoCo's dynamics run with the servos (PD on the tracking error, force-limited at
   the motors' torque) following that trajectory, with the torque it needs fed
   forward, through `mujoco.rollout`: every control step in C, the episodes of a
   batch on threads. Floor contacts are kept for the hand and the fingers.

The trace is the gripper site's position (x, y, z) at ``rate`` Hz; if the lagged
trajectory ends after the episode, the trace ends where the arm is at that time.
The episode is deterministic: ``seed`` is accepted for the protocol and changes
nothing (there is no noise to draw). `panda_check` measures what the arm did against
the limits and the reference; `render` draws the arm, the specification's regions
(in 3-D where they bound z) and the executed path offscreen (EGL by default;
``MUJOCO_GL=osmesa`` needs Debian's libosmesa6).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..trace import Trace
from .base import plan_arrays, sample_counts
from .panda_kinematics import ARM, Chain
from .panda_model import Q_START, R_DOWN, PandaUnavailable, asset_dir, model
from .panda_timing import JointTrajectory, dynamics_terms, scale_segments
from .profile import min_jerk, waypoint_profile

__all__ = ["PandaEnv", "PandaUnavailable", "asset_dir", "Episodes"]

_R_DOWN = R_DOWN  # the names tests and callers used
_KNOTS = 21  # IK phases per segment (the spline's knots)
_CHECKS = 41  # phases per segment at which the limits are checked
_CHUNK = 32  # episodes simulated together (bounds the memory of the 500 Hz arrays)
_FINGERS = 0.04  # finger opening, m (held)


@lru_cache(maxsize=8)
def _home_posture(home: tuple[float, float], height: float) -> np.ndarray:
    chain = Chain.from_model(model())
    target = np.array([home[0], home[1], height])
    q, _ = chain.ik(target, R_DOWN, Q_START, iterations=200)
    pos, R = chain.site(q)
    if np.linalg.norm(pos - target) > 1e-4 or np.abs(R - R_DOWN).max() > 1e-3:
        raise PandaUnavailable(f"inverse kinematics found no home posture at {target}")
    return q


@dataclass(frozen=True)
class Episodes:
    """What a batch of N episodes did: the traced site positions and the reference at
    the trace's times (``N x T x 3``), the joint trajectory they followed, the joint
    positions at the episode's end (``N x nq``) and, when asked for, the joint
    positions, velocities and servo commands at every control step's start
    (``N x n x 7``, n = 8001 for 16 s at 500 Hz)."""

    site: np.ndarray
    reference: np.ndarray
    trajectory: JointTrajectory
    final_qpos: np.ndarray
    qpos: np.ndarray | None = None
    qvel: np.ndarray | None = None
    ctrl: np.ndarray | None = None


class PandaEnv:
    """The paper task on a simulated Franka Panda (see the module docstring)."""

    name = "panda"
    channels = ("x", "y", "z")

    def __init__(
        self,
        *,
        home: tuple[float, float] = (0.5, 0.0),
        height: float = 0.40,
        duration: float = 16.0,
        rate: float = 100.0,
        control_rate: float = 500.0,
        bounds: dict[str, tuple[float, float]] | None = None,
        threads: int | None = None,
    ) -> None:
        self.model = model()
        timestep = self.model.opt.timestep
        if abs(control_rate * timestep - 1.0) > 1e-9:
            raise ValueError(f"control_rate must be {1 / timestep:g} Hz (the model's "
                             f"timestep is {timestep} s)")
        self.home, self.height = (float(home[0]), float(home[1])), float(height)
        self.duration, self.rate, self.control_rate = float(duration), float(rate), control_rate
        self.bounds = dict(bounds or {})
        self.sub, self.n_out = sample_counts(duration, rate, control_rate, "control_rate")
        self.n_steps = (self.n_out - 1) * self.sub + 1
        self.chain = Chain.from_model(self.model)
        self.q_home = _home_posture(self.home, self.height)
        self.kp = self.model.actuator_gainprm[:ARM, 0].copy()
        self.kv = -self.model.actuator_biasprm[:ARM, 2]
        self.damping = self.model.dof_damping[:ARM].copy()
        # episodes of a batch run on this many threads (default: the usable cores)
        self.threads = max(1, threads or _usable_cores())
        self._state0 = self._initial_state()

    def __repr__(self) -> str:
        return f"PandaEnv(home={self.home}, height={self.height}, duration={self.duration})"

    # -- the reference -------------------------------------------------------------------

    def _points(self, waypoints: np.ndarray) -> np.ndarray:
        """Start and waypoints in 3-D (``... x (S + 1) x 3``)."""
        if waypoints.shape[-1] == 2:
            z = np.full((*waypoints.shape[:-1], 1), self.height)
            waypoints = np.concatenate([waypoints, z], axis=-1)
        start = np.broadcast_to([*self.home, self.height], (*waypoints.shape[:-2], 1, 3))
        return np.concatenate([start, waypoints], axis=-2)

    def reference(self, params: Any) -> np.ndarray:
        """Desired site positions (3 x n) at the control rate: a plan along (x, y) at
        ``height``, or along (x, y, z) from ``height`` at home."""
        durations, waypoints = plan_arrays(_numpy(params), self.channels, batched=False)
        t = np.arange(self.n_steps) / self.control_rate
        return self._reference(durations, waypoints, t)

    def _reference(self, durations: np.ndarray, waypoints: np.ndarray,
                   t: np.ndarray) -> np.ndarray:
        points = self._points(waypoints)
        return waypoint_profile(points[..., 0, :], points[..., 1:, :], durations, t)

    # -- the joint trajectory and the dynamics ---------------------------------------------

    def trajectory(self, durations: np.ndarray, waypoints: np.ndarray) -> JointTrajectory:
        """The time-scaled joint trajectory of plans (``... x S`` durations,
        ``... x S x D`` waypoints): steps 2 and 3 of the module docstring."""
        from scipy.interpolate import CubicSpline

        knots = np.linspace(0.0, 1.0, _KNOTS)
        q, _, _ = self.chain.path_ik(self._points(waypoints), min_jerk(knots), R_DOWN,
                                     self.q_home)
        spline = CubicSpline(knots, q, axis=-2, bc_type="clamped")
        phases = np.linspace(0.0, 1.0, _CHECKS)
        qc, qp, qpp, qppp = (spline(phases, nu) for nu in range(4))
        alpha, grav = dynamics_terms(self.model, qc, qp, qpp)
        scaled = scale_segments(durations, qp, qpp, qppp, alpha, grav, self.damping)
        return JointTrajectory(knots, spline.c, alpha, np.asarray(durations, dtype=float),
                               scaled, self.damping, self.kp, self.kv, self.q_home)

    def _initial_state(self) -> np.ndarray:
        import mujoco

        data = mujoco.MjData(self.model)
        data.qpos[:ARM] = self.q_home
        data.qpos[ARM:] = _FINGERS
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, data, state, spec)
        return state

    def _rollout(self, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states ``N x n x nstate``, site positions ``N x n x 3``) of N episodes under
        arm commands ``N x n x 7``, the episodes on up to ``threads`` threads."""
        import mujoco
        from mujoco import rollout

        N = ctrl.shape[0]
        full = np.empty((N, self.n_steps, self.model.nu))
        full[..., :ARM] = ctrl
        full[..., ARM:] = _FINGERS
        nthread = min(self.threads, N)
        datas = [mujoco.MjData(self.model) for _ in range(nthread)]
        init = np.broadcast_to(self._state0, (N, self._state0.size))
        warm = np.zeros((N, self.model.nv))  # every episode from a cold solver
        with rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
            state, sensor = pool.rollout(self.model, datas, np.ascontiguousarray(init), full,
                                         initial_warmstart=warm)
        return state, sensor

    def simulate(self, params: Any, *, batched: bool = True, detail: bool = False) -> Episodes:
        """Episodes of a batch of plans (or of one, ``batched=False``, kept as a batch
        of 1); ``detail`` keeps the 500 Hz joint arrays (for `panda_check`)."""
        import mujoco

        durations, waypoints = plan_arrays(_numpy(params), self.channels, batched=batched)
        if not batched:
            durations, waypoints = durations[None], waypoints[None]
        t_ctrl = np.arange(self.n_steps) / self.control_rate
        t_out = t_ctrl[:: self.sub]
        parts: list[dict[str, Any]] = []
        trajs = []
        nq = self.model.nq
        qpos_at = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME)
        for lo in range(0, durations.shape[0], _CHUNK):
            d, w = durations[lo: lo + _CHUNK], waypoints[lo: lo + _CHUNK]
            traj = self.trajectory(d, w)
            _, ctrl = traj.commands(t_ctrl)
            state, sensor = self._rollout(ctrl)
            # the rollout's state k is the one after step k; the sensor's is the one
            # step k started from (the times of the trace and of the commands)
            part = {"site": sensor[:, :: self.sub, :3],
                    "reference": self._reference(d, w, t_out).swapaxes(-1, -2),
                    "final_qpos": state[:, -2, qpos_at: qpos_at + nq]}
            if detail:
                start = np.broadcast_to(self._state0, (state.shape[0], 1, state.shape[-1]))
                at = np.concatenate([start, state[:, :-1]], axis=1)
                part["qpos"] = at[..., qpos_at: qpos_at + ARM]
                part["qvel"] = at[..., qpos_at + nq: qpos_at + nq + ARM]
                part["ctrl"] = ctrl
            parts.append(part)
            trajs.append(traj)
        out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return Episodes(trajectory=_concat_trajectories(trajs), **out)

    # -- the protocol ----------------------------------------------------------------------

    def _simulate(self, params: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(executed site path, reference path, final joint state), both paths 3 x T."""
        ep = self.simulate(params, batched=False)
        return ep.site[0].T, ep.reference[0].T, ep.final_qpos[0]

    def run(self, params: Any, seed: int | None = None) -> Trace:
        """One episode (deterministic: ``seed`` is accepted for the protocol)."""
        site = self.simulate(params, batched=False).site[0]
        return Trace.from_arrays(dt=1.0 / self.rate, x=site[:, 0], y=site[:, 1],
                                 z=site[:, 2], bounds=self.bounds)

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        """N episodes (``N x P`` parameters or a batch of N plans), simulated together:
        one IK and time-scaling for the batch, the dynamics on threads. Each episode is
        the one `run` gives, to the bit."""
        P = _numpy(params)
        if not _is_plan(P) and P.ndim != 2:
            raise ValueError(f"run_batch takes N x P parameters, got shape {P.shape}")
        site = self.simulate(P).site
        return Trace.from_arrays(dt=1.0 / self.rate, x=site[..., 0], y=site[..., 1],
                                 z=site[..., 2], bounds=self.bounds)

    def tracking_error(self, params: Any) -> float:
        """Largest distance (m) between the executed site path and the reference at the
        same time (so a lag counts; `panda_check` separates lag and path error)."""
        out, ref, _ = self._simulate(params)
        return float(np.linalg.norm(out - ref, axis=0).max())

    def render(self, params: Any, path: str | Path, *, formula: Any = None,
               trace: Trace | None = None, width: int = 960, height: int = 720) -> Path:
        """A PNG of the arm at the end of the episode, with the specification's regions
        (boxes: flat at the task height, or spanning their z extent where they bound z)
        and the executed path drawn into the scene."""
        from .panda_render import render_scene

        out, _, final_qpos = self._simulate(params)
        path_xyz = out if trace is None else np.vstack([np.asarray(trace[c]) for c in "xyz"])
        return render_scene(self.model, final_qpos, path_xyz, Path(path), formula=formula,
                            plane_height=self.height, width=width, height=height)


def _usable_cores() -> int:
    affinity = getattr(os, "sched_getaffinity", None)  # Linux; elsewhere all the cores
    return len(affinity(0)) if affinity is not None else (os.cpu_count() or 1)


def _concat_trajectories(trajs: list[JointTrajectory]) -> JointTrajectory:
    if len(trajs) == 1:
        return trajs[0]
    t0 = trajs[0]
    return JointTrajectory(t0.knots, np.concatenate([t.coef for t in trajs], axis=2),
                           np.concatenate([t.alpha for t in trajs]),
                           np.concatenate([t.requested for t in trajs]),
                           np.concatenate([t.durations for t in trajs]),
                           t0.damping, t0.gain, t0.velocity_gain, t0.q_start)


def _is_plan(inputs: Any) -> bool:
    from ..tasks.parameterization import WaypointPlan

    return isinstance(inputs, WaypointPlan)


def _numpy(inputs: Any) -> Any:
    """A plan or parameter array as float64 NumPy (the simulation is NumPy / MuJoCo)."""
    from ..tasks.parameterization import WaypointPlan

    if isinstance(inputs, WaypointPlan):
        return WaypointPlan(np.asarray(inputs.durations, dtype=float),
                            np.asarray(inputs.points, dtype=float), inputs.axes)
    return np.asarray(inputs, dtype=float)
