"""``optimizer = "auto"``: the optimiser a run uses when none is named.

One default for the CLI, `stlopt.optimize` and studies, chosen from what the run is
(the measurements behind each rule are in docs/optimizers.md):

- trace composite BO (`tbo`) while a GP is affordable: it models what the formula
  reads and composes the formula exactly, which held on every shape of specification
  measured (conjunctions of windows, ``G F``, until, reach-and-stay, disjunctions);
- CMA-ES past that: many parameters (a GP in more than `MAX_BO_DIM` dimensions learns
  little from a few hundred points) or a long budget (BO's cost grows with the cube
  of the evaluations);
- Adam on gradients where the environment and the metric are differentiable and the
  parameters are too many for a black-box search (one control per time step).

The choice is a pure function of the run's configuration, so a resumed run makes the
same one; it is stored with the run and printed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["Choice", "choose", "MAX_BO_DIM", "MAX_BO_BUDGET"]

MAX_BO_DIM = 30
MAX_BO_BUDGET = 400


@dataclass(frozen=True)
class Choice:
    optimizer: str
    options: dict[str, Any]
    reason: str

    def record(self) -> dict[str, Any]:
        return {"optimizer": self.optimizer, "options": self.options, "reason": self.reason}


def choose(*, dim: int, budget: int, metric: str, differentiable: bool) -> Choice:
    """The optimiser for a run of ``budget`` evaluations over ``dim`` parameters;
    ``differentiable``: the environment gives gradients (and ``metric`` has them)."""
    from ..semantics import METRICS

    grads = differentiable and METRICS[metric].differentiable
    if dim > MAX_BO_DIM:
        if grads:
            return Choice("gradient", {}, f"{dim} parameters (more than {MAX_BO_DIM}) and "
                                          f"gradients through the environment and {metric}")
        return Choice("cma", {"sigma0": 0.05, "popsize": 4},
                      f"{dim} parameters: more than a GP learns from in {budget} "
                      f"evaluations (more than {MAX_BO_DIM})")
    if budget > MAX_BO_BUDGET:
        return Choice("cma", {"sigma0": 0.05, "popsize": 4},
                      f"{budget} evaluations: more than BO's cubic cost affords "
                      f"(more than {MAX_BO_BUDGET})")
    return Choice("tbo", {}, f"{dim} parameters and {budget} evaluations: trace composite BO "
                             "models what the formula reads")
