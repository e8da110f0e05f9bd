"""Random search on a scrambled Sobol sequence: the baseline every table includes.

The first point is the start point (the task's nominal parameters) when one is
given, as for bo, cbo and the Optuna samplers (CMA-ES centres its first generation
there), so that a run is judged from the task as written.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from scipy.stats import qmc

from .base import OptimizerBase

__all__ = ["RandomSearch"]


class RandomSearch(OptimizerBase):
    name = "random"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 include_start: bool = True) -> None:
        super().__init__(dim, seed=seed, x0=x0)
        self.sobol = qmc.Sobol(dim, scramble=True, seed=seed)
        self.pending_start = include_start and self.x0 is not None

    def ask(self) -> np.ndarray:
        if self.pending_start:
            self.pending_start = False
            assert self.x0 is not None
            return self.x0.copy()
        with warnings.catch_warnings():  # one point at a time is how random search asks
            warnings.simplefilter("ignore", UserWarning)
            return self.sobol.random(1)[0]

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        pass
