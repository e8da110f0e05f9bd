"""Environments in which a task's parameters produce a trace, and their registry.

`PlanarEnv` (NumPy or torch, batched, differentiable) and `PandaEnv` (MuJoCo; the
``sim`` extra) follow a task's waypoint plan (`tasks/parameterization.py`) along the
minimum-jerk profile of `profile.py`. Both
register in `ENVIRONMENTS` with their channels, parameter count, settings and
capabilities; the modules themselves are imported only when an environment is made.
"""

from typing import Any

from .base import Environment, split_params
from .profile import min_jerk, waypoint_profile
from .registry import ENVIRONMENTS, EnvInfo, number, point, sample_limits


def _positive(v: float) -> bool:
    return v > 0


def _planar_check(s: dict[str, Any]) -> None:
    sample_limits(s, "sim_rate")


def _panda_check(s: dict[str, Any]) -> None:
    if s["control_rate"] != 500.0:
        raise ValueError(f"control_rate must be 500 Hz (the model's timestep is 0.002 s), "
                         f"got {s['control_rate']:g}")
    sample_limits(s, "control_rate")


_TIMING = (
    number("duration", 16.0, _positive, "a finite number of seconds > 0", "episode length"),
    number("rate", 100.0, _positive, "a finite number of Hz > 0", "trace sample rate"),
)

ENVIRONMENTS.register(EnvInfo(
    "planar", "stlopt.envs.planar:PlanarEnv",
    "second-order tracking of a minimum-jerk waypoint reference in (x, y)",
    channels=("x", "y"), inputs="waypoints", axes=("x", "y"),
    settings=(point("home", (0.5, 0.0), "start and home position (x, y), m"), *_TIMING,
              number("sim_rate", 100.0, _positive, "a finite number of Hz > 0",
                     "simulation rate (a multiple of rate)"),
              number("wn", 8.0, _positive, "a finite number of rad/s > 0", "natural frequency"),
              number("zeta", 0.7, _positive, "a finite number > 0", "damping ratio"),
              number("noise", 0.0, lambda v: v >= 0, "a finite number >= 0",
                     "std of the acceleration noise, m/s^2 (0: none)")),
    batched=True, differentiable=True, check=_planar_check))

ENVIRONMENTS.register(EnvInfo(
    "panda", "stlopt.envs.panda:PandaEnv",
    "the Franka Panda in MuJoCo: IK on a minimum-jerk waypoint reference (x, y at a height, "
    "or x, y, z), position servos",
    channels=("x", "y", "z"), inputs="waypoints", axes=("x", "y", "z"),
    settings=(point("home", (0.5, 0.0), "start and home position (x, y), m"),
              number("height", 0.40, _positive, "a finite number of metres > 0",
                     "gripper height of the task plane"), *_TIMING,
              number("control_rate", 500.0, _positive, "500 (Hz)", "control rate")),
    batched=True, renders=True, check=_panda_check))

__all__ = ["Environment", "split_params", "min_jerk", "waypoint_profile", "ENVIRONMENTS",
           "EnvInfo"]

# Gymnasium (the `gym` extra): any id under a parameterised policy, channels named by the
# task; the module imports gymnasium only when such settings are checked or an env is made
from . import gym as _gym  # noqa: E402

ENVIRONMENTS.register(EnvInfo(
    "gymnasium", "stlopt.envs.gym:GymEnv",
    "any Gymnasium environment id under an open-loop or linear-feedback policy",
    channels=(), inputs="parameters", settings=_gym.SETTINGS, check=_gym.check_settings,
    channels_for=_gym.channels_for, param_names_for=_gym.param_names_for, batched=True))

# stlpy's systems (issue 22): the double integrator and the unicycle, one control per input
# per step, or tracking a waypoint plan (the black-box optimisers' few parameters)
_STEPS = number("steps", 10, lambda v: v >= 1 and v == int(v) and v <= 100_000,
                "a whole number of steps >= 1", "horizon T: the trace has T + 1 samples")


def _control_names(inputs: tuple[str, str]) -> Any:
    def names(s: dict[str, Any]) -> tuple[str, ...]:
        from .double_integrator import control_names

        return control_names(int(s["steps"]), inputs)
    return names


ENVIRONMENTS.register(EnvInfo(
    "double-integrator", "stlopt.envs.double_integrator:DoubleIntegratorEnv",
    "stlpy's 2-D double integrator (unit step) under one acceleration per axis per step",
    channels=("x", "y", "vx", "vy", "ux", "uy"),
    settings=(point("start", (0.0, 0.0), "start position (x, y), at rest"), _STEPS),
    batched=True, differentiable=True, param_names_for=_control_names(("ux", "uy"))))
ENVIRONMENTS.register(EnvInfo(
    "double-integrator-waypoints", "stlopt.envs.double_integrator:DoubleIntegratorWaypointsEnv",
    "stlpy's 2-D double integrator tracking a minimum-jerk waypoint plan, |u| <= u_max",
    channels=("x", "y", "vx", "vy", "ux", "uy"), inputs="waypoints", axes=("x", "y"),
    settings=(point("start", (0.0, 0.0), "start position (x, y), at rest"), _STEPS,
              number("u_max", 0.5, _positive, "a finite number > 0",
                     "bound on each acceleration")),
    batched=True, differentiable=True))
_UNICYCLE = (point("start", (0.0, 0.0, 0.0), "start pose (x, y, theta)"),
             number("steps", 15, lambda v: v >= 1 and v == int(v) and v <= 100_000,
                    "a whole number of steps >= 1", "horizon T: the trace has T + 1 samples"),
             number("dt", 0.1, _positive, "a finite number of seconds > 0",
                    "the Euler step (the trace's sample step)"))
ENVIRONMENTS.register(EnvInfo(
    "unicycle", "stlopt.envs.unicycle:UnicycleEnv",
    "stlpy's unicycle (forward Euler) under one (v, omega) per step",
    channels=("x", "y", "theta"), settings=_UNICYCLE, batched=True, differentiable=True,
    param_names_for=_control_names(("v", "omega"))))
ENVIRONMENTS.register(EnvInfo(
    "unicycle-waypoints", "stlopt.envs.unicycle:UnicycleWaypointsEnv",
    "stlpy's unicycle steering along a minimum-jerk waypoint plan, v and omega saturated",
    channels=("x", "y", "theta"), inputs="waypoints", axes=("x", "y"),
    settings=(*_UNICYCLE,
              number("v_max", 10.0, _positive, "a finite number > 0", "forward speed bound"),
              number("omega_max", 5.0, _positive, "a finite number > 0", "turn rate bound")),
    batched=True, differentiable=True))
