"""What a trace-level composite optimiser models, and the known function it composes.

The robustness of a specification is a known function of the trace: only the trace
is unknown as a function of the task's parameters. `TraceObjective` holds that known
function for one run (formula, metric and its parameters, channel bounds) and the
reduction of a trace to the vector a model predicts: the channels the formula reads,
on a coarser grid of the trace's own samples (every ``stride``-th one, chosen so that
every window end point of the formula stays a sample time and about 100 samples
cover the horizon). The run loop tells the optimiser each trace as the store decodes
it, so that a resumed run models exactly what the uninterrupted run modelled.
``objective(vectors)`` is the metric's robustness of the formula on a batch of such
vectors: the same evaluator as every score, on the coarse grid.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..stl import Formula, horizon
from ..stl.ast import children
from ..stl.transforms import channels as formula_channels
from ..trace import Trace

__all__ = ["TraceObjective"]

_TARGET_SAMPLES = 100  # samples of the coarse grid over the formula's horizon


def _end_points(f: Formula) -> set[float]:
    """Every interval end point of ``f``'s temporal operators (seconds)."""
    out: set[float] = set()
    interval = getattr(f, "interval", None)
    if interval is not None:
        out.update((float(interval.a), float(interval.b)))
    for c in children(f):
        out |= _end_points(c)
    return out


def _stride(f: Formula, dt: float, n: int) -> int:
    """The largest stride (in samples) that keeps every end point on the coarse grid,
    with at least `_TARGET_SAMPLES` samples over the horizon (1 where none fits)."""
    span = max(horizon(f), dt)
    limit = max(1, min(n - 1, int(span / (_TARGET_SAMPLES * dt))))
    points = [p for p in _end_points(f) if math.isfinite(p)]
    for s in range(limit, 1, -1):
        step = s * dt
        if all(abs(p / step - round(p / step)) < 1e-6 for p in points):
            return s
    return 1


class TraceObjective:
    """The formula's robustness under one metric, as a function of reduced traces."""

    def __init__(self, formula: Formula, metric: str, params: Mapping[str, Any],
                 first: Trace, bounds: Mapping[str, tuple[float, float]] | None = None
                 ) -> None:
        self.formula, self.metric, self.params = formula, metric, dict(params)
        self.names = tuple(sorted(formula_channels(formula)))
        missing = [c for c in self.names if c not in first.names]
        if missing:
            raise ValueError(f"the trace has no channel {missing[0]!r}")
        given = {**first.bounds, **(bounds or {})}
        self.bounds = {k: tuple(v) for k, v in given.items() if k in self.names}
        self.length = len(first)
        self.stride = _stride(formula, float(first.dt), self.length)
        self.dt = float(first.dt) * self.stride
        self.samples = (self.length - 1) // self.stride + 1
        self.size = len(self.names) * self.samples

    def reduce(self, trace: Trace) -> np.ndarray:
        """The modelled vector of ``trace``: its channels on the coarse grid."""
        rows = []
        for name in self.names:
            a = np.asarray(trace[name], dtype=float).reshape(-1)
            if a.size < self.length:  # an episode that ended early holds its last sample
                a = np.concatenate([a, np.full(self.length - a.size, a[-1])])
            rows.append(a[: self.length: self.stride])
        return np.concatenate(rows)

    def __call__(self, vectors: np.ndarray) -> np.ndarray:
        """Robustness of each row (any leading shape) of reduced trace vectors."""
        return self.value(vectors, self.metric, self.params)

    def space(self, vectors: np.ndarray) -> np.ndarray:
        """Space robustness of each row: > 0 where the specification holds on the
        coarse grid (the Boolean semantics' sign, whatever the run's metric)."""
        return self.value(vectors, "space", {})

    def value(self, vectors: np.ndarray, metric: str, params: Mapping[str, Any],
              formula: Formula | None = None) -> np.ndarray:
        """``metric``'s robustness of ``formula`` (default: the run's) on each row."""
        from ..semantics import robustness

        v = np.asarray(vectors, dtype=float)
        lead = v.shape[:-1]
        flat = v.reshape(-1, len(self.names), self.samples)
        trace = Trace.from_arrays(dt=self.dt, bounds=self.bounds or None,
                                  **{c: flat[:, i, :] for i, c in enumerate(self.names)})
        with warnings.catch_warnings():  # a model's trace may leave AGM's bounds
            warnings.simplefilter("ignore")
            out = robustness(self.formula if formula is None else formula, trace, metric,
                             **params)
        return np.asarray(out, dtype=float).reshape(lead)
