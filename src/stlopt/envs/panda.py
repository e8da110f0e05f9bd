"""The Franka Panda in MuJoCo: the paper task's end effector on a 7-DOF arm.

The model is the Panda of gymnasium-robotics (``kitchen_franka/franka_assets``:
meshes, position actuators, joint damping), found on disk without importing that
package, inside a scene of our own (floor, lights, camera). Control at 500 Hz:

1. the reference position is the three-segment minimum-jerk profile at height
   ``height`` (0.40 m) with the gripper pointing down;
2. differential inverse kinematics (damped least squares on MuJoCo's site Jacobian,
   position and orientation, with a null-space pull towards the home posture; more
   damping near singularities; each step scaled to the joints' speed limits) moves a
   kinematic copy of the arm along the reference, giving joint targets. A reference
   out of reach (the box's far corners with the gripper down) or too fast leaves the
   arm short of it or lagging, no longer thrown round its base (which happened to 15%
   of a study's evaluations before); on a segment too fast for the servos (their torque
   saturates) the height can still be left by up to ~0.2 m;
3. the position servos get the joint targets plus a velocity lead that cancels the
   lag of the joints' damping (``ctrl = q + (b / kp) qdot``), and gravity is
   compensated (``body_gravcomp``), so the arm tracks reachable references within a
   few millimetres.

The trace is the gripper site's position (x, y, z) at ``rate`` Hz. `render` draws
the arm, the regions of the specification and the executed path offscreen (EGL by
default; ``MUJOCO_GL=osmesa`` needs Debian's libosmesa6).
"""

from __future__ import annotations

import importlib.util
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Error
from ..trace import Trace
from .base import plan_arrays, sample_counts
from .profile import waypoint_profile

__all__ = ["PandaEnv", "PandaUnavailable", "asset_dir"]

# gripper pointing down, fingers along world y
_R_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
_Q_START = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # IK seed: "ready"
_ARM = 7


class PandaUnavailable(Error, RuntimeError):
    """MuJoCo or the Panda model is not installed (the ``sim`` extra)."""


def asset_dir() -> Path:
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise PandaUnavailable("the Panda model comes from gymnasium-robotics: install the "
                               "'sim' extra (pip install 'stlopt[sim]')")
    root = Path(next(iter(spec.submodule_search_locations)))
    path = root / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    if not (path / "chain.xml").is_file():
        raise PandaUnavailable(f"the Panda model is missing from {path}")
    return path


def _scene_xml(base: Path) -> str:
    return f"""
<mujoco model="stlopt_panda">
  <include file="{base}/assets.xml"/>
  <compiler angle="radian" meshdir="{base}/meshes"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <visual><global offwidth="960" offheight="720"/><quality shadowsize="2048"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".82 .84 .86" rgb2=".72 .74 .76"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>
  <worldbody>
    <light pos="0.5 -0.5 2.5" dir="0 0.2 -1" directional="true" diffuse=".7 .7 .7"/>
    <light pos="-1 1 2" dir="0.5 -0.5 -1" diffuse=".3 .3 .3"/>
    <geom name="floor" type="plane" size="2 2 0.1" material="grid"/>
    <include file="{base}/chain.xml"/>
  </worldbody>
  <include file="{base}/actuator.xml"/>
</mujoco>
"""


@lru_cache(maxsize=1)
def _model() -> Any:
    # MuJoCo picks its GL backend when first imported: headless EGL unless told otherwise
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError:
        raise PandaUnavailable("the Panda environment needs MuJoCo: install the 'sim' extra "
                               "(pip install 'stlopt[sim]')") from None
    # gravity compensation must be set before compiling: the compiler counts the
    # compensated bodies, and a gravcomp written into a compiled model is ignored
    spec = mujoco.MjSpec.from_string(_scene_xml(asset_dir()))
    for body in spec.bodies:
        body.gravcomp = 1.0
    return spec.compile()


# Franka Panda joint speed limits (rad/s, the datasheet's), and where the damped least
# squares starts adding damping: the smallest singular value of J below 0.05
# (squared below _SINGULAR_S2), rising to _SINGULAR_LAM at the singularity.
_QDOT_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
_SINGULAR_S2 = 0.05**2
_SINGULAR_LAM = 0.05


