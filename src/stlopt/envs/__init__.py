"""Environments in which a task's parameters produce a trace."""

from .profile import min_jerk, waypoint_profile

__all__ = ["min_jerk", "waypoint_profile"]
