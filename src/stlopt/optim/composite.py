"""Composite (structure-aware) Bayesian optimisation: one GP per sub-formula.

A specification such as ``F[3,4] A & F[8,10] B & F[13,15] C`` is the AND of parts
that each depend on a few parameters and are far smoother than their AND, whose
minimum switches between them. So the model is one GP per part's robustness value
(the top-level conjuncts or disjuncts, as the metric evaluates them:
`semantics.evaluator.robustness_parts`), and the acquisition is the expected
improvement of the parts composed by the chosen metric's own AND / OR
(`combine_parts`), estimated over quasi-Monte Carlo samples of the parts' posteriors
(`acquisition.CompositeLogEI`; Astudillo and Frazier's EI-CF). The metric then
decides how the parts are combined: min for space, a soft-min for smooth, and so on.
A formula with one part is plain BO with a Monte Carlo acquisition.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .acquisition import CompositeLogEI, normal_base_samples
from .bo import BayesOpt
from .gp import GP

__all__ = ["CompositeBO"]


class CompositeBO(BayesOpt):
    name = "cbo"
    needs_parts = True

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None, n_init: int = 5,
                 num_restarts: int = 3, raw_samples: int = 128, local_samples: int = 1024,
                 mc_samples: int = 128, batch: int = 1, warm_start: bool = True) -> None:
        super().__init__(dim, seed=seed, x0=x0, n_init=n_init, num_restarts=num_restarts,
                         raw_samples=raw_samples, local_samples=local_samples, batch=batch,
                         warm_start=warm_start)
        self.mc_samples = mc_samples
        self.P: list[np.ndarray] = []
        self.combine: Callable[[Any], Any] | None = None

    def compose(self, combine: Callable[[Any], Any]) -> None:
        """``combine(Z)``: the metric's AND / OR over the last axis of part samples."""
        self.combine = combine

    def tell(self, x: np.ndarray, y: float, grad: Any = None,
             parts: Any = None) -> None:
        if parts is None:
            raise ValueError("cbo is told the value of every part (the run loop does it)")
        super().tell(x, y)
        self.P.append(np.asarray(parts, dtype=float).reshape(-1))

    def outcomes(self) -> np.ndarray:
        return np.array(self.P)

    def _values(self, Y: np.ndarray) -> np.ndarray:
        return np.asarray(self._combine()(Y), dtype=float)

    def _combine(self) -> Callable[[Any], Any]:
        if self.combine is None:
            raise RuntimeError("cbo: compose() was not called (the run loop does it)")
        return self.combine

    def acquisition(self, gps: list[GP], best: float, rng: np.random.Generator) -> Any:
        base = normal_base_samples(self.mc_samples, len(gps), int(rng.integers(2**31)))
        # the softplus temperature: small beside the composed value's spread
        values = self._values(self.outcomes())
        tau = 1e-3 * max(float(np.std(values)), 1e-9)
        return CompositeLogEI(gps, self._combine(), best, base, tau)
