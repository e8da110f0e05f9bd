"""``stlopt summary``, ``report``, ``properties``, ``export`` and ``episodes``: the
commands that read a study's results or the metrics' properties."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .. import METRICS
from .common import UsageError, _output, _progress, _table

if TYPE_CHECKING:
    pass


def _summary_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", help="a study database (SQLite), opened read-only")
    p.add_argument("--format", default="table", choices=("table", "csv", "md", "json"))
    p.add_argument("--study", default=None, help="one study by name (default: every study of "
                   "the database, each apart)")
    p.add_argument("--pool", action="store_true", help="pool the runs of the studies into one "
                   "table (only meaningful for studies of the same task and settings)")
    p.add_argument("--list", action="store_true", help="list the database's studies and their "
                   "runs' states")
    p.add_argument("--cross-task", action="store_true", help="only the cross-task view of a "
                   "study of several tasks: each metric's mean rank of SR per optimiser")
    p.add_argument("--matrix", action="store_true", help="compact: a row per (task, "
                   "optimiser), a column per metric, each cell 'SR (median TS)'")


def _summary_run(args: argparse.Namespace) -> dict[str, object]:
    from ..study.store import Store
    from ..study.summary import format_cross_task, format_summary, summarize

    with Store(args.db, readonly=True) as store:
        studies = store.studies()
        if args.list:
            rows = [[s["name"], str(sum(s["states"].values())), str(s["states"].get("done", 0)),
                     str(s["states"].get("running", 0)), str(s["states"].get("failed", 0))]
                    for s in studies]
            text = (json.dumps(studies, indent=2) if args.json else
                    _table(["study", "runs", "done", "not finished", "errored"], rows))
            return {"text": text, "cells": 0}
        cells = summarize(store, args.study, pool=args.pool)
    for s in studies:  # on stderr: the table on stdout stays machine-readable
        if args.study is not None and s["name"] != args.study:
            continue
        states = s["states"]
        total, done = sum(states.values()), states.get("done", 0)
        if done < total:
            print(f"stlopt summary: study {s['name']!r} is partial: {done} of {total} runs "
                  f"done ({states.get('running', 0)} not finished, {states.get('failed', 0)} "
                  "errored); the table covers the done runs; re-running `stlopt study` on "
                  "the same database resumes the rest", file=sys.stderr)
    if not cells:
        print(f"stlopt summary: {args.db}: no finished run yet", file=sys.stderr)
    fmt = "json" if args.json else args.format
    if args.cross_task:
        if cells and len({(c.study, c.task) for c in cells}) == len({c.study for c in cells}):
            raise UsageError("--cross-task: no study of the selection has finished runs on "
                             "more than one task")
        return {"text": format_cross_task(cells, fmt), "cells": len(cells)}
    if args.matrix:
        from ..study.summary import format_matrix

        return {"text": format_matrix(cells, fmt), "cells": len(cells)}
    return {"text": format_summary(cells, fmt), "cells": len(cells)}


# ------------------------------------------------------------------- report
def _report_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", help="a study database (SQLite)")
    p.add_argument("-o", "--out", default="report", help="output folder (default report/)")
    p.add_argument("--study", default=None, help="the study's name (needed when the database "
                   "holds several)")
    p.add_argument("--properties", default=None, metavar="JSON",
                   help="the measured Table I (stlopt properties --out FILE)")


def _report_run(args: argparse.Namespace) -> dict[str, object]:
    from ..report.html import write_report

    out = _output(args.out, folder=True)
    if args.properties is not None and not Path(args.properties).is_file():
        raise UsageError(f"no properties file {args.properties!r}: make it first with "
                         f"`stlopt properties --out {args.properties}`")
    left_out: list[tuple[str, str]] = []
    index = write_report(args.db, out, study=args.study, properties=args.properties,
                         left_out=left_out)
    return {"index": str(index), "files": sorted(p.name for p in index.parent.iterdir()),
            "left_out": [{"figure": f, "why": why} for f, why in left_out]}


def _report_show(r: dict[str, object]) -> str:
    """The files written, and each figure left out with why (the page says it too)."""
    return "\n".join([f"wrote {r['index']} ({len(r['files'])} files)",
                      *(f"not drawn: {x['figure']}: {x['why']}" for x in r["left_out"])])


# ------------------------------------------------------------------- properties
def _properties_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--metric", action="append", default=None, metavar="NAME",
                   help="a metric to audit (repeatable; default: the six of Table I)")
    p.add_argument("--samples", type=int, default=200, help="random cases per cell "
                   "(gradient ascent: a tenth as many starts; default 200)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--format", default="table", choices=("table", "md", "json"))
    p.add_argument("--out", default=None, metavar="JSON", help="also save the cells as JSON "
                   "(stlopt report --properties reads it)")


def _properties_run(args: argparse.Namespace) -> dict[str, object]:
    from ..properties.audit import audit
    from ..properties.table import counterexamples, format_table

    metrics = tuple(args.metric) if args.metric else METRICS.audited()
    for m in metrics:
        METRICS[m]
    if args.samples < 1:
        raise UsageError(f"--samples must be at least 1, got {args.samples}")
    if args.out:
        _output(args.out)  # before the work, not after it
    total = len(metrics) * 5
    bar = _progress(total, initial=0, disable=args.json)
    bar.set_description("properties")

    def step(metric: str, prop: str) -> None:
        bar.set_postfix_str(f"{metric}: {prop}")
        bar.update(1)

    try:
        cells = audit(metrics, samples=args.samples, seed=args.seed, progress=step)
    finally:
        bar.close()
    if args.out:
        Path(args.out).write_text(format_table(cells, "json"))
    fmt = "json" if args.json else args.format
    return {"text": format_table(cells, fmt),
            "details": "" if fmt == "json" else counterexamples(cells)}


# ------------------------------------------------------------------- episodes
# ------------------------------------------------------------------- export
def _export_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", help="a study database")
    p.add_argument("out", help="the new database file to write")
    p.add_argument("--compact", action="store_true", help="keep the traces of only the runs "
                   "the report draws (every value is kept): a small file to report from, "
                   "not to resume")


def _export_run(args: argparse.Namespace) -> dict[str, object]:
    from ..study.store import Store

    with Store(args.db, readonly=True) as store:
        studies = store.studies()
        keep = None
        if args.compact:
            from ..report.html import traced_runs

            keep = traced_runs(store)
        damage = store.damage()
        store.export(args.out, keep_traces=keep)
    for problem in damage:  # the copy carries the damage along: say so, once per finding
        print(f"stlopt export: warning: {args.db} is damaged, and so is the copy: {problem}",
              file=sys.stderr)
    return {"out": args.out, "compact": args.compact, "damage": damage, "studies": [
        {"name": s["name"], "runs": s.get("states", {})} for s in studies]}


def _export_show(r: dict[str, object]) -> str:
    lines = [f"wrote {r['out']}"]
    for s in r["studies"]:
        states = ", ".join(f"{n} {k}" for k, n in sorted(s["runs"].items())) or "no runs"
        lines.append(f"  study {s['name']!r}: {states}")
    if r.get("compact"):
        lines.append(f"a compact copy (traces of the report's runs only): stlopt report "
                     f"{r['out']} -o report, stlopt summary {r['out']}")
    else:
        lines.append("resume anywhere with the same study file and stlopt version: "
                     f"stlopt study STUDY.toml --db {r['out']}")
    return "\n".join(lines)


def _episodes_args(p: argparse.ArgumentParser) -> None:
    pass


def _episodes_run(args: argparse.Namespace) -> dict[str, object]:
    from ..episodes import paper_episodes

    if args.command == "demo":
        print("stlopt demo is now `stlopt episodes` (`make demo` runs a study); the old name "
              "will go", file=sys.stderr)
    return paper_episodes()


def _episodes_show(result: dict[str, object]) -> str:
    headers = ["metric", *result["traces"]]
    rows = [(m, *vals) for m, vals in result["table"].items()]
    rows.append(("satisfied", *result["satisfied"]))
    return (f"specification: {result['spec']}\n\n" + _table(headers, rows) +
            f"\n\n{result['note']}")
