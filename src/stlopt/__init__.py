"""stlopt: Signal Temporal Logic robustness and STL-driven task optimisation.

The public surface is curated here; submodules are implementation detail.
"""

from . import stl  # noqa: F401 - stlopt.stl (stlopt.spec, its old name, loads on use)
from .errors import (
    Error,
    EvaluationError,
    HorizonError,
    SpecError,
    TraceError,
    UnknownChannelError,
    UnknownNameError,
)
from .semantics import METRICS, RobustnessSignal, robustness, satisfied
from .semantics.registry import ParameterError
from .stl import Formula, horizon, nnf, parse, to_text
from .trace import Trace, resample

__version__ = "0.2.0"

_LAZY = {  # imported on first use: `import stlopt` stays the evaluator's cost only
    "Task": ("stlopt.tasks.task", "Task"),
    "Parameter": ("stlopt.tasks.task", "Parameter"),
    "load_task": ("stlopt.tasks.files", "load_task"),
    "optimize": ("stlopt.api", "optimize"),
    "Waypoints": ("stlopt.tasks.parameterization", "Waypoints"),
    "Identity": ("stlopt.tasks.parameterization", "Identity"),
    "Monitor": ("stlopt.monitor", "Monitor"),
    "VectorMonitor": ("stlopt.monitor_vector", "VectorMonitor"),
    "STLReward": ("stlopt.gym_reward", "STLReward"),
    "STLVectorReward": ("stlopt.gym_vector_reward", "STLVectorReward"),
    "from_stlpy": ("stlopt.interop.stlpy", "from_stlpy"),
    "to_stlpy": ("stlopt.interop.stlpy", "to_stlpy"),
}


def __getattr__(name: str) -> object:
    if name == "spec":  # the deprecated alias of stlopt.stl: warns when loaded
        import importlib

        return importlib.import_module("stlopt.spec")
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'stlopt' has no attribute {name!r}")

__all__ = [
    "Error", "EvaluationError", "HorizonError", "ParameterError", "SpecError", "TraceError",
    "UnknownChannelError", "UnknownNameError",
    "METRICS", "RobustnessSignal", "robustness", "satisfied",
    "Formula", "horizon", "nnf", "parse", "to_text",
    "Trace", "resample",
    "Task", "Parameter", "load_task", "optimize", "Waypoints", "Identity", "Monitor",
    "VectorMonitor", "STLReward", "STLVectorReward", "from_stlpy", "to_stlpy",
]
