"""The static HTML report of a study: per task, the paper's figures drawn from the
task itself (its regions told apart as targets, arenas and obstacles, their windows,
its channels and its parameterisation), convergence,
Table II; for a study of several tasks, the cross-task view; the study's settings.
Written as ``index.html`` plus PNGs into one folder.

Which run a figure shows is chosen by what the study holds, never by a metric's or an
optimiser's name: the run of highest SR in the cell of highest mean SR (ties go to the
first registered), and each caption says so. A figure the task cannot have (no two
channels to draw paths in, one parameter, no region) is replaced by a note
that says why. The page carries a small script that marks ``<body
data-images="loaded">`` once every image has decoded (``"broken"`` if one has not), so
a headless browser can check the report as a person would see it.
"""

from __future__ import annotations

import html
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import Error
from ..semantics import METRICS
from ..stl.transforms import channels as formula_channels
from ..study.codec import decode_trace
from ..study.outcome import first_success, success_rate
from ..study.store import Store
from ..study.summary import (
    CROSS_TASK_NOTE,
    cross_task,
    cross_task_rows,
    format_summary,
    summarize,
    summary_rows,
)
from ..tasks.regions import Region, plane, regions
from . import figures

if TYPE_CHECKING:
    from ..study.loop import Evaluation
    from ..study.store import RunRow
    from ..tasks.task import Task

__all__ = ["write_report", "ReportError"]

_CHECK = """<script>
window.addEventListener("load", () => {
  const imgs = [...document.images];
  const ok = imgs.every(i => i.complete && i.naturalWidth > 0);
  document.body.dataset.images = ok ? "loaded" : "broken";
  document.body.dataset.count = imgs.length;
});
</script>"""


class ReportError(Error, ValueError):
    """A database that holds nothing to report."""


@dataclass(frozen=True)
class _Figure:
    file: str | None  # None: not drawn, ``caption`` says why
    title: str
    caption: str


def write_report(db: str | Path, out: str | Path, *, study: str | None = None,
                 properties: str | Path | None = None,
                 left_out: list[tuple[str, str]] | None = None) -> Path:
    """``properties``: the JSON of ``stlopt properties --out``, shown as Table I.
    ``left_out``: a list that receives ``(figure, why)`` for every figure the page
    replaces by a note (a task the store cannot rebuild, one without two channels, ...),
    so a terminal can say what is missing and not only how many files were written."""
    with Store(db, readonly=True) as store:
        return _write(store, Path(out), study, properties,
                      left_out if left_out is not None else [])


def _table_one(path: str | Path | None) -> str:
    if path is None:
        return ("<p>Not measured for this report: run <code>stlopt properties --out "
                "props.json</code> and <code>stlopt report ... --properties props.json"
                "</code>.</p>")
    from ..properties.audit import Cell
    from ..properties.table import LEGEND, counterexamples, table_rows

    try:
        raw = json.loads(Path(path).read_text())
        if not isinstance(raw, list) or not all(isinstance(d, dict) for d in raw):
            raise ValueError("expected a list of cells, as `stlopt properties --out` writes")
        cells = [Cell(**d) for d in raw]
    except OSError as exc:
        raise ReportError(f"cannot read the properties file {str(path)!r}: "
                          f"{exc.strerror}") from None
    except (ValueError, TypeError) as exc:
        reason = str(exc) if isinstance(exc, ValueError) else "its cells have other fields"
        raise ReportError(f"{path}: not a properties file of `stlopt properties --out` "
                          f"({reason})") from None
    return (_html_table(*table_rows(cells)) + f"<p>{html.escape(LEGEND)}</p><pre>"
            f"{html.escape(counterexamples(cells))}</pre>")


