"""Bayesian optimisation with BoTorch (``bo-botorch``): the implementation ``bo`` replaced.

Kept as a reference and for continuity with the paper's setup (and with this
project's earlier tables): the same model and acquisition as ``bo``, but fitted and
maximised by BoTorch, at 0.3-0.7 s per suggestion where ``bo`` takes ~0.03 s.

A `SingleTaskGP` on the unit box with standardised outcomes, refitted (marginal
likelihood) after every observation; the acquisition is `LogExpectedImprovement`
(default) or `qLogNoisyExpectedImprovement`, maximised by `optimize_acqf` with
random restarts; one suggestion per step. The initial design is the start point
(the task's nominal parameters) plus scrambled Sobol points, ``n_init`` in all (9 by
default). Seeded: the Sobol design and torch's generator for the restarts.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from scipy.stats import qmc

from .base import OptimizerBase

__all__ = ["BoTorchBO"]


class BoTorchBO(OptimizerBase):
    name = "bo-botorch"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None, n_init: int = 9,
                 acquisition: str = "logei", num_restarts: int = 8, raw_samples: int = 256
                 ) -> None:
        super().__init__(dim, seed=seed, x0=x0)
        import botorch  # noqa: F401 - fail at the start of a run, not at its 10th step
        sobol = qmc.Sobol(dim, scramble=True, seed=seed)
        n_sobol = n_init - (1 if self.x0 is not None else 0)
        design = [self.x0] if self.x0 is not None else []
        if n_sobol > 0:
            with warnings.catch_warnings():  # a design of 8 (not a power of 2) is deliberate
                warnings.simplefilter("ignore", UserWarning)
                design += list(sobol.random(n_sobol))
        self.initial = [np.asarray(x, dtype=float) for x in design]
        self.acquisition = acquisition
        self.num_restarts, self.raw_samples = num_restarts, raw_samples
        self.X: list[np.ndarray] = []
        self.Y: list[float] = []
        self.model: Any = None
        self.fit_failures = 0

    def ask(self) -> np.ndarray:
        if len(self.X) < len(self.initial):
            return self.initial[len(self.X)].copy()
        return self._suggest()

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        self.X.append(np.asarray(x, dtype=float))
        self.Y.append(float(y))

    def stop(self) -> dict[str, Any]:
        return {"gp_fit_failures": self.fit_failures} if self.fit_failures else {}

    def fit(self) -> Any:
        """A `SingleTaskGP` on the observations so far (standardised), its
        hyperparameters fitted by marginal likelihood; a failed fit keeps its start
        values and is counted."""
        import torch
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from botorch.models.transforms.outcome import Standardize
        from gpytorch.mlls import ExactMarginalLogLikelihood

        X = torch.tensor(np.array(self.X), dtype=torch.float64)
        Yt = torch.tensor(np.array(self.Y)[:, None], dtype=torch.float64)
        model = SingleTaskGP(X, Yt, outcome_transform=Standardize(m=1))
        mll = ExactMarginalLogLikelihood(model.likelihood, model)
        failure = None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # gpytorch's numerical chatter
            try:
                fit_gpytorch_mll(mll)
            except Exception as exc:  # the GP keeps its start hyperparameters
                failure = exc
        if failure is not None:
            self.fit_failures += 1
            warnings.warn(f"{self.name}: fitting the GP failed at {len(self.X)} observations "
                          f"({failure}); using the prior hyperparameters", RuntimeWarning,
                          stacklevel=3)
        self.model = model
        return model

    def _suggest(self) -> np.ndarray:
        import torch
        from botorch.acquisition import LogExpectedImprovement, qLogNoisyExpectedImprovement

        torch.manual_seed(self.seed * 100_003 + len(self.X))
        model = self.fit()
        X = torch.tensor(np.array(self.X), dtype=torch.float64)
        if self.acquisition == "logei":
            acq = LogExpectedImprovement(model, best_f=max(self.Y))
        else:
            acq = qLogNoisyExpectedImprovement(model, X_baseline=X)
        return self._maximize(acq)

    def _maximize(self, acq: Any) -> np.ndarray:
        """The acquisition's maximiser on the unit box (random restarts)."""
        import torch
        from botorch.optim import optimize_acqf

        bounds = torch.stack([torch.zeros(self.dim), torch.ones(self.dim)]).double()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cand, _ = optimize_acqf(acq, bounds=bounds, q=1, num_restarts=self.num_restarts,
                                    raw_samples=self.raw_samples)
        return cand[0].detach().numpy().clip(0.0, 1.0)
