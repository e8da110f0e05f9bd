"""Table II: success rate and first success per metric and optimiser, over seeds.

For each (metric, optimiser) cell: SR, the fraction of a run's evaluations that
satisfy the specification, as the mean over the seeds with a 95% confidence
interval (Student t); TS, the 1-based index of a run's first satisfying evaluation,
as the median and interquartile range over the runs that succeed; and the number of
runs that never succeed.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .run import first_success, success_rate
from .store import Store

__all__ = ["Cell", "summarize", "format_summary", "summary_rows", "study_flags"]


@dataclass(frozen=True)
class Cell:
    metric: str
    optimizer: str
    runs: int
    evaluations: int  # per run (the budget)
    sr_mean: float
    sr_lo: float
    sr_hi: float
    ts_median: float | None
    ts_q1: float | None
    ts_q3: float | None
    failed: int  # runs with no satisfying evaluation


def study_flags(store: Store, study: str | None = None) -> dict[tuple[str, str], list[list[bool]]]:
    """Satisfaction flags of every finished run, keyed by (metric, optimizer)."""
    query = ("SELECT r.id, r.metric, r.optimizer FROM runs r JOIN studies s ON r.study_id = s.id"
             " WHERE r.state = 'done'")
    args: tuple[Any, ...] = ()
    if study is not None:
        query += " AND s.name = ?"
        args = (study,)
    out: dict[tuple[str, str], list[list[bool]]] = {}
    for run_id, metric, optimizer in store.db.execute(query + " ORDER BY r.id", args):
        flags = [bool(s) for (s,) in store.db.execute(
            "SELECT satisfied FROM evaluations WHERE run_id=? ORDER BY idx", (run_id,))]
        out.setdefault((metric, optimizer), []).append(flags)
    return out


def run_states(store: Store, study: str | None = None) -> dict[str, int]:
    """How many runs are in each state (done / running / failed): a study stopped
    early leaves registered runs 'running', and its table covers only the done ones."""
    query = ("SELECT r.state, COUNT(*) FROM runs r JOIN studies s ON r.study_id = s.id"
             + (" WHERE s.name = ?" if study is not None else "") + " GROUP BY r.state")
    return dict(store.db.execute(query, () if study is None else (study,)).fetchall())


def _ci(values: list[float]) -> tuple[float, float, float]:
    mean = float(np.mean(values))
    if len(values) < 2:
        return mean, mean, mean
    from scipy.stats import t

    half = float(t.ppf(0.975, len(values) - 1) * np.std(values, ddof=1) / math.sqrt(len(values)))
    return mean, max(0.0, mean - half), min(1.0, mean + half)


def summarize(store: Store, study: str | None = None) -> list[Cell]:
    cells = []
    for (metric, optimizer), runs in study_flags(store, study).items():
        srs = [success_rate(f) for f in runs]
        ts = [t for t in (first_success(f) for f in runs) if t is not None]
        mean, lo, hi = _ci(srs)
        q = np.percentile(ts, [25, 50, 75]) if ts else [None] * 3
        cells.append(Cell(metric, optimizer, len(runs), max(len(f) for f in runs), mean, lo, hi,
                          None if not ts else float(q[1]), None if not ts else float(q[0]),
                          None if not ts else float(q[2]), len(runs) - len(ts)))
    return cells


def _ts(c: Cell) -> str:
    if c.ts_median is None:
        return "fail"
    return f"{c.ts_median:g} ({c.ts_q1:g}-{c.ts_q3:g})"


def summary_rows(cells: list[Cell]) -> tuple[list[str], list[list[str]]]:
    """Table II as header and text rows (what the table, Markdown and HTML show)."""
    header = ["optimizer", "metric", "SR mean", "SR 95% CI", "TS median (IQR)", "failed runs",
              "runs"]
    rows = [[c.optimizer, c.metric, f"{100 * c.sr_mean:.1f}%",
             f"{100 * c.sr_lo:.1f}-{100 * c.sr_hi:.1f}%", _ts(c), str(c.failed), str(c.runs)]
            for c in sorted(cells, key=lambda c: (c.optimizer, c.metric))]
    return header, rows


def format_summary(cells: list[Cell], fmt: str = "table") -> str:
    header, rows = summary_rows(cells)
    if fmt == "json":
        return json.dumps([asdict(c) for c in cells], indent=2)
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(["optimizer", "metric", "runs", "evaluations", "sr_mean", "sr_lo",
                         "sr_hi", "ts_median", "ts_q1", "ts_q3", "failed"])
        for c in cells:
            writer.writerow([c.optimizer, c.metric, c.runs, c.evaluations, c.sr_mean, c.sr_lo,
                             c.sr_hi, c.ts_median, c.ts_q1, c.ts_q3, c.failed])
        return buf.getvalue().rstrip("\n")
    if fmt == "md":
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    if fmt != "table":
        raise ValueError(f"unknown format {fmt!r}; formats: table, csv, md, json")
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)