def _write(store: Store, out: Path, study_name: str | None,
           properties: str | Path | None, left_out: list[tuple[str, str]]) -> Path:
    studies = store.studies()
    if study_name is not None:
        sid = store.study_id(study_name)  # raises with the list of studies
        chosen = next(s for s in studies if s["id"] == sid)
    elif not studies:
        raise ReportError(f"{store.path}: no study")
    elif len(studies) > 1:
        names = ", ".join(repr(s["name"]) for s in studies)
        raise ReportError(f"{store.path} holds {len(studies)} studies ({names}): choose one "
                          "with --study NAME")
    else:
        chosen = studies[0]
    sid, name, config = chosen["id"], chosen["name"], chosen["config"]
    registered = store.runs(sid)
    runs = [r for r in registered if r["state"] == "done"]
    if not runs:
        raise ReportError(f"{store.path}: study {name!r} has no finished run yet")
    out.mkdir(parents=True, exist_ok=True)
    cells = summarize(store, name)
    tasks = list(dict.fromkeys(r["task"] for r in registered))  # in the study's order
    if len(tasks) == 1:
        figs, _ = _task_figures(store, name, runs, out, "")
        left_out += [(f.title, f.caption) for f in figs if f.file is None]
        body = (f"<h2>Table II</h2>\n{_html_table(*summary_rows(cells))}\n<h2>Figures</h2>\n"
                f"{_blocks(figs)}")
    else:
        ranks, notes = cross_task(cells)
        body = "<h2>Cross-task view</h2>\n" + (
            "<p>Each metric's mean rank of SR over the tasks, per optimiser.</p>\n"
            + _html_table(*cross_task_rows(ranks))
            + "".join(f"<p><small>{html.escape(n)}</small></p>"
                      for n in (CROSS_TASK_NOTE, *notes))
            if ranks else "<p>Not yet: fewer than two tasks have finished runs.</p>")
        for i, task in enumerate(tasks):
            mine = [r for r in runs if r["task"] == task]
            body += f"\n<h2>Task {html.escape(task)}</h2>\n"
            if not mine:
                body += "<p>No finished run of this task yet.</p>"
                continue
            figs, spec = _task_figures(store, name, mine, out, f"task{i + 1}-{_slug(task)}-")
            left_out += [(f"{f.title} of task {task}", f.caption) for f in figs
                         if f.file is None]
            body += (f"<pre>{html.escape(spec)}</pre>\n<h3>Table II</h3>\n"
                     f"{_html_table(*summary_rows([c for c in cells if c.task == task]))}\n"
                     f"<h3>Figures</h3>\n{_blocks(figs)}")
    page = _page(name, body, config, len(runs), _table_one(properties), len(registered))
    (out / "table2.md").write_text(format_summary(cells, "md") + "\n")
    index = out / "index.html"
    index.write_text(page)
    return index


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)[:40] or "task"


def _task(store: Store, runs: list[RunRow], study: str) -> Task:
    """The task of ``runs``, rebuilt from the text stored with them."""
    from ..tasks.files import task_from_toml

    text = store.task_toml(runs[0]["id"])
    if not text:
        raise ReportError(f"run {runs[0]['key']!r} stores no task file text (a task made in "
                          "Python)")
    try:
        return task_from_toml(text, source=f"{study}: task {runs[0]['task']}")
    except ImportError as exc:  # a plug-in environment that is not installed here
        raise ReportError(f"its environment needs {exc.name or exc}") from None


def _label(run: RunRow) -> str:
    return f"{run['metric']} + {run['optimizer']}, seed {run['seed']}"


def _choose(runs: list[RunRow], sr: dict[int, float]) -> tuple[RunRow, str]:
    """The run the task's figures show: the run of highest SR in the cell of highest
    mean SR; ties go to the cell registered first and the lowest seed. With why."""
    cells: dict[tuple[str, str], list[RunRow]] = {}
    for r in sorted(runs, key=lambda r: r["id"]):
        cells.setdefault((r["metric"], r["optimizer"]), []).append(r)
    means = {k: float(np.mean([sr[r["id"]] for r in v])) for k, v in cells.items()}
    best = max(means, key=lambda k: means[k])  # the first of equals
    run = max(sorted(cells[best], key=lambda r: r["seed"]), key=lambda r: sr[r["id"]])
    if means[best] == 0:
        return run, ("the study's first run of this task: none of its runs satisfied the "
                     "specification, so SR cannot choose")
    why = (f"chosen as the run of highest SR ({100 * sr[run['id']]:.1f}%) in the cell of "
           f"highest mean SR ({best[0]} + {best[1]}, {100 * means[best]:.1f}%; ties go to "
           "the metric and optimiser listed first and the lowest seed)")
    return run, why


