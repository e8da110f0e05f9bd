"""Multi-start gradient ascent, every start in one torch batch.

The ``gradient`` optimiser of the run loop follows one start and scores every metric at
every step, which is what a study compares. A trajectory optimiser on a differentiable
environment wants the other trade: many starts at once (one batched episode per step
for all of them), each leaving the batch at its first satisfying iterate. On stlpy's
scenarios this is the solver that is compared with stlpy's own (docs/stlpy.md).

Each start is Adam on the task's unit box, the metric's gradient through the batched
environment, steps projected back into the box; the iterate kept per start is the one
with the greatest space robustness (the Boolean verdict's sign). Start ``i`` is the
same point whatever ``starts`` is (a generator seeded by ``(seed, i)``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import Error

if TYPE_CHECKING:
    from ..tasks.task import Task

__all__ = ["MultistartError", "MultistartResult", "multistart_adam", "start_point"]


class MultistartError(Error, ValueError):
    """A multi-start run that cannot be made as asked (metric, environment, numbers)."""


@dataclass(frozen=True)
class MultistartResult:
    params: np.ndarray  # starts x P: each start's best iterate (physical units)
    robustness: np.ndarray  # its space robustness, scored on the task's environment
    satisfied: np.ndarray  # whether it satisfies the specification (Boolean semantics)
    steps: np.ndarray  # gradient steps each start took (to its first success, or all)
    wall_time: float  # seconds for the batch, scoring of the results excluded

    @property
    def success_rate(self) -> float:
        """The share of starts that end satisfying."""
        return float(np.mean(self.satisfied))


def start_point(i: int, dim: int, seed: int = 0) -> np.ndarray:
    """Start ``i`` of ``dim`` parameters: a point of the unit box, the same for every
    solver that is compared from these starts."""
    return np.random.default_rng([seed, i]).uniform(size=dim)


def multistart_adam(task: Task, metric: str = "space", *, starts: int = 20, steps: int = 200,
                    lr: float = 0.02, stop_at_success: bool = True, seed: int = 0,
                    env: str | None = None) -> MultistartResult:
    """Adam from ``starts`` points of the unit box at once on ``task``'s differentiable
    environment (``env``, default the task's), maximising ``metric``; a start stops at
    its first satisfying iterate when ``stop_at_success``. The metric's parameters
    are the task's."""
    from ..semantics import METRICS, robustness, satisfied
    from ..study.loop import one_thread
    from ..trace import Trace

    if metric not in METRICS:
        METRICS[metric]  # raises, naming the metrics
    if not METRICS[metric].differentiable:
        raise MultistartError(f"metric {metric!r} has no useful gradient; use one of "
                              f"{', '.join(METRICS.differentiable())}")
    for name, value, low in (("starts", starts, 1), ("steps", steps, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise MultistartError(f"{name} must be an integer >= {low}, got {value!r}")
    if isinstance(lr, bool) or not isinstance(lr, int | float) or not 0 < lr < float("inf"):
        raise MultistartError(f"lr must be a number > 0, got {lr!r}")
    name = env or task.environment
    if not task.env_info(name).differentiable:
        raise MultistartError(f"environment {name!r} is not differentiable (torch): "
                              "multi-start gradient ascent needs one that is")
    import torch

    with one_thread():
        tenv = task.make_env(name)
        params = dict(task.metric_params.get(metric, {}))
        lo = torch.tensor(task.lower, dtype=torch.float64)
        span = torch.tensor(task.upper - task.lower, dtype=torch.float64)
        X = torch.tensor(np.stack([start_point(i, task.dim, seed) for i in range(starts)]))
        m, v = torch.zeros_like(X), torch.zeros_like(X)
        active = np.ones(starts, dtype=bool)
        best = np.full(starts, -np.inf)
        best_x = X.clone()
        taken = np.zeros(starts, dtype=int)
        b1, b2 = 0.9, 0.999
        began = time.perf_counter()
        for k in range(1, steps + 1):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            x = X[idx].clone().requires_grad_(True)
            tr = tenv.run_batch(lo + x * span)
            robustness(task.formula, tr, metric, **params).sum().backward()
            with torch.no_grad():
                rows = {c: a.detach().numpy() for c, a in tr.channels.items()}
                space = np.asarray(robustness(task.formula, Trace(rows, dt=tr.dt,
                                                                  bounds=tr.bounds), "space"))
                better = space > best[idx]
                best[idx[better]] = space[better]
                best_x[idx[better]] = x.detach()[better]
                taken[idx] = k
                if stop_at_success:
                    active[idx[space > 0]] = False
                g = x.grad
                m[idx] = b1 * m[idx] + (1 - b1) * g
                v[idx] = b2 * v[idx] + (1 - b2) * g * g
                mhat, vhat = m[idx] / (1 - b1**k), v[idx] / (1 - b2**k)
                X[idx] = torch.clamp(x.detach() + lr * mhat / (vhat.sqrt() + 1e-8), 0.0, 1.0)
        wall = time.perf_counter() - began
        P = np.stack([task.from_unit(best_x[i].numpy()) for i in range(starts)])
        traces = [tenv.run(p) for p in P]
        rho = np.array([float(robustness(task.formula, t, "space")) for t in traces])
        ok = np.array([bool(satisfied(task.formula, t)) for t in traces])
    return MultistartResult(P, rho, ok, taken, wall)
