"""HEBO (Huawei Noah's Ark; winner of the NeurIPS 2020 black-box optimisation
challenge) as an stlopt optimiser.

Ask / tell map onto HEBO's suggest / observe: ``ask`` returns HEBO's one suggestion
(a DataFrame row of the unit-box coordinates ``u0 ..``), ``tell`` observes it with
the NEGATED value (HEBO minimises). The nominal parameters are the first point asked
and are observed like any other, so they count in HEBO's initial design (1 + d
scrambled Sobol points), then HEBO's GP (power-transformed outputs, input warping)
with the MACE acquisition (a Pareto front of EI, PI and UCB searched by NSGA-II).

Seeding: ``scramble_seed`` for the Sobol design; the GP fit (torch), NSGA-II and the
pick from the Pareto front draw from the global NumPy and torch generators, which
are seeded from (seed, number of observations) for each suggestion and restored
after, and NSGA-II (pymoo) is given that seed, so a run is reproducible and a resumed
run replays the same points.
``acq_iters`` (NSGA-II generations, 100 in HEBO) exists only to shorten tests.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from .base import OptimizerBase
from .peers import require

__all__ = ["HEBOPeer"]


class HEBOPeer(OptimizerBase):
    name = "hebo"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 acq_iters: int = 100) -> None:
        hebo_mod = require("hebo.optimizers.hebo", "hebo")
        self._evolution = require("hebo.acq_optimizers.evolution_optimizer", "hebo")
        space_mod = require("hebo.design_space.design_space", "hebo")
        super().__init__(dim, seed=seed, x0=x0)
        self._module = hebo_mod
        self.names = [f"u{i}" for i in range(self.dim)]
        space = space_mod.DesignSpace().parse(
            [{"name": n, "type": "num", "lb": 0.0, "ub": 1.0} for n in self.names])
        self.opt = hebo_mod.HEBO(space, scramble_seed=self.seed)
        self.acq_iters = int(acq_iters)
        self._open: list[np.ndarray] = []
        self.told = 0

    def ask(self) -> np.ndarray:
        if self.x0 is not None and self.told == 0 and not self._open:
            x = self.x0.copy()
        else:
            with self._seeded() as s, self._acq_search(s):
                rec = self.opt.suggest(n_suggestions=1)
            x = np.clip(rec[self.names].to_numpy(dtype=float)[0], 0.0, 1.0)
        self._open.append(x)
        return x

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        import pandas as pd

        for i, asked in enumerate(self._open):
            if np.array_equal(asked, x):
                self.opt.observe(pd.DataFrame([x], columns=self.names),
                                 np.array([[-float(y)]]))
                del self._open[i]
                self.told += 1
                return
        raise ValueError("hebo: told a point that was not asked")

    @contextlib.contextmanager
    def _seeded(self) -> Iterator[int]:
        import torch

        state = np.random.get_state()
        s = (self.seed * 1_000_003 + self.told) % 2**32
        try:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(s)
                np.random.seed(s)
                yield s
        finally:
            np.random.set_state(state)

    @contextlib.contextmanager
    def _acq_search(self, seed: int) -> Iterator[None]:
        """HEBO's NSGA-II search of MACE: pymoo >= 0.6.1 draws from a fresh
        ``default_rng(None)`` unless ``minimize`` is given a seed, which HEBO does not
        give; and ``HEBO.suggest`` builds ``EvolutionOpt(..., iters=100)``. Both are
        swapped in for the one suggestion."""
        evolution_opt, minimize = self._module.EvolutionOpt, self._evolution.minimize
        iters = self.acq_iters

        def seeded_minimize(*args: Any, **kwargs: Any) -> Any:
            return minimize(*args, **{**kwargs, "seed": seed})

        def evolution(*args: Any, **kwargs: Any) -> Any:
            return evolution_opt(*args, **{**kwargs, "iters": iters})

        self._evolution.minimize = seeded_minimize
        self._module.EvolutionOpt = evolution
        try:
            yield
        finally:
            self._evolution.minimize = minimize
            self._module.EvolutionOpt = evolution_opt
