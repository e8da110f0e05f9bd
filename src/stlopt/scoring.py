"""Scoring one trace under every metric: the one function behind runs, ``stlopt
simulate`` and the demo.

A metric that cannot score a trace (AGM without channel bounds, avg on a formula
outside its fragment) gets ``None`` and the reason, never a crash of the whole
scoring; AGM's clipping (a path that left the channel bounds) is counted per metric
instead of a warning each time.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import Error
from .semantics import METRICS, robustness, satisfied

__all__ = ["Scores", "score"]


@dataclass(frozen=True)
class Scores:
    values: dict[str, float | None]  # metric -> value (None: cannot score, see `reasons`)
    reasons: dict[str, str] = field(default_factory=dict)  # metric -> why it cannot
    clipped: dict[str, int] = field(default_factory=dict)  # metric -> values clipped
    satisfied: bool = False  # the Boolean semantics, the judge of success

    def record(self) -> dict[str, float | None]:
        """The stored form: every value, plus ``METRIC_clipped`` counts where any."""
        out = dict(self.values)
        out.update({f"{m}_clipped": float(n) for m, n in self.clipped.items()})
        return out


def score(formula: Any, trace: Any, params: Mapping[str, Mapping[str, Any]] | None = None,
          metrics: Any = None) -> Scores:
    """``formula`` on ``trace`` under ``metrics`` (default: every registered one), each
    with its parameters from ``params`` (metric -> parameters)."""
    from .semantics.agm import NormalizationWarning

    params = params or {}
    values: dict[str, float | None] = {}
    reasons: dict[str, str] = {}
    clipped: dict[str, int] = {}
    for m in (METRICS if metrics is None else metrics):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", NormalizationWarning)
            try:
                values[m] = float(robustness(formula, trace, m, **params.get(m, {})))
            except Error as exc:
                values[m], reasons[m] = None, str(exc)
        n = sum(w.message.count for w in caught if isinstance(w.message, NormalizationWarning))
        if n:
            clipped[m] = int(n)
    return Scores(values, reasons, clipped, bool(satisfied(formula, trace)))
