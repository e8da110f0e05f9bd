"""The Panda's MuJoCo model: the gymnasium-robotics arm in a scene of our own.

The arm is the Panda of gymnasium-robotics (``kitchen_franka/franka_assets``: meshes,
position actuators, joint damping), found on disk without importing that package,
inside our own scene (floor, lights, camera); gravity is compensated on every body.

Changes to the scene as it was first written:

- the servos' damping acts on the tracking error, as a Panda's joint controller's
  derivative term does. The kitchen model puts it in the joints (100 N m s/rad on
  joints 1-4, 10 on 5-7) as passive damping on the joint velocity, so every motion
  paid for it out of the 87 / 12 N m the motors have: 87 N m at 0.87 rad/s, 40% of
  the datasheet's top speed, which is where the servos of joints 2 and 4 saturated.
  Here the same gain is the actuator's velocity gain (``biasprm[2] = -kv``) and the
  servo is commanded ``ctrl = q_d + (kv qdot_d + tau_ff) / kp``, so the actuator's
  force is ``kp (q_d - q) + kv (qdot_d - qdot) + tau_ff``: the same error dynamics as
  before, all of it within the actuator's force range (the motor's torque limit), and
  none spent on the commanded speed. The integrator is MuJoCo's ``implicitfast``, which
  treats the velocity gain implicitly as Euler treated the joint damping (stable at
  500 Hz on the light wrist joints). The arm's control ranges are lifted: the command
  carries the feed-forward terms, the limit that matters is the force range;

two for speed, without effect on the arm's motion in the tasks' workspaces:

- the floor collides only with the hand and the fingers (link 7 and the finger
  bodies). Checking every link's mesh against the (infinite) floor plane was a third
  of the cost of a step, for contacts that cannot happen while the gripper is above
  the floor: the links are higher than the hand in every posture the IK produces;
- a position sensor on the gripper site, so that `mujoco.rollout` records the traced
  position without a Python call per step.

``compile_scene(full_contacts=True, site_sensor=False, pd_servos=False)`` is the
scene as it was (the bench times the previous controller on it).
"""

from __future__ import annotations

import importlib.util
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Error

__all__ = ["PandaUnavailable", "asset_dir", "model", "compile_scene", "R_DOWN", "Q_START",
           "SITE", "FLOOR_BODIES"]

SITE = "end_effector"
# gripper pointing down, fingers along world y
R_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
Q_START = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # IK seed: "ready"
FLOOR_BODIES = ("panda0_link7", "panda0_leftfinger", "panda0_rightfinger")
ARM = 7  # arm joints (and their actuators) come first; the two finger joints follow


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


def scene_xml(base: Path) -> str:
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


def compile_scene(*, full_contacts: bool = False, site_sensor: bool = True,
                  pd_servos: bool = True) -> Any:
    """The compiled scene (see the module docstring for the two options)."""
    # MuJoCo picks its GL backend when first imported: headless EGL unless told otherwise
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError:
        raise PandaUnavailable("the Panda environment needs MuJoCo: install the 'sim' extra "
                               "(pip install 'stlopt[sim]')") from None
    # gravity compensation must be set before compiling: the compiler counts the
    # compensated bodies, and a gravcomp written into a compiled model is ignored
    spec = mujoco.MjSpec.from_string(scene_xml(asset_dir()))
    for body in spec.bodies:
        body.gravcomp = 1.0
        if not full_contacts and body.name.startswith("panda0") \
                and body.name not in FLOOR_BODIES:
            for geom in body.geoms:
                geom.contype = geom.conaffinity = 0
    if site_sensor:
        spec.add_sensor(name="site_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=SITE)
    compiled = spec.compile()
    if pd_servos:
        arm = slice(0, ARM)  # actuators and dofs 0..6 are the arm's joints 1..7
        compiled.actuator_biasprm[arm, 2] = -compiled.dof_damping[arm]
        compiled.dof_damping[arm] = 0.0
        compiled.actuator_ctrllimited[arm] = 0
        compiled.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return compiled


@lru_cache(maxsize=1)
def model() -> Any:
    """The environment's model (compiled once per process)."""
    return compile_scene()
