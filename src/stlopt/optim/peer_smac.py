"""SMAC3's BlackBoxFacade as an stlopt optimiser.

The BlackBoxFacade is SMAC's configuration for low-dimensional continuous black
boxes on small budgets (a GP with a Matern kernel, EI, a scrambled Sobol initial
design); its HyperparameterOptimizationFacade (a random forest) is for mixed, larger
spaces, so it is not the peer here. Ask / tell map onto SMAC's own ``ask()`` /
``tell(TrialInfo, TrialValue)``: ``ask`` returns the trial's configuration of the
unit-box floats ``u0 ..``, ``tell`` reports the NEGATED value as its cost (SMAC
minimises). The nominal parameters are the initial design's ``additional_configs``,
moved to the front (SMAC appends them after its Sobol points), so they are the first
point asked. Seeding: the Scenario's seed (SMAC seeds its
generators from it). ``budget`` is the Scenario's ``n_trials``, which sizes the
initial design (at most a quarter of it); ``challengers`` (1000 in SMAC) exists only to
shorten tests: SMAC's pure-Python local search of EI costs seconds per point. SMAC
writes its run history to a temporary directory, removed with the optimiser.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any

import numpy as np

from .base import OptimizerBase
from .peers import require

__all__ = ["SMACPeer"]


def _never(config: Any, seed: int = 0) -> float:
    raise RuntimeError("smac: stlopt's run loop evaluates, not SMAC")


class SMACPeer(OptimizerBase):
    name = "smac"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 budget: int = 60, challengers: int = 1000) -> None:
        cs_mod = require("ConfigSpace", "smac")
        smac = require("smac", "smac")
        from smac.runhistory.dataclasses import TrialValue

        super().__init__(dim, seed=seed, x0=x0)
        self._value = TrialValue
        self.names = [f"u{i}" for i in range(self.dim)]
        cs = cs_mod.ConfigurationSpace(seed=self.seed)
        cs.add([cs_mod.Float(n, (0.0, 1.0)) for n in self.names])
        self._dir = tempfile.mkdtemp(prefix="stlopt-smac-")
        weakref.finalize(self, shutil.rmtree, self._dir, True)
        scenario = smac.Scenario(cs, deterministic=True, n_trials=int(budget),
                                 seed=self.seed, output_directory=Path(self._dir) / "run")
        extra = [] if self.x0 is None else [cs_mod.Configuration(
            cs, values=dict(zip(self.names, map(float, self.x0), strict=True)))]
        design = smac.BlackBoxFacade.get_initial_design(scenario, additional_configs=extra)
        sobol = design.select_configurations

        def nominal_first() -> list[Any]:  # SMAC appends additional configs after its own
            return extra + [c for c in sobol() if c not in extra]

        design.select_configurations = nominal_first  # type: ignore[method-assign]
        maximizer = smac.BlackBoxFacade.get_acquisition_maximizer(scenario,
                                                                  challengers=challengers)
        self.smac = smac.BlackBoxFacade(scenario, _never, initial_design=design,
                                        acquisition_maximizer=maximizer, overwrite=True,
                                        logging_level=40)
        self._open: list[tuple[Any, np.ndarray]] = []

    def ask(self) -> np.ndarray:
        info = self.smac.ask()
        x = np.clip(np.array([float(info.config[n]) for n in self.names]), 0.0, 1.0)
        self._open.append((info, x))
        return x

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        for i, (info, asked) in enumerate(self._open):
            if np.array_equal(asked, x):
                self.smac.tell(info, self._value(cost=-float(y)), save=False)
                del self._open[i]
                return
        raise ValueError("smac: told a point that was not asked")
