"""The static HTML report of a study: the paper's figures, convergence, Table II and
the study's settings, written as ``index.html`` plus PNGs into one folder.

The page carries a small script that marks ``<body data-images="loaded">`` once
every image has decoded (``"broken"`` if one has not), so a headless browser can
check the report as a person would see it.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Error
from ..study.codec import decode_trace
from ..study.outcome import first_success
from ..study.store import Store
from ..study.summary import format_summary, summarize, summary_rows
from ..tasks.regions import regions
from ..tasks.task import task_from_toml
from . import figures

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


def _pick(runs: list[dict[str, Any]], metric: str, optimizer: str) -> dict[str, Any] | None:
    same = [r for r in runs if r["metric"] == metric and r["optimizer"] == optimizer]
    return min(same, key=lambda r: r["seed"]) if same else None


def write_report(db: str | Path, out: str | Path, *, study: str | None = None,
                 properties: str | Path | None = None) -> Path:
    """``properties``: the JSON of ``stlopt properties --out``, shown as Table I."""
    with Store(db, readonly=True) as store:
        return _write(store, Path(out), study, properties)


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
           properties: str | Path | None) -> Path:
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
    runs = [r for r in store.runs(sid) if r["state"] == "done"]
    if not runs:
        raise ReportError(f"{store.path}: study {name!r} has no finished run yet")
    out.mkdir(parents=True, exist_ok=True)
    task = task_from_toml(store.task_toml(runs[0]["id"]), source=f"{name}: task")
    evals = {r["id"]: store.evaluations(r["id"]) for r in runs}
    figs: list[tuple[str, str, str]] = []  # (file, title, caption)

    main_run = _pick(runs, "new", "bo") or runs[0]
    evs = evals[main_run["id"]]
    label = f"{main_run['metric']} + {main_run['optimizer']}, seed {main_run['seed']}"
    traces = [decode_trace(e.trace, where=f"run {main_run['key']!r}: a trace") for e in evs]
    figures.fig_paths(task, traces, [e.value for e in evs], out / "fig1-paths.png",
                      f"end-effector paths per evaluation ({label})")
    figs.append(("fig1-paths.png", "Fig. 1: paths per evaluation", f"{label}: darker blue = "
                 "later evaluation, red = the highest-robustness evaluation; patches = regions"))
    params = np.array([e.params for e in evs])
    figures.fig_waypoints(task, params, [e.value for e in evs], out / "fig2-waypoints.png",
                          f"robustness ({main_run['metric']}) at the waypoints tried ({label})")
    figs.append(("fig2-waypoints.png", "Fig. 2: robustness against the waypoints",
                 f"{label}: each dot an evaluation at its waypoint (x, y), coloured by value"))

    gp_run = _pick(runs, "smooth", "bo") or next((r for r in runs if r["optimizer"] == "bo"),
                                                  None)
    if gp_run is not None:
        gevs = evals[gp_run["id"]]
        figures.fig_surrogate(task, np.array([e.x for e in gevs]),
                              np.array([e.value for e in gevs]), out / "fig3-surrogate.png",
                              f"BO surrogate over waypoint 2 after {len(gevs)} evaluations "
                              f"({gp_run['metric']}, seed {gp_run['seed']})")
        figs.append(("fig3-surrogate.png", "Fig. 3: the GP surrogate over region B",
                     "GP mean of the cost and its standard deviation over (x2, y2), the other "
                     "parameters at the best evaluation; dots = evaluations"))
    regs = regions(task.formula)
    if regs:
        target = regs[-1]
        opt = "bo" if any(r["optimizer"] == "bo" for r in runs) else runs[0]["optimizer"]
        series = {}
        for metric in dict.fromkeys(r["metric"] for r in runs):
            r = _pick(runs, metric, opt)
            if r is not None:
                series[f"{metric} (seed {r['seed']})"] = [
                    figures.box_distance(decode_trace(e.trace), target) for e in evals[r["id"]]]
        figures.fig_distance(series, out / "fig4-distance.png",
                             f"distance to region {target.label} during "
                             f"[{target.window[0]:g}, {target.window[1]:g}] s, optimiser {opt}")
        figs.append(("fig4-distance.png", f"Fig. 4: distance to region {target.label}",
                     f"per evaluation of each metric's {opt} run; 0 = inside the region"))

    curves: dict[tuple[str, str], list[np.ndarray]] = {}
    ts: dict[tuple[str, str], list[int | None]] = {}
    budget = max(len(v) for v in evals.values())
    for r in runs:
        ev = evals[r["id"]]
        space = np.array([e.values.get("space", np.nan) for e in ev], dtype=float)
        best = np.maximum.accumulate(np.nan_to_num(space, nan=-np.inf))
        if len(best) == budget:
            curves.setdefault((r["metric"], r["optimizer"]), []).append(best)
        ts.setdefault((r["metric"], r["optimizer"]), []).append(
            first_success([e.satisfied for e in ev]))
    figures.fig_convergence({k: np.array(v) for k, v in curves.items()},
                            out / "convergence.png")
    figs.append(("convergence.png", "Best so far", "best space robustness reached so far (a "
                 "scale common to every optimised metric), mean and 95% CI over seeds"))
    figures.fig_ts_ecdf(ts, budget, out / "ts-ecdf.png")
    figs.append(("ts-ecdf.png", "When runs first succeed", "ECDF of TS: the fraction of runs "
                 "whose first satisfying evaluation came by each evaluation"))

    cells = summarize(store, name)
    page = _page(name, figs, _html_table(*summary_rows(cells)), config, len(runs),
                 _table_one(properties), sum(chosen["states"].values()))
    (out / "table2.md").write_text(format_summary(cells, "md") + "\n")
    index = out / "index.html"
    index.write_text(page)
    return index


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    trs = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                  for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{trs}</tbody></table>"


def _page(name: str, figs: list[tuple[str, str, str]], table_html: str, config: dict[str, Any],
          n_runs: int, table_one: str, registered: int) -> str:
    settings = config.get("identity", {k: v for k, v in config.items() if k != "study_toml"})
    partial = ("" if n_runs >= registered else
               f"<p><b>Partial study:</b> {n_runs} of {registered} runs finished (stopped "
               "early, or still running); the tables and figures cover the finished runs, "
               "and re-running <code>stlopt study</code> on the same database resumes the "
               "rest.</p>")
    blocks = "\n".join(
        f'<figure><img src="{html.escape(f)}" alt="{html.escape(t)}"><figcaption><b>'
        f"{html.escape(t)}.</b> {html.escape(c)}</figcaption></figure>" for f, t, c in figs)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>stlopt report: {html.escape(name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }}
figure {{ margin: 1.5em 0; }} img {{ max-width: 100%; border: 1px solid #ddd; }}
table {{ border-collapse: collapse; font-size: 0.9em; }}
td, th {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }}
pre {{ background: #f6f6f6; padding: 1em; overflow-x: auto; }}
</style>{_CHECK}</head>
<body>
<h1>Study {html.escape(name)}</h1>
<p>{n_runs} finished runs. SR = satisfying evaluations / evaluations of a run (mean and 95%
CI over seeds); TS = first satisfying evaluation (median and IQR over the runs that succeed);
satisfaction is the Boolean semantics of the specification.</p>
{partial}
<h2>Table II</h2>
{table_html}
<h2>Figures</h2>
{blocks}
<h2>Table I, measured</h2>
{table_one}
<h2>Settings</h2>
<pre>{html.escape(json.dumps(settings, indent=2))}</pre>
<h3>Study file</h3>
<pre>{html.escape(config.get("study_toml", ""))}</pre>
</body></html>
"""
