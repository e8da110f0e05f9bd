"""Environments in which a task's parameters produce a trace.

`PlanarEnv` (NumPy or torch, batched, differentiable) and `PandaEnv` (MuJoCo; the
``sim`` extra) share the three-segment minimum-jerk profile of `profile.py`.
"""

from .base import Environment, split_params
from .profile import min_jerk, waypoint_profile

__all__ = ["Environment", "split_params", "min_jerk", "waypoint_profile"]
