"""Gradient ascent (Adam) through a differentiable environment.

Only for metrics with gradients (space, lse, smooth, agm, new; time and avg are
piecewise constant or not differentiable in their window) on an environment that
runs on torch (planar). The run loop evaluates the value and its gradient with
respect to the unit-box point and passes both to ``tell``; steps are projected back
into the box.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import OptimizerBase

__all__ = ["Adam"]


class Adam(OptimizerBase):
    name = "gradient"
    needs_gradient = True

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None, lr: float = 0.02,
                 beta1: float = 0.9, beta2: float = 0.999) -> None:
        super().__init__(dim, seed=seed, x0=x0)
        rng = np.random.default_rng(seed)
        self.x = self.x0.copy() if self.x0 is not None else rng.uniform(size=dim)
        self.lr, self.b1, self.b2 = lr, beta1, beta2
        self.m = np.zeros(dim)
        self.v = np.zeros(dim)
        self.t = 0
        self.last_grad_norm = float("nan")

    def ask(self) -> np.ndarray:
        return self.x.copy()

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        if grad is None:
            raise ValueError("the gradient optimiser needs grad= in tell()")
        g = np.asarray(grad, dtype=float)
        self.last_grad_norm = float(np.linalg.norm(g))
        self.t += 1
        self.m = self.b1 * self.m + (1 - self.b1) * g
        self.v = self.b2 * self.v + (1 - self.b2) * g * g
        mhat = self.m / (1 - self.b1**self.t)
        vhat = self.v / (1 - self.b2**self.t)
        self.x = np.clip(np.asarray(x) + self.lr * mhat / (np.sqrt(vhat) + 1e-8), 0.0, 1.0)

    def stop(self) -> dict[str, Any]:
        return {"vanishing_gradient": self.last_grad_norm} if self.last_grad_norm == 0 else {}
