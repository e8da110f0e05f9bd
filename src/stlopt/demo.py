"""The demo behind ``make demo``: the paper's specification on two example traces.

Until the environments and studies exist, the traces are the reference motion
(three minimum-jerk segments) for the paper's nominal parameters, which violate the
specification, and for a hand-made parameter set that satisfies it.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import numpy as np

from .envs.profile import waypoint_profile
from .semantics import METRICS, robustness, satisfied
from .spec import parse
from .trace import Trace

__all__ = ["paper_spec_text", "example_trace", "paper_demo", "EXAMPLES"]

HOME = (0.50, 0.00)
BOUNDS = {"x": (0.30, 0.75), "y": (-0.35, 0.35)}
# d1 d2 d3 x1 y1 x2 y2 x3 y3 (design.md)
EXAMPLES = {
    "nominal": (5.0, 5.0, 5.0, 0.55, 0.12, 0.45, 0.10, 0.50, -0.15),
    "satisfying": (3.5, 5.5, 5.0, 0.65, 0.20, 0.40, 0.00, 0.60, -0.20),
}


def paper_spec_text() -> str:
    return resources.files("stlopt.tasks").joinpath("paper.stl").read_text()


def example_trace(params: tuple[float, ...], *, duration: float = 16.0, dt: float = 0.01) -> Trace:
    """The reference end-effector path for the 9 paper parameters, sampled at 1/dt Hz."""
    p = np.asarray(params, dtype=float)
    t = dt * np.arange(round(duration / dt) + 1)
    xy = waypoint_profile(np.asarray(HOME), p[3:].reshape(3, 2), p[:3], t)
    return Trace.from_arrays(dt=dt, x=xy[0], y=xy[1], bounds=BOUNDS)


def paper_demo() -> dict[str, Any]:
    text = paper_spec_text()
    formula = parse(text)
    traces = {name: example_trace(p) for name, p in EXAMPLES.items()}
    table = {m: [float(robustness(formula, tr, m)) for tr in traces.values()] for m in METRICS}
    return {
        "spec": str(formula).replace(" & F", "\n             & F"),
        "traces": list(traces),
        "table": table,
        "satisfied": [bool(satisfied(formula, tr)) for tr in traces.values()],
        "note": "traces: the reference motion (minimum-jerk, 16 s at 100 Hz) for the paper's "
        "nominal parameters and for a hand-made satisfying set.",
    }
