"""The two numbers a run is judged by (the paper's Table II), defined once.

Satisfaction is the Boolean semantics of the specification, never a metric's sign:
the metrics disagree with it on some traces (smooth is conservative, AGM's branches
meet at 0), and a table that compares metrics must judge them all the same way.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["success_rate", "first_success"]


def success_rate(flags: Sequence[bool]) -> float:
    """SR: satisfying evaluations / evaluations of the run (0 for no evaluation)."""
    return sum(bool(f) for f in flags) / len(flags) if len(flags) else 0.0


def first_success(flags: Sequence[bool]) -> int | None:
    """TS: the 1-based index of the first satisfying evaluation, None if none."""
    return next((i + 1 for i, f in enumerate(flags) if f), None)
