"""Nevergrad's NGOpt as an stlopt optimiser.

NGOpt is Nevergrad's "wizard": from the dimension, the budget and the number of
workers it picks an algorithm (for 4-12 bounded parameters and 60 evaluations,
typically Cobyla, a metamodel or a CMA variant) and so is what a Nevergrad user runs
without tuning. Ask / tell map one to one: ``ask`` returns the value of a candidate
of a bounded ``ng.p.Array`` on the unit box, ``tell`` gives it back with the NEGATED
value (Nevergrad minimises a loss; stlopt maximises robustness). Seeding: the
parametrisation's random state, from which every sub-optimiser NGOpt builds draws.
The nominal parameters are both the array's ``init`` and ``suggest``-ed, so they are
the first point asked. ``budget`` is passed because NGOpt chooses by it.

Some algorithms NGOpt picks (Cobyla, via SciPy) run in a thread that Nevergrad feeds
through queues; it would keep the interpreter alive after the run, so those threads
are stopped once the budget is told and when the optimiser is dropped.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .base import OptimizerBase
from .peers import require

__all__ = ["NGOptPeer"]


class NGOptPeer(OptimizerBase):
    name = "ngopt"

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None,
                 budget: int = 60) -> None:
        ng = require("nevergrad", "ngopt")
        super().__init__(dim, seed=seed, x0=x0)
        self.budget = int(budget)
        init = self.x0 if self.x0 is not None else np.full(self.dim, 0.5)
        param = ng.p.Array(init=init, lower=0.0, upper=1.0)
        param.random_state = np.random.RandomState(self.seed)
        self.opt = ng.optimizers.NGOpt(parametrization=param, budget=self.budget,
                                       num_workers=1)
        if self.x0 is not None:
            self.opt.suggest(self.x0)
        self._ng_optimizer = ng.optimizers.base.Optimizer  # for the walk at shutdown
        self._open: list[tuple[Any, np.ndarray]] = []
        self.told = 0

    def ask(self) -> np.ndarray:
        with warnings.catch_warnings():  # "converged, returning random points" etc.
            warnings.simplefilter("ignore")
            cand = self.opt.ask()
        x = np.clip(np.asarray(cand.value, dtype=float).reshape(self.dim), 0.0, 1.0)
        self._open.append((cand, x))
        return x

    def tell(self, x: np.ndarray, y: float, grad: Any = None) -> None:
        for i, (cand, asked) in enumerate(self._open):
            if np.array_equal(asked, x):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    self.opt.tell(cand, -float(y))
                del self._open[i]
                self.told += 1
                if self.told >= self.budget:
                    self.close()
                return
        raise ValueError("ngopt: told a point that was not asked")

    def stop(self) -> dict[str, Any]:
        inner = getattr(self.opt, "optim", self.opt)  # the algorithm NGOpt chose
        return {"ngopt": str(getattr(inner, "name", type(inner).__name__))}

    def close(self) -> None:
        """Stop the threads of recast (thread-fed) algorithms inside NGOpt."""
        _stop_recasts(self.opt, self._ng_optimizer, set())

    def __del__(self) -> None:
        if "opt" in self.__dict__:
            _stop_recasts(self.opt, self._ng_optimizer, set())


def _stop_recasts(obj: Any, kind: type, seen: set[int]) -> None:
    """Walk NGOpt's tree of optimisers (wrappers, portfolios, chains) and stop every
    messaging thread; only attributes that are optimisers or lists of them."""
    if id(obj) in seen:
        return
    seen.add(id(obj))
    thread = getattr(obj, "_messaging_thread", None)
    if thread is not None:
        thread.stop()
    for value in list(vars(obj).values()):
        items = value if isinstance(value, list | tuple) else [value]
        for item in items:
            if isinstance(item, kind):
                _stop_recasts(item, kind, seen)
