"""Bayesian optimisation: a GP on the unit box, log expected improvement.

The model is BoTorch's default GP, computed in NumPy (`gp.py`: the same kernel,
priors and maximum a posteriori fit, ~20x faster at these sizes), refitted after
every observation from the previous fit's hyperparameters. The acquisition is log
EI, maximised over Sobol candidates and perturbations of the best observations, the
best few polished by L-BFGS-B (`acquisition.maximize`). The initial design is the
start point (the task's nominal parameters) plus scrambled Sobol points, ``n_init``
in all (5 by default). Seeded: the design and every suggestion's candidates.
``bo-botorch`` is the BoTorch implementation this replaced, kept for comparison.

`ask_batch(q)` returns ``q`` points by the kriging believer: each point after the
first is chosen as if the ones before it had returned the GP's mean, so that a
slow simulator can evaluate them in parallel.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from scipy.stats import qmc

from .acquisition import log_ei, maximize
from .base import OptimizerBase
from .gp import GP, fit_gp

__all__ = ["BayesOpt"]


class BayesOpt(OptimizerBase):
    name = "bo"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None, n_init: int = 5,
                 num_restarts: int = 3, raw_samples: int = 128, local_samples: int = 1024,
                 batch: int = 1, warm_start: bool = True) -> None:
        super().__init__(dim, seed=seed, x0=x0)
        n_sobol = n_init - (1 if self.x0 is not None else 0)
        design = [self.x0] if self.x0 is not None else []
        if n_sobol > 0:
            with warnings.catch_warnings():  # a design of 8 (not a power of 2) is deliberate
                warnings.simplefilter("ignore", UserWarning)
                design += list(qmc.Sobol(dim, scramble=True, seed=seed).random(n_sobol))
        self.initial = [np.asarray(x, dtype=float) for x in design]
        self.num_restarts, self.raw_samples = num_restarts, raw_samples
        self.local_samples, self.batch, self.warm_start = local_samples, batch, warm_start
        self.X: list[np.ndarray] = []
        self.Y: list[float] = []
        self._theta: list[np.ndarray | None] = []  # the last fit's hyperparameters per output
        self._pending: list[np.ndarray] = []

    # ask / tell -------------------------------------------------------------------
    def ask(self) -> np.ndarray:
        if not self._pending:
            self._pending = list(self._propose(1))
        return self._pending.pop(0)

    def ask_batch(self, q: int | None = None) -> np.ndarray:
        """``q`` points to evaluate together (the ``batch`` option by default)."""
        q = self.batch if q is None else int(q)
        if q < 1:
            raise ValueError(f"{self.name}: a batch has at least 1 point, got {q}")
        out = self._pending[:q]
        self._pending = self._pending[q:]
        if len(out) < q:
            out += list(self._propose(q - len(out)))
        return np.vstack(out)

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        self.X.append(np.asarray(x, dtype=float))
        self.Y.append(float(y))

    # the model ----------------------------------------------------------------------
    def outcomes(self) -> np.ndarray:
        """The ``n x m`` outcomes the GPs model (here the value: m = 1)."""
        return np.array(self.Y)[:, None]

    def fit(self, X: np.ndarray | None = None, Y: np.ndarray | None = None) -> list[GP]:
        """One GP per outcome column on the observations so far (the report's Fig. 3
        uses it too), each warm-started from its previous fit."""
        X = np.array(self.X) if X is None else X
        Y = self.outcomes() if Y is None else Y
        if len(self._theta) != Y.shape[1]:
            self._theta = [None] * Y.shape[1]
        gps = []
        for k in range(Y.shape[1]):
            start = self._theta[k] if self.warm_start else None
            gp = fit_gp(X, Y[:, k], start=start)
            self._theta[k] = gp.theta
            gps.append(gp)
        return gps

    def acquisition(self, gps: list[GP], best: float, rng: np.random.Generator) -> Any:
        (gp,) = gps
        return lambda Xc: log_ei(gp, Xc, best)

    def _propose(self, q: int) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        n_seen = len(self.X)
        while len(out) < q and n_seen + len(out) < len(self.initial):
            out.append(self.initial[n_seen + len(out)].copy())
        if len(out) == q:
            return out
        rng = np.random.default_rng([self.seed, n_seen])
        if n_seen == 0:  # nothing to model yet: more of the design
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                more = qmc.Sobol(self.dim, scramble=True, seed=rng).random(q - len(out))
            return out + list(more)
        X, Y = np.array(self.X), self.outcomes()
        for x in out:  # initial points still pending: believed at the model's mean
            X, Y = self._believe(X, Y, x)
        while len(out) < q:
            gps = self.fit(X, Y)
            values = self._values(Y)
            acq = self.acquisition(gps, float(values.max()), rng)
            x = maximize(acq, self.dim, rng=rng, X=X, Y=values, n_raw=self.raw_samples,
                         n_local=self.local_samples, restarts=self.num_restarts)
            out.append(x)
            if len(out) < q:
                X, Y = self._believe(X, Y, x, gps)
        return out

    def _values(self, Y: np.ndarray) -> np.ndarray:
        """The objective's value of each outcome row."""
        return Y[:, 0]

    def _believe(self, X: np.ndarray, Y: np.ndarray, x: np.ndarray,
                 gps: list[GP] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(X, Y)`` with ``x`` added at the GPs' posterior mean (kriging believer)."""
        gps = self.fit(X, Y) if gps is None else gps
        row = np.array([float(gp.predict(x[None, :])[0][0]) for gp in gps])
        return np.vstack([X, x]), np.vstack([Y, row])
