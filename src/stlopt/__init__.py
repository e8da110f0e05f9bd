"""stlopt: Signal Temporal Logic robustness and STL-driven task optimisation.

The public surface is curated here; submodules are implementation detail.
"""

from . import spec, stl  # noqa: F401 - stlopt.stl, and stlopt.spec its old name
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

__all__ = [
    "Error", "EvaluationError", "HorizonError", "ParameterError", "SpecError", "TraceError",
    "UnknownChannelError", "UnknownNameError",
    "METRICS", "RobustnessSignal", "robustness", "satisfied",
    "Formula", "horizon", "nnf", "parse", "to_text",
    "Trace", "resample",
]