class _IK:
    """Damped least-squares steps of the site towards a position and orientation."""

    def __init__(self, model: Any, damping: float = 1e-3, posture_gain: float = 0.05) -> None:
        import mujoco

        self.mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self.jacp = np.zeros((3, model.nv))
        self.jacr = np.zeros((3, model.nv))
        self.lam2 = damping**2
        self.eye6 = np.eye(6)
        self.posture_gain = posture_gain
        self.lo = model.jnt_range[:_ARM, 0]
        self.hi = model.jnt_range[:_ARM, 1]

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:_ARM] = q
        self.mj.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site].copy(), self.data.site_xmat[self.site].reshape(3, 3)

    def step(self, q: np.ndarray, target: np.ndarray, rot: np.ndarray, rest: np.ndarray,
             max_step: np.ndarray | None = None) -> np.ndarray:
        pos, R = self.fk(q)
        self.mj.mj_comPos(self.model, self.data)
        self.mj.mj_jacSite(self.model, self.data, self.jacp, self.jacr, self.site)
        e_pos = target - pos
        # orientation error: half the sum of the axis cross products (small angles)
        e_rot = 0.5 * np.cross(R.T, rot.T).sum(axis=0)
        J = np.vstack([self.jacp[:, :_ARM], self.jacr[:, :_ARM]])
        # task-priority form of the null-space pull: v0 + J+ (err - J v0)
        v0 = self.posture_gain * (rest - q)
        err = np.concatenate([e_pos, e_rot]) - J @ v0
        JJ = J @ J.T
        # damping that grows near a singularity (the arm stretched to a far corner of the
        # box): with the fixed 1e-3 alone, the step blew up there and the arm swung round
        smin2 = max(float(np.linalg.eigvalsh(JJ)[0]), 0.0)
        lam2 = self.lam2 + (_SINGULAR_LAM**2 * (1.0 - smin2 / _SINGULAR_S2)
                            if smin2 < _SINGULAR_S2 else 0.0)
        dq = v0 + J.T @ np.linalg.solve(JJ + lam2 * self.eye6, err)
        if max_step is not None:  # the joints' speed limits: scale the step, keep its direction
            over = float(np.max(np.abs(dq) / max_step))
            if over > 1.0:
                dq /= over
        return np.clip(q + dq, self.lo, self.hi)