def _task_figures(store: Store, study: str, runs: list[RunRow], out: Path,
                  prefix: str) -> tuple[list[_Figure], str]:
    """The figures of one task's finished runs, into ``out`` as ``prefix`` + name, and
    the task's specification."""
    figs: list[_Figure] = []
    sr = {r["id"]: success_rate(store.flags(r["id"])) for r in runs}
    try:
        task = _task(store, runs, study)
        spec = task.spec.strip()
    except Error as exc:
        task = None
        why = spec = f"the task could not be rebuilt from the store ({exc})"
        figs += [_Figure(None, t, why) for t in ("Fig. 1: paths per evaluation",
                                                  "Fig. 2: robustness against the parameters",
                                                  "Fig. 3: a GP surrogate",
                                                  "Fig. 4: distance to a region")]
    if task is not None:
        figs += _paper_figures(store, task, runs, sr, out, prefix)
    figs += _run_figures(store, runs, out, prefix)
    return figs, spec


def _paper_figures(store: Store, task: Task, runs: list[RunRow], sr: dict[int, float],
                   out: Path, prefix: str) -> list[_Figure]:
    """The paper's four figures of one task, each drawn or said why not."""
    regs = regions(task.formula, task.spec)
    run, why = _choose(runs, sr)
    label = _label(run)
    evs = store.evaluations(run["id"])
    values = [e.value for e in evs]
    pair = plane(task.formula, regs)
    figs = [_fig_paths(task, regs, pair, run, evs, values, label, why, out, prefix)]
    figs += _fig_parameters(task, regs, pair, run, evs, values, label, out, prefix)
    del evs  # Fig. 4 reads other runs' evaluations: one run's in memory at a time

    reach = [r for r in regs if r.reach]
    stay = [r for r in regs if r.stay]
    if reach:
        figs.append(_distance_figure(store, runs, run, reach[-1], out, prefix))
    elif stay:
        figs.append(_distance_figure(store, runs, run, stay[-1], out, prefix))
    else:
        figs.append(_Figure(None, "Fig. 4: distance to a region", "the specification has no "
                            "region to reach or stay inside (channels compared with "
                            "constants under F, G or U)"))
    return figs


def _fig_paths(task: Task, regs: list[Region], pair: tuple[str, str] | None, run: RunRow,
               evs: list[Evaluation], values: list[float], label: str, why: str, out: Path,
               prefix: str) -> _Figure:
    """Fig. 1: the chosen run's paths in the plane of two channels, or one channel's
    course over time when the specification reads one (the traces decoded for the
    figure only: they are the store's bulk)."""
    title = "Fig. 1: paths per evaluation"
    chans = sorted(formula_channels(task.formula))
    if pair is None and len(chans) == 1:  # one channel: its course over time instead
        traces = [decode_trace(e.trace, where=f"run {run['key']!r}: a trace") for e in evs]
        figures.fig_channel_in_time(traces, values, regs, chans[0],
                                    out / f"{prefix}fig1-paths.png",
                                    f"{chans[0]} over time per evaluation ({label})")
        del traces
        return _Figure(f"{prefix}fig1-paths.png", f"Fig. 1: {chans[0]} over time per "
                       "evaluation", f"{label}, {why}: the specification reads one "
                       "channel, so its course over time against the regions' windows; "
                       "darker blue = later evaluation, red = the highest-robustness "
                       "evaluation")
    if pair is None:
        return _Figure(None, title, "the specification reads no channel: there is "
                                    "nothing to draw paths of")
    traces = [decode_trace(e.trace, where=f"run {run['key']!r}: a trace") for e in evs]
    figures.fig_paths(traces, values, regs, pair, out / f"{prefix}fig1-paths.png",
                      f"paths in ({pair[0]}, {pair[1]}) per evaluation ({label})")
    del traces
    drawn = _legend([r for r in regs if r.bounds(pair[0]) and r.bounds(pair[1])])
    return _Figure(f"{prefix}fig1-paths.png", title,
                   f"{label}, {why}: darker blue = later evaluation, red = the "
                   f"highest-robustness evaluation{drawn}")


