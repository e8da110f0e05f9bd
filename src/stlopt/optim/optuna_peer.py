"""Optuna's samplers as stlopt optimisers: the peers a user would try first.

Optuna's ask-and-tell interface maps one to one onto stlopt's: `ask` opens a trial
and samples every unit-box coordinate with ``suggest_float``, `tell` closes it with
the value. So the peers run through the same run loop, store, resume and summary as
ours, seeded alike, on the same budget. The nominal parameters are enqueued as the
first trial (as our optimisers start from them). ``tpe``: the Tree-structured Parzen
Estimator (multivariate, Optuna's recommended form for correlated parameters);
``gp``: Optuna's own Gaussian-process sampler (log EI).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from .base import OptimizerBase

__all__ = ["OptunaSampler", "OptunaTPE", "OptunaGP"]


class OptunaSampler(OptimizerBase):
    name = "optuna"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 sampler: str = "tpe", n_startup: int = 9) -> None:
        import optuna

        super().__init__(dim, seed=seed, x0=x0)
        optuna.logging.set_verbosity(logging.WARNING)
        if sampler == "tpe":
            s: Any = optuna.samplers.TPESampler(seed=seed, multivariate=True,
                                                n_startup_trials=n_startup)
        else:
            s = optuna.samplers.GPSampler(seed=seed, n_startup_trials=n_startup)
        self.study = optuna.create_study(direction="maximize", sampler=s)
        self.names = [f"u{i}" for i in range(dim)]
        if self.x0 is not None:
            self.study.enqueue_trial(dict(zip(self.names, map(float, self.x0), strict=True)))
        self._open: list[tuple[Any, np.ndarray]] = []

    def ask(self) -> np.ndarray:
        trial = self.study.ask()
        x = np.array([trial.suggest_float(n, 0.0, 1.0) for n in self.names])
        self._open.append((trial, x))
        return x

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        for i, (trial, asked) in enumerate(self._open):
            if np.array_equal(asked, x):
                self.study.tell(trial, float(y))
                del self._open[i]
                return
        raise ValueError("optuna: told a point that was not asked")


class OptunaTPE(OptunaSampler):
    name = "optuna-tpe"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 n_startup: int = 9) -> None:
        super().__init__(dim, seed=seed, x0=x0, sampler="tpe", n_startup=n_startup)


class OptunaGP(OptunaSampler):
    name = "optuna-gp"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 n_startup: int = 9) -> None:
        super().__init__(dim, seed=seed, x0=x0, sampler="gp", n_startup=n_startup)
