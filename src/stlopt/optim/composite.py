"""Composite (structure-aware) Bayesian optimisation: one GP output per sub-formula.

A specification such as ``F[3,4] A & F[8,10] B & F[13,15] C`` is the AND of parts
that each depend on a few parameters and are far smoother than their AND, whose
minimum switches between them. So the model is a multi-output GP over the parts'
robustness values (the top-level conjuncts or disjuncts, as the metric evaluates
them: `semantics.evaluator.robustness_parts`), and the acquisition composes sampled
parts through the chosen metric's own AND / OR (`combine_parts`) inside a Monte
Carlo expected improvement (BoTorch's composite objectives: a `GenericMCObjective`
over a multi-output model, with `qLogNoisyExpectedImprovement`). The metric then
decides how the parts are combined: min for space, a soft-min for smooth, and so on.
A formula with one part is plain BO with a Monte Carlo acquisition.

Fitting is warm-started: each GP fit starts from the previous fit's hyperparameters,
which cuts the optimiser's iterations once the model has settled.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .bo import BayesOpt

__all__ = ["CompositeBO"]


class CompositeBO(BayesOpt):
    name = "cbo"
    needs_parts = True

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None, n_init: int = 9,
                 num_restarts: int = 4, raw_samples: int = 128, mc_samples: int = 128,
                 warm_start: bool = True) -> None:
        super().__init__(dim, seed=seed, x0=x0, n_init=n_init, acquisition="qlognei",
                         num_restarts=num_restarts, raw_samples=raw_samples)
        self.mc_samples, self.warm_start = mc_samples, warm_start
        self.P: list[np.ndarray] = []
        self.combine: Callable[[Any], Any] | None = None
        self._state: dict[str, Any] | None = None

    def compose(self, combine: Callable[[Any], Any]) -> None:
        """``combine(Z)``: the metric's AND / OR over the last axis of part samples."""
        self.combine = combine

    def tell(self, x: np.ndarray, y: float, grad: Any = None,
             parts: Any = None) -> None:
        if parts is None:
            raise ValueError("cbo is told the value of every part (the run loop does it)")
        super().tell(x, y)
        self.P.append(np.asarray(parts, dtype=float).reshape(-1))

    def fit(self) -> Any:
        state = self._state if self.warm_start else None
        model = self._fit_gp(np.array(self.P), state)
        # the hyperparameters only: the training data and the outcome transform's
        # statistics are the next fit's own
        self._state = {k: v.detach().clone() for k, v in model.state_dict().items()
                       if "raw_" in k or k.endswith("constant")}
        return model

    def _suggest(self) -> np.ndarray:
        import torch
        from botorch.acquisition import qLogNoisyExpectedImprovement
        from botorch.acquisition.objective import GenericMCObjective
        from botorch.sampling import SobolQMCNormalSampler

        if self.combine is None:
            raise RuntimeError("cbo: compose() was not called (the run loop does it)")
        torch.manual_seed(self.seed * 100_003 + len(self.X))
        model = self.fit()
        X = torch.tensor(np.array(self.X), dtype=torch.float64)
        combine = self.combine
        objective = GenericMCObjective(lambda Z, X=None: combine(Z))
        sampler = SobolQMCNormalSampler(torch.Size([self.mc_samples]),
                                        seed=self.seed * 7 + len(self.X))
        acq = qLogNoisyExpectedImprovement(model, X_baseline=X, objective=objective,
                                           sampler=sampler, prune_baseline=True)
        return self._maximize(acq)
