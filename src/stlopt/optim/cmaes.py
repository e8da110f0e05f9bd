"""CMA-ES through pycma (Hansen's reference implementation).

Started at the start point (the task's nominal parameters on the unit box) with
step size ``sigma0`` (0.2 of the box by default) and pycma's default population
(10 for 9 parameters); the box is handled by pycma's bound handling. One point per
``ask``; a generation is told to pycma when all of it has been evaluated.
pycma minimises, so it is told ``-y``. pycma cannot run in one dimension, so a
one-parameter task is searched in two with the second coordinate free: the
objective ignores it, and only the first is asked.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .base import OptimizerBase

__all__ = ["CMAES"]


class CMAES(OptimizerBase):
    name = "cma"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 sigma0: float = 0.2, popsize: int | None = None) -> None:
        import cma

        super().__init__(dim, seed=seed, x0=x0)
        start = self.x0 if self.x0 is not None else np.full(dim, 0.5)
        if dim == 1:
            start = np.array([float(start[0]), 0.5])
        opts: dict[str, Any] = {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9,
                                "verb_log": 0, "verb_disp": 0}
        if popsize is not None:
            opts["popsize"] = popsize
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es = cma.CMAEvolutionStrategy(start, sigma0, opts)
        self.popsize = self.es.popsize
        self._generation: list[np.ndarray] = []
        self._asked = 0
        self._told: dict[int, float] = {}

    def _new_generation(self) -> None:
        self._generation = [np.asarray(x, dtype=float) for x in self.es.ask()]
        self._asked = 0
        self._told = {}

    def ask(self) -> np.ndarray:
        if self._asked >= len(self._generation):
            if self._generation and len(self._told) < len(self._generation):
                raise RuntimeError("cma: tell every point of a generation before asking more")
            self._new_generation()
        x = self._generation[self._asked]
        self._asked += 1
        return np.clip(x, 0.0, 1.0)[: self.dim]

    def ask_batch(self) -> np.ndarray:
        """The rest of the current generation (a new one if it is complete)."""
        first = self.ask()
        rest = [self.ask() for _ in range(len(self._generation) - self._asked)]
        return np.vstack([first, *rest])

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        for i, g in enumerate(self._generation):
            if i not in self._told and np.allclose(np.clip(g, 0, 1)[: self.dim], x, rtol=0,
                                                   atol=0):
                self._told[i] = float(y)
                break
        else:
            raise ValueError("cma: told a point that was not asked in this generation")
        if len(self._told) == len(self._generation):
            values = [-self._told[i] for i in range(len(self._generation))]
            self.es.tell(self._generation, values)

    def stop(self) -> dict[str, Any]:
        return dict(self.es.stop())