def _fig_parameters(task: Task, regs: list[Region], pair: tuple[str, str] | None,
                    run: RunRow, evs: list[Evaluation], values: list[float], label: str,
                    out: Path, prefix: str) -> list[_Figure]:
    """Figs. 2 and 3, over the planes of parameters the task's parameterisation has:
    the values at the points tried, and a GP surrogate fitted to them (a failed fit is
    said, not raised: the rest of the report still stands)."""
    figs: list[_Figure] = []
    shown = figures.planes(task, pair)
    title = "Fig. 2: robustness against the parameters"
    no_planes = ("the task has one parameter: no pair of parameters to plot against each "
                 "other" if task.dim < 2 else "no two coordinates of a waypoint are "
                 "parameters (the others are fixed)")
    if not shown:
        figs.append(_Figure(None, title, no_planes))
    else:
        pair_of, pairs = (("waypoint", "waypoints") if shown[0].channels is not None else
                          ("pair of parameters", "pairs of parameters"))
        title = f"Fig. 2: robustness against the {pairs}"
        figures.fig_planes(task, shown, np.array([e.params for e in evs]), values, regs,
                           out / f"{prefix}fig2-parameters.png",
                           f"robustness ({run['metric']}) at the points tried ({label})")
        figs.append(_Figure(f"{prefix}fig2-parameters.png", title,
                            f"{label} (the run of Fig. 1): each dot an evaluation at its "
                            f"{pair_of}'s values, coloured by its value; the pairs are read "
                            f"off the task's {task.parameterization.kind} parameterisation"))

    title = "Fig. 3: a GP surrogate"
    if not shown:
        figs.append(_Figure(None, title, no_planes))
        return figs
    try:
        pl = figures.fig_surrogate(task, shown, np.array([e.x for e in evs]),
                                   np.array(values), regs,
                                   out / f"{prefix}fig3-surrogate.png",
                                   f"GP surrogate after {len(evs)} evaluations ({label})")
    except (Error, ArithmeticError, ValueError, RuntimeError) as exc:
        figs.append(_Figure(None, title, f"the GP fit failed ({type(exc).__name__}: "
                                         f"{exc})"))
    else:
        figs.append(_Figure(f"{prefix}fig3-surrogate.png", f"{title} over {pl.title}",
                            f"a GP fitted, as BO fits one, to the {len(evs)} evaluations "
                            f"of {label} (the run of Fig. 1): the mean of the cost and "
                            f"its standard deviation over {pl.title} ({pl.a}, {pl.b}), "
                            "the pair of Fig. 2 across which the mean varies most, the "
                            "other parameters at the best evaluation; dots = "
                            "evaluations"))
    return figs


def _legend(shown: list[Region]) -> str:
    """What Fig. 1's patches mean, for the kinds of region it draws."""
    kinds = [k for k, drawn in (("filled: to reach", any(r.reach for r in shown)),
                                ("dashed outline: to stay inside", any(r.stay for r in shown)),
                                ("hatched: to avoid", any(r.avoid for r in shown))) if drawn]
    return f"; patches = the regions of the specification ({', '.join(kinds)})" if kinds \
        else ""


def _distance_runs(runs: list[RunRow], opt: str) -> list[RunRow]:
    """Fig. 4's runs: each metric's run of lowest seed under optimiser ``opt``."""
    out = []
    for metric in dict.fromkeys(r["metric"] for r in sorted(runs, key=lambda r: r["id"])):
        mine = [r for r in runs if r["metric"] == metric and r["optimizer"] == opt]
        if mine:
            out.append(min(mine, key=lambda r: r["seed"]))
    return out


def traced_runs(store: Store) -> set[int]:
    """The runs whose traces a report of any study in ``store`` draws (Fig. 1's run and
    Fig. 4's): what a compact export (`stlopt export --compact`) keeps traces of."""
    keep: set[int] = set()
    for study in store.studies():
        done = [r for r in store.runs(study["id"]) if r["state"] == "done"]
        for task in dict.fromkeys(r["task"] for r in done):
            mine = [r for r in done if r["task"] == task]
            sr = {r["id"]: success_rate(store.flags(r["id"])) for r in mine}
            chosen, _ = _choose(mine, sr)
            keep |= {chosen["id"]} | {r["id"] for r in _distance_runs(mine, chosen["optimizer"])}
    return keep


