"""``stlopt episodes``: the paper's task on the planar environment, two episodes.

The paper's nominal parameters (which violate the specification) and a hand-made set
that satisfies it, scored under every metric: the quickest look at what the metrics
say about one good and one bad execution. (``make demo`` runs a study instead.)
"""

from __future__ import annotations

from typing import Any

from .scoring import score
from .tasks import paper_task

__all__ = ["paper_spec_text", "paper_episodes", "SATISFYING"]

SATISFYING = {"d1": 3.5, "d2": 5.5, "d3": 5.0, "x1": 0.65, "y1": 0.20, "x2": 0.40,
              "y2": 0.00, "x3": 0.60, "y3": -0.20}


def paper_spec_text() -> str:
    return paper_task().spec


def paper_episodes() -> dict[str, Any]:
    task = paper_task()
    env = task.make_env("planar")
    traces = {"nominal": env.run(task.nominal), "satisfying": env.run(task.params_from(SATISFYING))}
    scores = [score(task.formula, tr, task.metric_params) for tr in traces.values()]
    return {
        "spec": str(task.formula).replace(" & F", "\n             & F"),
        "traces": list(traces),
        "table": {m: [s.values[m] for s in scores] for m in scores[0].values},
        "satisfied": [s.satisfied for s in scores],
        "note": "episodes of the planar environment (16 s at 100 Hz) for the paper's nominal "
        "parameters and for a hand-made satisfying set.",
    }
