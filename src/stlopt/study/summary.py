"""Table II: success rate and first success per study, task, metric and optimiser, over
seeds; and, for a study of several tasks, the cross-task view of the metrics' ranks.

For each (metric, optimiser) cell of a study's task: SR, the fraction of a run's evaluations
that satisfy the specification, as the mean over the seeds with a 95% confidence
interval (Student t; none from a single run); TS, the 1-based index of a run's first
satisfying evaluation, as the median and interquartile range over the runs that
succeed; and the number of runs that never satisfy it. Studies are summarised apart:
a database may hold several (the planar and the Panda study), and pooling them is
asked for explicitly (``pool=True``), never done by default. A study that lists tasks
gets one cell per task (a task column), and the cross-task view: per optimiser, each
metric's mean rank of SR over the tasks (1 = best, ties share the average rank) and the
tasks it wins (a tie for first is a win for each tied metric).

A run marked done whose stored evaluations do not number its budget is a damaged
store (say, a dropped table), reported as such rather than counted as SR 0%.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import StoreError
from .outcome import first_success, success_rate
from .store import Store

__all__ = ["Cell", "Rank", "summarize", "format_summary", "summary_rows", "study_flags",
           "task_flags", "cell_records", "cross_task", "cross_task_rows", "format_cross_task",
           "CROSS_TASK_NOTE", "success_rate", "first_success", "POOLED"]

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
    task: str = ""  # the task's name (a study may list several)


@dataclass(frozen=True)
class Rank:
    """One row of the cross-task view: a metric under an optimiser over a study's tasks."""

    study: str
    optimizer: str
    metric: str
    mean_rank: float  # of SR among the optimiser's metrics, over the tasks (1 = best)
    wins: int  # tasks on which its SR is the highest (ties for first count for each)
    tasks: int  # tasks ranked


def _study_names(store: Store, study: str | None) -> list[str]:
    if study is not None:
        store.study_id(study)  # raises with the list of studies
        return [study]
    return [s["name"] for s in store.studies()]


Runs = list[tuple[list[bool], dict[str, Any]]]


def task_flags(store: Store, study: str) -> dict[tuple[str, str, str], Runs]:
    """(satisfaction flags, optimiser diagnostics) of every finished run of a study,
    keyed by (task, metric, optimizer); the task is the run's (stored with it)."""
    out: dict[tuple[str, str, str], Runs] = {}
    lost = store.orphans()
    if lost:
        raise StoreError(f"{store.path}: {lost} stored evaluations belong to no run (a runs row "
                         "was deleted): the database is damaged, and a table from it would "
                         "leave those runs out")
    for run in store.runs(store.study_id(study)):
        if run["state"] != "done":
            continue
        flags = store.flags(run["id"])
        if len(flags) != run["budget"]:
            raise StoreError(f"{store.path}: run {run['key']!r} of study {study!r} is marked "
                             f"done with {len(flags)} of its {run['budget']} evaluations: the "
                             "database is damaged")
        out.setdefault((run["task"], run["metric"], run["optimizer"]), []).append(
            (flags, run["stop"]))
    return out


def study_flags(store: Store, study: str) -> dict[tuple[str, str], Runs]:
    """As `task_flags`, keyed by (metric, optimizer): the runs of every task pooled."""
    out: dict[tuple[str, str], Runs] = {}
    for (_, metric, optimizer), runs in task_flags(store, study).items():
        out.setdefault((metric, optimizer), []).extend(runs)
    return out


def _ci(values: list[float]) -> tuple[float, float | None, float | None]:
    mean = float(np.mean(values))
    if len(values) < 2:
        return mean, None, None
    from scipy.stats import t

    half = float(t.ppf(0.975, len(values) - 1) * np.std(values, ddof=1) / math.sqrt(len(values)))
    return mean, max(0.0, mean - half), min(1.0, mean + half)


def _cell(study: str, task: str, metric: str, optimizer: str, runs: Runs) -> Cell:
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
                None if not ts else float(q[2]), len(runs) - len(ts), diag, task)


