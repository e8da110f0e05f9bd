"""The `Optimizer` protocol: ask / tell on the unit box, seeded (pycma's shape).

An optimiser maximises. ``ask()`` returns one point of ``[0, 1]^d``, ``tell(x, y)``
reports its value; ``ask_batch()`` returns the points the algorithm would like
evaluated together (a CMA-ES generation, bo's and cbo's ``batch`` points; one point
elsewhere). ``stop()`` says why
it would stop (an empty dict while it wants to go on). Gradient-based optimisers set
``needs_gradient`` and receive ``grad`` (d/dx of the value on the unit box) in ``tell``;
``needs_parts`` ones the sub-formulas' values (``parts=``), ``needs_trace`` ones the
evaluation's trace (``trace=``, after ``compose_trace``).
The run loop, the study runner and the CLI use only these methods.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from ..errors import Error
from ..options import Param, resolve
from ..registry import Registry, load

__all__ = ["Optimizer", "OptimizerInfo", "OPTIMIZERS", "make_optimizer"]


@runtime_checkable
class Optimizer(Protocol):
    name: ClassVar[str]
    needs_gradient: ClassVar[bool]

    def ask(self) -> np.ndarray: ...

    def ask_batch(self) -> np.ndarray: ...

    def tell(self, x: np.ndarray, y: float, grad: np.ndarray | None = None) -> None: ...

    def stop(self) -> dict[str, object]: ...


class OptimizerBase:
    """Shared plumbing: dimension, seed, the start point, ``ask_batch`` of one."""

    name: ClassVar[str] = "?"
    needs_gradient: ClassVar[bool] = False
    needs_parts: ClassVar[bool] = False
    needs_trace: ClassVar[bool] = False

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None) -> None:
        self.dim = int(dim)
        self.seed = int(seed)
        self.x0 = None if x0 is None else np.clip(np.asarray(x0, dtype=float), 0.0, 1.0)

    def ask_batch(self) -> np.ndarray:
        return self.ask()[None, :]

    def stop(self) -> dict[str, object]:
        return {}


@dataclass(frozen=True)
class OptimizerInfo:
    name: str
    target: str | type[Optimizer]  # "module:Class", or the class itself (a plug-in's)
    summary: str
    option_specs: tuple[Param, ...] = ()
    needs_gradient: bool = False  # told d value / d x: a differentiable environment and metric
    needs_parts: bool = False  # told the sub-formulas' values too (composite BO)
    needs_trace: bool = False  # told each evaluation's trace, composed with the formula
    chooses: bool = False  # names no algorithm: the run chooses one (optimizer "auto")
    seeded: bool = True  # its points depend on the seed (False: deterministic from x0)

    @property
    def options(self) -> dict[str, object]:
        return {p.name: p.default for p in self.option_specs}

    def resolve_options(self, given: Mapping[str, object]) -> dict[str, object]:
        return resolve(f"optimizer {self.name!r}", self.option_specs, given)


class OptimizerChoiceError(Error, ValueError):
    """``make_optimizer("auto", ...)``: auto needs the run (budget, metric) to choose."""


class OptimizerRegistry(Registry[OptimizerInfo]):
    """Name to `OptimizerInfo`. Installed packages add optimisers through the
    ``stlopt.optimizers`` entry-point group (each entry point names an
    `OptimizerInfo`), which spawned study workers find too."""

    kind = "optimizer"
    group = "stlopt.optimizers"
    entry_type = OptimizerInfo


OPTIMIZERS = OptimizerRegistry()


def make_optimizer(name: str, dim: int, *, seed: int, x0: np.ndarray | None = None,
                   **options: object) -> Optimizer:
    """A fresh optimiser ``name`` on ``[0, 1]^dim`` with validated options."""
    info = OPTIMIZERS[name]
    if info.chooses:
        raise OptimizerChoiceError(
            f"optimizer {name!r} is chosen by the run from its budget and metric: pass it "
            "to stlopt.optimize / RunConfig, or name an algorithm here "
            "(stlopt.optim.auto.choose tells which one auto picks)")
    resolved = info.resolve_options(options)
    try:
        cls = load(info.target)
        return cls(dim, seed=seed, x0=x0, **resolved)
    except ModuleNotFoundError as exc:
        from ..extras import missing_extra

        raise missing_extra(exc, f"optimizer {name!r}") from None
