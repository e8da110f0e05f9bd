"""The shared point-to-point motion profile: consecutive minimum-jerk segments.

Segment i moves from waypoint i-1 to waypoint i in ``d_i`` seconds along
``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` (zero velocity and acceleration at both
ends, Flash & Hogan 1985); after the last segment the reference holds the final
waypoint. Written with plain array operations so that NumPy and torch inputs both
work, batched over leading axes of ``durations`` / ``waypoints``.
"""

from __future__ import annotations

from typing import Any

import array_api_compat

__all__ = ["min_jerk", "waypoint_profile"]


def min_jerk(tau: Any) -> Any:
    """The minimum-jerk blend ``s(tau)`` for ``tau`` clipped to [0, 1]."""
    xp = array_api_compat.array_namespace(tau)
    tau = xp.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def waypoint_profile(start: Any, waypoints: Any, durations: Any, t: Any) -> Any:
    """Reference positions at times ``t``.

    Shapes: ``start`` is ``... x D``, ``waypoints`` ``... x S x D`` (S segments),
    ``durations`` ``... x S`` (seconds, > 0), ``t`` ``T``; the result is ``... x D x T``
    (channels first, time last: the trace layout).
    """
    xp = array_api_compat.array_namespace(waypoints, durations, t)
    ends = xp.cumulative_sum(durations, axis=-1)  # ... x S
    begins = ends - durations
    pos = xp.expand_dims(start, axis=-1)  # ... x D x 1
    prev = start
    S = waypoints.shape[-2]
    for i in range(S):
        tau = (t - begins[..., i : i + 1]) / durations[..., i : i + 1]  # ... x T
        s = xp.expand_dims(min_jerk(tau), axis=-2)  # ... x 1 x T
        target = waypoints[..., i, :]
        pos = pos + xp.expand_dims(target - prev, axis=-1) * s
        prev = target
    return pos
