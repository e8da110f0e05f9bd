"""Table II: success rate and first success per study, metric and optimiser, over seeds.

For each (metric, optimiser) cell of a study: SR, the fraction of a run's evaluations
that satisfy the specification, as the mean over the seeds with a 95% confidence
interval (Student t; none from a single run); TS, the 1-based index of a run's first
satisfying evaluation, as the median and interquartile range over the runs that
succeed; and the number of runs that never satisfy it. Studies are summarised apart:
a database may hold several (the planar and the Panda study), and pooling them is
asked for explicitly (``pool=True``), never done by default.

A run marked done whose stored evaluations do not number its budget is a damaged
store (say, a dropped table), reported as such rather than counted as SR 0%.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import StoreError
from .outcome import first_success, success_rate
from .store import Store

__all__ = ["Cell", "summarize", "format_summary", "summary_rows", "study_flags",
           "success_rate", "first_success", "POOLED"]

POOLED = "(pooled)"


@dataclass(frozen=True)
class Cell:
    study: str
    metric: str
    optimizer: str
    runs: int
    evaluations: int  # per run (the budget)
    sr_mean: float
    sr_lo: float | None  # None: one run, no interval
    sr_hi: float | None
    ts_median: float | None
    ts_q1: float | None
    ts_q3: float | None
    never: int  # runs with no satisfying evaluation
    diagnostics: dict[str, int] = field(default_factory=dict)  # summed optimiser reports


def _study_names(store: Store, study: str | None) -> list[str]:
    if study is not None:
        store.study_id(study)  # raises with the list of studies
        return [study]
    return [s["name"] for s in store.studies()]


def study_flags(store: Store, study: str) -> dict[tuple[str, str], list[tuple[list[bool],
                                                                               dict[str, Any]]]]:
    """(satisfaction flags, optimiser diagnostics) of every finished run of a study,
    keyed by (metric, optimizer)."""
    out: dict[tuple[str, str], list[tuple[list[bool], dict[str, Any]]]] = {}
    for run in store.runs(store.study_id(study)):
        if run["state"] != "done":
            continue
        flags = store.flags(run["id"])
        if len(flags) != run["budget"]:
            raise StoreError(f"{store.path}: run {run['key']!r} of study {study!r} is marked "
                             f"done with {len(flags)} of its {run['budget']} evaluations: the "
                             "database is damaged")
        out.setdefault((run["metric"], run["optimizer"]), []).append((flags, run["stop"]))
    return out


def _ci(values: list[float]) -> tuple[float, float | None, float | None]:
    mean = float(np.mean(values))
    if len(values) < 2:
        return mean, None, None
    from scipy.stats import t

    half = float(t.ppf(0.975, len(values) - 1) * np.std(values, ddof=1) / math.sqrt(len(values)))
    return mean, max(0.0, mean - half), min(1.0, mean + half)


def _cell(study: str, metric: str, optimizer: str,
          runs: list[tuple[list[bool], dict[str, Any]]]) -> Cell:
    srs = [success_rate(f) for f, _ in runs]
    ts = [t for t in (first_success(f) for f, _ in runs) if t is not None]
    mean, lo, hi = _ci(srs)
    q = np.percentile(ts, [25, 50, 75]) if ts else [None] * 3
    diag: dict[str, int] = {}
    for _, stop in runs:
        for k, v in stop.items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                diag[k] = diag.get(k, 0) + int(v)
    return Cell(study, metric, optimizer, len(runs), max(len(f) for f, _ in runs), mean, lo, hi,
                None if not ts else float(q[1]), None if not ts else float(q[0]),
                None if not ts else float(q[2]), len(runs) - len(ts), diag)


def summarize(store: Store, study: str | None = None, *, pool: bool = False) -> list[Cell]:
    """The cells of ``study`` (default: of every study, each apart); ``pool=True``
    merges the runs of the studies into one table (study ``(pooled)``)."""
    grouped: dict[tuple[str, str, str], list[tuple[list[bool], dict[str, Any]]]] = {}
    for name in _study_names(store, study):
        for (metric, optimizer), runs in study_flags(store, name).items():
            grouped.setdefault((POOLED if pool else name, metric, optimizer), []).extend(runs)
    return [_cell(s, m, o, runs) for (s, m, o), runs in grouped.items()]


def _ts(c: Cell) -> str:
    if c.ts_median is None:
        return "fail"
    return f"{c.ts_median:g} ({c.ts_q1:g}-{c.ts_q3:g})"


def _sr_ci(c: Cell) -> str:
    if c.sr_lo is None or c.sr_hi is None:
        return "n/a (1 run)"
    return f"{100 * c.sr_lo:.1f}-{100 * c.sr_hi:.1f}%"


def _notes(c: Cell) -> str:
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sorted(c.diagnostics.items())
                     if v)


def summary_rows(cells: list[Cell]) -> tuple[list[str], list[list[str]]]:
    """Table II as header and text rows (what the table, Markdown and HTML show). A
    study column appears when the cells come from more than one study; a notes column
    when an optimiser reported trouble (e.g. BO's failed GP fits)."""
    several = len({c.study for c in cells}) > 1
    notes = any(_notes(c) for c in cells)
    header = ["optimizer", "metric", "SR mean", "SR 95% CI", "TS median (IQR)",
              "never satisfied", "runs"]
    rows = []
    for c in sorted(cells, key=lambda c: (c.study, c.optimizer, c.metric)):
        row = [c.optimizer, c.metric, f"{100 * c.sr_mean:.1f}%", _sr_ci(c), _ts(c),
               str(c.never), str(c.runs)]
        rows.append(([c.study] if several else []) + row + ([_notes(c)] if notes else []))
    header = (["study"] if several else []) + header + (["optimizer notes"] if notes else [])
    return header, rows


_CSV_COLS = ("study", "optimizer", "metric", "runs", "evaluations", "sr_mean", "sr_lo",
             "sr_hi", "ts_median", "ts_q1", "ts_q3", "never")


def format_summary(cells: list[Cell], fmt: str = "table") -> str:
    if fmt == "json":
        return json.dumps([asdict(c) for c in cells], indent=2)
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow([*_CSV_COLS, "diagnostics"])
        for c in cells:
            d = asdict(c)
            writer.writerow([d[k] for k in _CSV_COLS] + [json.dumps(c.diagnostics)])
        return buf.getvalue().rstrip("\n")
    header, rows = summary_rows(cells)
    from ..tables import render

    if fmt not in ("table", "md"):
        raise ValueError(f"unknown format {fmt!r}; formats: table, csv, md, json")
    return render(header, rows, fmt)