@lru_cache(maxsize=8)
def _home_posture(home: tuple[float, float], height: float) -> np.ndarray:
    ik = _IK(_model())
    q = _Q_START.copy()
    target = np.array([home[0], home[1], height])
    for _ in range(500):
        q = ik.step(q, target, _R_DOWN, _Q_START)
    pos, R = ik.fk(q)
    if np.linalg.norm(pos - target) > 1e-4 or np.abs(R - _R_DOWN).max() > 1e-3:
        raise PandaUnavailable(f"inverse kinematics found no home posture at {target}")
    return q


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
    ) -> None:
        self.model = _model()
        timestep = self.model.opt.timestep
        if abs(control_rate * timestep - 1.0) > 1e-9:
            raise ValueError(f"control_rate must be {1 / timestep:g} Hz (the model's "
                             f"timestep is {timestep} s)")
        self.home, self.height = (float(home[0]), float(home[1])), float(height)
        self.duration, self.rate, self.control_rate = float(duration), float(rate), control_rate
        self.bounds = dict(bounds or {})
        self.sub, self.n_out = sample_counts(duration, rate, control_rate, "control_rate")
        self.q_home = _home_posture(self.home, self.height)
        kp = self.model.actuator_gainprm[:_ARM, 0]
        self.lead = self.model.dof_damping[:_ARM] / kp  # cancels the damping lag

    def __repr__(self) -> str:
        return f"PandaEnv(home={self.home}, height={self.height}, duration={self.duration})"

    def reference(self, params: Any) -> np.ndarray:
        """Desired site positions (3 x n) at the control rate: a plan along (x, y) at
        ``height``, or along (x, y, z) from ``height`` at home."""
        durations, waypoints = plan_arrays(_numpy(params), self.channels, batched=False)
        n = (self.n_out - 1) * self.sub + 1
        t = np.arange(n) / self.control_rate
        if waypoints.shape[-1] == 3:
            start = np.array([*self.home, self.height])
            return waypoint_profile(start, waypoints, durations, t)
        xy = waypoint_profile(np.asarray(self.home), waypoints, durations, t)
        return np.vstack([xy, np.full((1, n), self.height)])

    def _simulate(self, params: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(executed site path, reference path, final joint state), both paths 3 x T."""
        import mujoco

        ref = self.reference(params)
        model = self.model
        data = mujoco.MjData(model)
        data.qpos[:_ARM] = self.q_home
        data.qpos[_ARM:] = 0.04
        mujoco.mj_forward(model, data)
        ik = _IK(model)
        site = ik.site
        q_des = self.q_home.copy()
        h = 1.0 / self.control_rate
        out = np.empty((3, self.n_out))
        for k in range(ref.shape[1]):
            if k % self.sub == 0:
                out[:, k // self.sub] = data.site_xpos[site]
            nxt = ref[:, min(k + 1, ref.shape[1] - 1)]
            q_new = ik.step(q_des, nxt, _R_DOWN, self.q_home, _QDOT_MAX * h)
            qdot = (q_new - q_des) / h
            q_des = q_new
            data.ctrl[:_ARM] = q_des + self.lead * qdot
            data.ctrl[_ARM:] = 0.04
            mujoco.mj_step(model, data)
        return out, ref[:, :: self.sub], data.qpos.copy()

    def run(self, params: Any, seed: int | None = None) -> Trace:
        """One episode (deterministic: ``seed`` is accepted for the protocol)."""
        out, _, _ = self._simulate(params)
        return Trace.from_arrays(dt=1.0 / self.rate, x=out[0], y=out[1], z=out[2],
                                 bounds=self.bounds)

    def run_batch(self, params: Any, seed: int | None = None) -> Trace:
        from ..tasks.parameterization import WaypointPlan

        P = _numpy(params)
        if isinstance(P, WaypointPlan):
            plan_arrays(P, self.channels, batched=True)
            rows = [P.row(i) for i in range(P.points.shape[0])]
        else:
            if P.ndim != 2:
                raise ValueError(f"run_batch takes N x P parameters, got shape {P.shape}")
            rows = list(P)
        runs = [self._simulate(p)[0] for p in rows]
        arr = np.stack(runs)  # N x 3 x T
        return Trace.from_arrays(dt=1.0 / self.rate, x=arr[:, 0], y=arr[:, 1], z=arr[:, 2],
                                 bounds=self.bounds)

    def tracking_error(self, params: Any) -> float:
        """Largest distance (m) between the executed site path and the reference."""
        out, ref, _ = self._simulate(params)
        return float(np.linalg.norm(out - ref, axis=0).max())

    def render(self, params: Any, path: str | Path, *, formula: Any = None,
               trace: Trace | None = None, width: int = 960, height: int = 720) -> Path:
        """A PNG of the arm at the end of the episode, with the specification's regions
        (boxes at the task height) and the executed path drawn into the scene."""
        import mujoco

        from ..tasks.regions import regions

        out, _, final_qpos = self._simulate(params)
        model = self.model
        data = mujoco.MjData(model)
        data.qpos[:] = final_qpos
        mujoco.mj_forward(model, data)
        try:
            renderer = mujoco.Renderer(model, height, width)
        except Exception as exc:  # no GL context: say how to get one
            raise PandaUnavailable(
                f"offscreen rendering failed ({exc}); install Debian's libegl1 and "
                "libgl1-mesa-dri, or libosmesa6 with MUJOCO_GL=osmesa") from None
        cam = mujoco.MjvCamera()
        cam.lookat[:] = (0.45, 0.0, 0.30)
        cam.distance, cam.azimuth, cam.elevation = 1.45, 200.0, -52.0
        renderer.update_scene(data, camera=cam)
        scene = renderer.scene
        colors = [(0.2, 0.7, 0.3, 0.6), (1.0, 0.55, 0.1, 0.6), (0.55, 0.3, 0.8, 0.6)]
        for i, reg in enumerate(regions(formula) if formula is not None else []):
            if "x" in reg.box and "y" in reg.box:
                (x0, x1), (y0, y1) = reg.box["x"], reg.box["y"]
                _add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX,
                          [(x1 - x0) / 2, (y1 - y0) / 2, 0.004],
                          [(x0 + x1) / 2, (y0 + y1) / 2, self.height], colors[i % 3])
        path_xyz = out if trace is None else np.vstack([np.asarray(trace[c]) for c in "xyz"])
        step = max(1, path_xyz.shape[1] // 400)
        pts = path_xyz[:, ::step]
        for a, b in zip(pts.T[:-1], pts.T[1:], strict=True):
            _add_segment(scene, a, b, (0.1, 0.3, 0.9, 1.0))
        img = renderer.render()
        renderer.close()
        path = Path(path)
        _write_png(img, path)
        return path


def _numpy(inputs: Any) -> Any:
    """A plan or parameter array as float64 NumPy (the simulation is NumPy / MuJoCo)."""
    from ..tasks.parameterization import WaypointPlan

    if isinstance(inputs, WaypointPlan):
        return WaypointPlan(np.asarray(inputs.durations, dtype=float),
                            np.asarray(inputs.points, dtype=float), inputs.axes)
    return np.asarray(inputs, dtype=float)


def _add_geom(scene: Any, kind: Any, size: list[float], pos: list[float],
              rgba: tuple[float, ...]) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.asarray(size, dtype=float),
                        np.asarray(pos, dtype=float), np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def _add_segment(scene: Any, a: np.ndarray, b: np.ndarray, rgba: tuple[float, ...]) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom or np.linalg.norm(b - a) < 1e-9:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.004, a, b)
    scene.ngeom += 1


def _write_png(img: np.ndarray, path: Path) -> None:
    """RGB uint8 to PNG with the standard library (no imaging dependency)."""
    import struct
    import zlib

    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[i].tobytes() for i in range(h))

    def chunk(tag: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + tag + body
                + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    path.write_bytes(png)