def _distance_figure(store: Store, runs: list[RunRow], chosen: RunRow,
                     target: Region, out: Path, prefix: str) -> _Figure:
    """Fig. 4, per evaluation of each metric's run (lowest seed) under the optimiser of
    ``chosen``: for a region to reach (the specification's last), the path's distance
    to it in its window; for a region to stay inside (a task without a target), how far
    the path left it in its window."""
    opt = chosen["optimizer"]
    window = f"[{target.window[0]:g}, {target.window[1]:g}] s"
    if target.stay:
        measure, what = figures.box_excursion, f"largest distance out of region {target.label}"
        why = (f"the specification has no region to reach; {target.label} is its last region "
               f"to stay inside, in {window}: how far each evaluation's path left it")
        zero = "0 = stayed inside throughout"
    else:
        measure, what = figures.box_distance, f"distance to region {target.label}"
        why = (f"the specification's last region to reach, {target.label} in {window}: its "
               "distance")
        zero = "0 = inside the region"
    series = {}
    for r in _distance_runs(runs, opt):
        series[f"{r['metric']} (seed {r['seed']})"] = [
            measure(decode_trace(e.trace, where=f"run {r['key']!r}: a trace"), target)
            for e in store.evaluations(r["id"])]
    figures.fig_distance(series, out / f"{prefix}fig4-distance.png",
                         f"{what} during {window}, optimiser {opt}", f"{what} in {window}")
    return _Figure(f"{prefix}fig4-distance.png", f"Fig. 4: {what}",
                   f"{why} per evaluation of each metric's {opt} run (the lowest seed; "
                   f"{opt} is the optimiser of Fig. 1); {zero}")


def _run_figures(store: Store, runs: list[RunRow], out: Path,
                 prefix: str) -> list[_Figure]:
    """Best so far and the ECDF of TS: figures every task has."""
    curves: dict[tuple[str, str], list[np.ndarray]] = {}
    ts: dict[tuple[str, str], list[int | None]] = {}
    budget = max(int(r["budget"]) for r in runs)
    for r in runs:
        ev = store.evaluations(r["id"])
        common = np.array([e.values.get(METRICS.common, np.nan) for e in ev], dtype=float)
        best = np.maximum.accumulate(np.nan_to_num(common, nan=-np.inf))
        if len(best) == budget:
            curves.setdefault((r["metric"], r["optimizer"]), []).append(best)
        ts.setdefault((r["metric"], r["optimizer"]), []).append(
            first_success([e.satisfied for e in ev]))
    figures.fig_convergence({k: np.array(v) for k, v in curves.items()},
                            out / f"{prefix}convergence.png")
    figures.fig_ts_ecdf(ts, budget, out / f"{prefix}ts-ecdf.png")
    return [_Figure(f"{prefix}convergence.png", "Best so far", "best space robustness reached "
                    "so far (a scale common to every optimised metric), mean and 95% CI over "
                    "seeds"),
            _Figure(f"{prefix}ts-ecdf.png", "When runs first succeed", "ECDF of TS: the "
                    "fraction of runs whose first satisfying evaluation came by each "
                    "evaluation")]


def _blocks(figs: list[_Figure]) -> str:
    out = []
    for f in figs:
        if f.file is None:
            out.append(f'<p class="note"><b>{html.escape(f.title)}</b>: not drawn, '
                       f"{html.escape(f.caption)}.</p>")
        else:
            out.append(f'<figure><img src="{html.escape(f.file)}" alt="{html.escape(f.title)}">'
                       f"<figcaption><b>{html.escape(f.title)}.</b> {html.escape(f.caption)}"
                       "</figcaption></figure>")
    return "\n".join(out)


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    trs = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                  for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{trs}</tbody></table>"


def _page(name: str, body: str, config: dict[str, object], n_runs: int, table_one: str,
          registered: int) -> str:
    settings = config.get("identity", {k: v for k, v in config.items() if k != "study_toml"})
    partial = ("" if n_runs >= registered else
               f"<p><b>Partial study:</b> {n_runs} of {registered} runs finished (stopped "
               "early, or still running); the tables and figures cover the finished runs, "
               "and re-running <code>stlopt study</code> on the same database resumes the "
               "rest.</p>")
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>stlopt report: {html.escape(name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }}
figure {{ margin: 1.5em 0; }} img {{ max-width: 100%; border: 1px solid #ddd; }}
table {{ border-collapse: collapse; font-size: 0.9em; }}
td, th {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }}
pre {{ background: #f6f6f6; padding: 1em; overflow-x: auto; }}
p.note {{ color: #555; }}
</style>{_CHECK}</head>
<body>
<h1>Study {html.escape(name)}</h1>
<p>{n_runs} finished runs. SR = satisfying evaluations / evaluations of a run (mean and 95%
CI over seeds); TS = first satisfying evaluation (median and IQR over the runs that succeed);
satisfaction is the Boolean semantics of the specification.</p>
{partial}
{body}
<h2>Table I, measured</h2>
{table_one}
<h2>Settings</h2>
<pre>{html.escape(json.dumps(settings, indent=2))}</pre>
<h3>Study file</h3>
<pre>{html.escape(config.get("study_toml", ""))}</pre>
</body></html>
"""
