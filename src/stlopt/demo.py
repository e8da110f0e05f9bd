"""The demo behind ``make demo``: the paper's task on the planar environment.

Until studies exist, the demo runs two episodes, the paper's nominal parameters
(which violate the specification) and a hand-made set that satisfies it, and scores
both under every metric.
"""

from __future__ import annotations

from typing import Any

from .semantics import METRICS, robustness, satisfied
from .tasks import paper_task

__all__ = ["paper_spec_text", "paper_demo", "SATISFYING"]

SATISFYING = {"d1": 3.5, "d2": 5.5, "d3": 5.0, "x1": 0.65, "y1": 0.20, "x2": 0.40,
              "y2": 0.00, "x3": 0.60, "y3": -0.20}


def paper_spec_text() -> str:
    return paper_task().spec


def paper_demo() -> dict[str, Any]:
    task = paper_task()
    env = task.make_env("planar")
    traces = {"nominal": env.run(task.nominal), "satisfying": env.run(task.params_from(SATISFYING))}
    table = {m: [float(robustness(task.formula, tr, m, **task.metric_params.get(m, {})))
                 for tr in traces.values()] for m in METRICS}
    return {
        "spec": str(task.formula).replace(" & F", "\n             & F"),
        "traces": list(traces),
        "table": table,
        "satisfied": [bool(satisfied(task.formula, tr)) for tr in traces.values()],
        "note": "episodes of the planar environment (16 s at 100 Hz) for the paper's nominal "
        "parameters and for a hand-made satisfying set.",
    }
