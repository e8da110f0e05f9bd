"""Ax's Bayesian optimisation (Meta; BoTorch underneath) as an stlopt optimiser.

Through Ax's ``Client`` API, the one its documentation starts from: the unit-box
floats ``u0 ..`` as ``RangeParameterConfig``s, the objective ``value`` MAXIMISED
(Ax's objective string without a minus sign), and Ax's default generation strategy
(``configure_generation_strategy()``'s "fast": a Sobol initialisation, the centre
included, then a GP with log EI chosen for the search space). Ask / tell: ``ask``
is ``get_next_trials(max_trials=1)``, ``tell`` is ``complete_trial`` with the value.
The nominal parameters are attached as the first trial, which Ax counts in its
initialisation. Seeding: the Client's ``random_seed`` (Ax seeds Sobol and the
acquisition's optimisation from it).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from .base import OptimizerBase
from .peers import require

__all__ = ["AxPeer"]


class AxPeer(OptimizerBase):
    name = "ax"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None) -> None:
        client_mod = require("ax.api.client", "ax")
        configs = require("ax.api.configs", "ax")
        super().__init__(dim, seed=seed, x0=x0)
        for name in list(logging.root.manager.loggerDict):  # INFO lines per trial otherwise
            if name.split(".")[0] == "ax":  # each of Ax's loggers has its own level
                logging.getLogger(name).setLevel(logging.WARNING)
        self.names = [f"u{i}" for i in range(self.dim)]
        self.client = client_mod.Client(random_seed=self.seed)
        self.client.configure_experiment(
            parameters=[configs.RangeParameterConfig(name=n, parameter_type="float",
                                                     bounds=(0.0, 1.0))
                        for n in self.names], name="stlopt")
        self.client.configure_optimization(objective="value")
        self._open: list[tuple[int, np.ndarray]] = []
        self._nominal_pending = self.x0 is not None

    def ask(self) -> np.ndarray:
        if self._nominal_pending:
            self._nominal_pending = False
            x = self.x0.copy()
            index = self.client.attach_trial(dict(zip(self.names, map(float, x),
                                                      strict=True)))
        else:
            ((index, params),) = self.client.get_next_trials(max_trials=1).items()
            x = np.clip(np.array([float(params[n]) for n in self.names]), 0.0, 1.0)
        self._open.append((index, x))
        return x

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        for i, (index, asked) in enumerate(self._open):
            if np.array_equal(asked, x):
                self.client.complete_trial(trial_index=index, raw_data={"value": float(y)})
                del self._open[i]
                return
        raise ValueError("ax: told a point that was not asked")