def summarize(store: Store, study: str | None = None, *, pool: bool = False) -> list[Cell]:
    """The cells of ``study`` (default: of every study, each apart); ``pool=True``
    merges the runs of the studies into one table (study ``(pooled)``), still one cell
    per task."""
    grouped: dict[tuple[str, str, str, str], Runs] = {}
    for name in _study_names(store, study):
        for (task, metric, optimizer), runs in task_flags(store, name).items():
            grouped.setdefault((POOLED if pool else name, task, metric, optimizer),
                               []).extend(runs)
    return [_cell(s, t, m, o, runs) for (s, t, m, o), runs in grouped.items()]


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
    study column appears when the cells come from more than one study, a task column
    when they cover more than one task; a notes column when an optimiser reported
    trouble (e.g. BO's failed GP fits)."""
    several = len({c.study for c in cells}) > 1
    tasks = _several_tasks(cells)
    notes = any(_notes(c) for c in cells)
    header = ["optimizer", "metric", "SR mean", "SR 95% CI", "TS median (IQR)",
              "never satisfied", "runs"]
    rows = []
    for c in sorted(cells, key=lambda c: (c.study, c.task, c.optimizer, c.metric)):
        row = [c.optimizer, c.metric, f"{100 * c.sr_mean:.1f}%", _sr_ci(c), _ts(c),
               str(c.never), str(c.runs)]
        rows.append(([c.study] if several else []) + ([c.task] if tasks else []) + row
                    + ([_notes(c)] if notes else []))
    header = ((["study"] if several else []) + (["task"] if tasks else []) + header
              + (["optimizer notes"] if notes else []))
    return header, rows


def _several_tasks(cells: Sequence[Cell]) -> bool:
    return len({c.task for c in cells}) > 1


def cell_records(cells: Sequence[Cell]) -> list[dict[str, Any]]:
    """The cells as JSON objects; ``task`` (after ``study``) only when they cover more
    than one task, so a one-task summary reads as it did before tasks could be listed."""
    tasks = _several_tasks(cells)
    out = []
    for c in cells:
        d = asdict(c)
        task = d.pop("task")
        out.append({"study": d.pop("study"), **({"task": task} if tasks else {}), **d})
    return out


# ------------------------------------------------------------------ cross-task view
CROSS_TASK_NOTE = (
    "Per optimiser, its metrics are ranked by mean SR on each task (rank 1 = the highest "
    "SR; equal SRs share the average of their ranks); mean rank = over the tasks ranked. "
    "Tasks won = tasks on which the metric's SR is the highest: a tie for first counts as "
    "a win for each tied metric, so the wins of an optimiser's metrics can add up to more "
    "than its tasks (an optimiser that never succeeds ties everywhere).")


def cross_task(cells: Sequence[Cell]) -> tuple[list[Rank], list[str]]:
    """The cross-task view of every study whose cells cover more than one task, and
    notes on the metrics without finished runs on a task (avg outside its fragment, a
    run not done): each task ranks the metrics that ran on it, and a metric's mean rank
    is over the tasks it ran on (its ``tasks`` count says how many)."""
    from scipy.stats import rankdata

    ranks: list[Rank] = []
    notes: list[str] = []
    studies = dict.fromkeys(c.study for c in cells)
    for study in studies:
        mine = [c for c in cells if c.study == study]
        if not _several_tasks(mine):
            continue
        for opt in sorted({c.optimizer for c in mine}):
            srs: dict[str, dict[str, float]] = {}
            for c in sorted(mine, key=lambda c: (c.task, c.metric)):
                if c.optimizer == opt:
                    srs.setdefault(c.task, {})[c.metric] = c.sr_mean
            metrics = sorted({m for row in srs.values() for m in row})
            for t, row in srs.items():
                missing = [m for m in metrics if m not in row]
                if missing:
                    notes.append(f"{'' if len(studies) == 1 else f'study {study}: '}"
                                 f"{opt} on task {t}: no finished run of {', '.join(missing)}; "
                                 f"the task ranks the other {len(row)} metrics")
            got: dict[str, list[float]] = {m: [] for m in metrics}
            won: dict[str, int] = dict.fromkeys(metrics, 0)
            for row in srs.values():
                present = [m for m in metrics if m in row]
                values = [round(row[m], 12) for m in present]  # equal SRs tie exactly
                for m, r, v in zip(present, rankdata([-v for v in values], method="average"),
                                   values, strict=True):
                    got[m].append(float(r))
                    won[m] += v == max(values)
            for m in metrics:
                if got[m]:
                    ranks.append(Rank(study, opt, m, float(np.mean(got[m])), won[m],
                                      len(got[m])))
    return ranks, notes


def cross_task_rows(ranks: Sequence[Rank]) -> tuple[list[str], list[list[str]]]:
    """The cross-task view as header and text rows (a study column for several)."""
    several = len({r.study for r in ranks}) > 1
    header = (["study"] if several else []) + ["optimizer", "metric", "mean SR rank",
                                               "tasks won"]
    rows = [([r.study] if several else []) + [r.optimizer, r.metric, f"{r.mean_rank:.2f}",
                                               f"{r.wins} of {r.tasks}"]
            for r in sorted(ranks, key=lambda r: (r.study, r.optimizer, r.mean_rank, r.metric))]
    return header, rows


def format_cross_task(cells: Sequence[Cell], fmt: str = "table") -> str:
    """The cross-task view alone (``stlopt summary --cross-task``), in any format."""
    ranks, notes = cross_task(cells)
    if fmt == "json":
        return json.dumps({"cross_task": [asdict(r) for r in ranks],
                           "notes": [CROSS_TASK_NOTE, *notes]}, indent=2)
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(["study", "optimizer", "metric", "mean_rank", "wins", "tasks"])
        for r in ranks:
            writer.writerow([r.study, r.optimizer, r.metric, r.mean_rank, r.wins, r.tasks])
        return buf.getvalue().rstrip("\n")
    from ..tables import render

    if fmt not in ("table", "md"):
        raise ValueError(f"unknown format {fmt!r}; formats: table, csv, md, json")
    if not ranks:
        return "no study of several tasks: no cross-task view"
    title = "Cross-task view: each metric's mean rank of SR over the tasks, per optimiser"
    text = render(*cross_task_rows(ranks), fmt)
    if fmt == "md":
        return "\n\n".join([f"**{title}**", text, *(f"* {n}" for n in (CROSS_TASK_NOTE, *notes))])
    import textwrap

    notes_text = [textwrap.fill(n, 100, initial_indent="* ", subsequent_indent="  ")
                  for n in (CROSS_TASK_NOTE, *notes)]
    return "\n".join([title, "", text, "", *notes_text])


_CSV_COLS = ("study", "optimizer", "metric", "runs", "evaluations", "sr_mean", "sr_lo",
             "sr_hi", "ts_median", "ts_q1", "ts_q3", "never")


def format_matrix(cells: Sequence[Cell], fmt: str = "table") -> str:
    """The compact form of Table II for many tasks: a row per (task, optimiser), a
    column per metric, each cell ``SR (median TS)``; "-" where a cell has no finished
    run (a metric that cannot evaluate a task's spec, a run not done yet)."""
    from ..tables import render

    metrics = list(dict.fromkeys(c.metric for c in cells))
    keys = list(dict.fromkeys((c.task, c.optimizer) for c in cells))
    by = {(c.task, c.optimizer, c.metric): c for c in cells}
    rows = []
    for task, opt in keys:
        row = [task, opt]
        for m in metrics:
            c = by.get((task, opt, m))
            if c is None:
                row.append("-")
                continue
            ts = "fail" if c.ts_median is None else f"{c.ts_median:g}"
            row.append(f"{100 * c.sr_mean:.1f}% ({ts})")
        rows.append(row)
    if fmt == "csv":
        buf = io.StringIO()
        csv.writer(buf).writerows([["task", "optimizer", *metrics], *rows])
        return buf.getvalue().rstrip("\n")
    if fmt == "json":
        return json.dumps([dict(zip(["task", "optimizer", *metrics], r, strict=True))
                           for r in rows], indent=2)
    return render(["task", "optimizer", *metrics], rows, fmt)


def format_summary(cells: list[Cell], fmt: str = "table") -> str:
    """Table II in ``fmt``. When the cells cover more than one task they carry a task
    column (field); when a study among them has several tasks, table, Markdown and JSON
    add the cross-task view (JSON: an object ``{"cells", "cross_task", "notes"}``
    instead of the list of cells); CSV stays one table of cells (the view:
    `format_cross_task`)."""
    tasks = _several_tasks(cells)
    ranks, notes = cross_task(cells) if tasks else ([], [])
    if fmt == "json":
        if not ranks:
            return json.dumps(cell_records(cells), indent=2)
        return json.dumps({"cells": cell_records(cells), "cross_task": [asdict(r) for r in ranks],
                           "notes": [CROSS_TASK_NOTE, *notes]}, indent=2)
    if fmt == "csv":
        cols = ("study", "task", *_CSV_COLS[1:]) if tasks else _CSV_COLS
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow([*cols, "diagnostics"])
        for c in cells:
            d = asdict(c)
            writer.writerow([d[k] for k in cols] + [json.dumps(c.diagnostics)])
        return buf.getvalue().rstrip("\n")
    header, rows = summary_rows(cells)
    from ..tables import render

    if fmt not in ("table", "md"):
        raise ValueError(f"unknown format {fmt!r}; formats: table, csv, md, json")
    table = render(header, rows, fmt)
    return f"{table}\n\n{format_cross_task(cells, fmt)}" if ranks else table
