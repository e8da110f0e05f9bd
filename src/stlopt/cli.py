"""The ``stlopt`` command: a table of sub-commands over the public API.

Each command is an ``(add_arguments, run)`` pair in `COMMANDS`; `run` returns a
result dict that the shared formatter prints as a table or, with ``--json``, as JSON.
Every `stlopt.Error` becomes a message on stderr and exit code 1, never a traceback.
Heavy imports (torch, mujoco) belong inside the commands that need them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import METRICS, Error, Trace, parse, robustness, satisfied
from .spec.transforms import horizon

__all__ = ["main", "COMMANDS"]


class UsageError(Error):
    """A command line that cannot be carried out."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


# ------------------------------------------------------------------- helpers
def _read_spec(spec: str) -> tuple[str, str]:
    """SPEC is a file when such a file exists, else the specification text itself."""
    path = Path(spec)
    try:
        if path.is_file():
            return path.read_text(), str(path)
    except OSError:
        pass
    return spec, "spec"


def _parse_params(items: Sequence[str]) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--param takes NAME=VALUE, got {item!r}")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            params[key.strip()] = value.strip()
    return params


def _parse_bounds(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items:
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            if not (sep and sep2):
                raise ValueError
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise UsageError(f"--bounds takes CHANNEL=LO:HI, got {item!r}") from None
    return out


def _metric_names(metric: str) -> list[str]:
    if metric == "all":
        return list(METRICS)
    METRICS[metric]  # raises with suggestions
    return [metric]


def _fmt(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        return f"{float(value):.6g}" if math.isfinite(value) else str(float(value))
    return str(value)


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    cells = [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    sep = "  ".join("-" * w for w in widths)
    body = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    return "\n".join([line, sep, *body])


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.floating | float):
        v = float(value)
        return v if math.isfinite(v) else str(v)
    if isinstance(value, np.integer):
        return int(value)
    return value


# ------------------------------------------------------------------- eval
def _eval_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="a specification file, or the specification text")
    p.add_argument("trace", help="a CSV file: a time column (t/time/first) and one per channel")
    p.add_argument("--metric", default="space", help="a metric name or 'all' (default: space)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a metric parameter, e.g. k=20 (repeatable)")
    p.add_argument("--at", default=None,
                   help="a time in seconds, or 'all' for the robustness signal (default: t0)")
    p.add_argument("--out", default=None, help="with --at all: write the signal to this CSV")
    p.add_argument("--bounds", action="append", default=[], metavar="CH=LO:HI",
                   help="channel bounds for normalising metrics (repeatable)")
    p.add_argument("--resample", type=float, default=None, metavar="DT",
                   help="interpolate non-uniform time stamps onto a grid of step DT")
    p.add_argument("--time-column", default=None, help="name of the CSV's time column")


def _eval_run(args: argparse.Namespace) -> dict[str, Any]:
    text, source = _read_spec(args.spec)
    formula = parse(text, source=source)
    trace = Trace.from_csv(args.trace, time_column=args.time_column, resample=args.resample,
                           bounds=_parse_bounds(args.bounds))
    params = _parse_params(args.param)
    names = _metric_names(args.metric)
    known = {p.name for n in names for p in METRICS[n].param_specs}
    stray = sorted(set(params) - known)
    if len(names) > 1 and stray:
        raise UsageError(f"no metric takes the parameter(s) {', '.join(stray)}"
                         f"; parameters: {', '.join(sorted(known)) or 'none'}")
    single = len(names) == 1
    at: float | str | None = args.at
    if at is not None and at != "all":
        try:
            at = float(at)
        except ValueError:
            raise UsageError(f"--at takes a time in seconds or 'all', got {args.at!r}") from None
    if args.out and at != "all":
        raise UsageError("--out writes the robustness signal: use it with --at all")
    result: dict[str, Any] = {
        "spec": source if source != "spec" else text,
        "trace": args.trace,
        "samples": trace.T,
        "horizon": horizon(formula),
        "at": "all" if at == "all" else (trace.t0 if at is None else at),
        "metrics": {},
    }
    if at == "all":
        sat = satisfied(formula, trace, at="all")
        columns = {"t": trace.t}
        for name in names:
            sig = robustness(formula, trace, name, at="all", **_params_for(name, params, single))
            columns[name] = np.asarray(sig.values)
            result["metrics"][name] = {"min": float(np.min(sig.values)),
                                       "max": float(np.max(sig.values))}
        columns["satisfied"] = np.asarray(sat.values).astype(int)
        columns["complete"] = sig.complete.astype(int)
        csv_text = _csv(columns)
        if args.out:
            Path(args.out).write_text(csv_text)
            result["out"] = args.out
        else:
            result["csv"] = csv_text
        result["complete_samples"] = int(sig.complete.sum())
        return result
    result["satisfied"] = bool(satisfied(formula, trace, at=at))
    for name in names:
        own = _params_for(name, params, single)
        value = robustness(formula, trace, name, at=at, **own)
        result["metrics"][name] = {"robustness": float(value),
                                   "params": METRICS[name].resolve_params(own)}
    return result


def _params_for(name: str, params: dict[str, Any], single: bool) -> dict[str, Any]:
    """A single metric gets every parameter (so a wrong one is an error naming it);
    with --metric all, each metric takes only the parameters it knows."""
    if single:
        return params
    specs = {p.name for p in METRICS[name].param_specs}
    return {k: v for k, v in params.items() if k in specs}


def _csv(columns: dict[str, np.ndarray]) -> str:
    names = list(columns)
    rows = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(f"{v:.10g}" for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def _eval_show(result: dict[str, Any]) -> str:
    if "csv" in result:
        return result["csv"].rstrip("\n")
    if "out" in result:
        rows = [(m, v["min"], v["max"]) for m, v in result["metrics"].items()]
        return (_table(["metric", "min", "max"], rows) +
                f"\nwrote {result['samples']} samples to {result['out']} "
                f"({result['complete_samples']} with the full horizon)")
    rows = [(m, v["robustness"]) for m, v in result["metrics"].items()]
    return (_table(["metric", "robustness"], rows) +
            f"\nsatisfied: {_fmt(result['satisfied'])}  (at t = {result['at']:g} s)")


# ------------------------------------------------------------------- simulate
def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help="a task file (TOML), e.g. src/stlopt/tasks/paper.toml")
    p.add_argument("--env", default=None, help="planar or panda (default: the task's)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--nominal", action="store_true", help="the task's nominal parameters "
                       "(the default)")
    which.add_argument("--params", default=None, metavar="d1=5,d2=5,...",
                       help="parameter values; unnamed ones keep their nominal value")
    p.add_argument("--seed", type=int, default=None, help="seed of the execution noise")
    p.add_argument("--plot", default=None, metavar="PNG", help="draw the path and x(t), y(t)")
    p.add_argument("--render", default=None, metavar="PNG",
                   help="a picture of the arm with the regions and the path (panda only)")
    p.add_argument("--out", default=None, metavar="CSV", help="write the trace")


def _parse_assignments(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[key.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--params takes NAME=VALUE,NAME=VALUE,..., got {item!r}") from None
    return out


def _simulate_run(args: argparse.Namespace) -> dict[str, Any]:
    import time as _time

    from .tasks import load_task

    task = load_task(args.task)
    params = task.params_from(_parse_assignments(args.params) if args.params else {})
    env = task.make_env(args.env)
    start = _time.perf_counter()
    trace = env.run(params, seed=args.seed)
    sim_seconds = _time.perf_counter() - start
    result: dict[str, Any] = {
        "task": task.name, "environment": env.name,
        "params": dict(zip(task.param_names, map(float, params), strict=True)),
        "seed": args.seed, "samples": trace.T, "duration": trace.t_end,
        "sim_seconds": sim_seconds,
        "satisfied": bool(satisfied(task.formula, trace)),
        "metrics": {},
    }
    for name in METRICS:
        try:
            value = robustness(task.formula, trace, name, **task.metric_params.get(name, {}))
            result["metrics"][name] = float(value)
        except Error as exc:  # a metric that cannot score this task says why
            result["metrics"][name] = f"n/a: {exc}"
    if args.plot:
        from .report.episode import plot_episode

        result["plot"] = str(plot_episode(trace, task.formula, args.plot,
                                          title=f"{task.name} on {env.name}"))
    if args.render:
        if not hasattr(env, "render"):
            raise UsageError(f"--render needs an environment that renders (panda), not "
                             f"{env.name!r}")
        result["render"] = str(env.render(params, args.render, formula=task.formula,
                                          trace=trace))
    if args.out:
        Path(args.out).write_text(_csv({"t": trace.t, **{k: np.asarray(v) for k, v in
                                                         trace.channels.items()}}))
        result["out"] = args.out
    return result


def _simulate_show(result: dict[str, Any]) -> str:
    params = ", ".join(f"{k}={v:g}" for k, v in result["params"].items())
    rows = [(m, v) for m, v in result["metrics"].items()]
    lines = [f"{result['task']} on {result['environment']}: {params}",
             f"{result['samples']} samples over {result['duration']:g} s, simulated in "
             f"{result['sim_seconds']:.3f} s", "", _table(["metric", "robustness"], rows),
             f"satisfied: {_fmt(result['satisfied'])}"]
    lines += [f"wrote {result[k]}" for k in ("plot", "render", "out") if k in result]
    return "\n".join(lines)


# ------------------------------------------------------------------- optimize
def _optimize_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help="a task file (TOML)")
    p.add_argument("--metric", default="smooth", help="the metric to maximise (default smooth)")
    p.add_argument("--optimizer", default="bo", help="bo, cma, random or gradient (default bo)")
    p.add_argument("--budget", type=int, default=60, help="evaluations (default 60)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env", default=None, help="planar or panda (default: the task's)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of the metric, e.g. k1=20 (repeatable)")
    p.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                   help="an optimiser option, e.g. sigma0=0.3 (repeatable)")
    p.add_argument("--db", default=None, help="store the run's evaluations in this SQLite file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _optimize_run(args: argparse.Namespace) -> dict[str, Any]:
    from .study.run import RunSpec, run_optimization
    from .study.runner import single_thread
    from .tasks import load_task

    single_thread()  # one BLAS / torch thread, as in study workers (design.md)
    task = load_task(args.task)
    spec = RunSpec(task=task, metric=args.metric, optimizer=args.optimizer, seed=args.seed,
                   budget=args.budget, env=args.env, metric_params=_parse_params(args.param),
                   options=_parse_params(args.option))
    store = run_id = None
    if args.db:
        from .study.store import Store

        store = Store(args.db)
        study = store.study("optimize", {"command": "optimize"})
        key = (f"{task.name}/{spec.env_name}/{spec.metric}{sorted(spec.metric_params.items())}"
               f"/{spec.optimizer}{sorted(spec.options.items())}/seed={spec.seed}")
        run_id = store.run(study, key, spec, Path(args.task).read_text())
    done = store.evaluations(run_id) if store is not None else []
    bar = _progress(args.budget, initial=len(done), disable=args.no_progress or args.json)
    state = {"best": max((e.value for e in done), default=-math.inf),
             "sat": any(e.satisfied for e in done)}

    def seen(ev: Any) -> None:
        if store is not None:
            store.add(run_id, ev)
        state["best"] = max(state["best"], ev.value)
        state["sat"] = state["sat"] or ev.satisfied
        sat = "yes" if state["sat"] else "no"
        bar.set_postfix_str(f"best {state['best']:.4g}, satisfied {sat}")
        bar.update(1)

    try:
        result = run_optimization(spec, on_evaluation=seen, done=done)
    except BaseException as exc:
        if store is not None and not isinstance(exc, KeyboardInterrupt):
            store.finish(run_id, error=str(exc))
        raise
    finally:
        bar.close()
    if store is not None:
        store.finish(run_id)
    best = result.best
    return {
        "task": task.name, "environment": spec.env_name, "metric": spec.metric,
        "optimizer": spec.optimizer, "seed": spec.seed, "budget": spec.budget,
        "best_value": best.value, "best_index": best.index + 1,
        "best_params": dict(zip(task.param_names, map(float, best.params), strict=True)),
        "best_satisfied": best.satisfied,
        "SR": result.success_rate, "TS": result.first_success,
        "wall_time": result.wall_time, "db": args.db,
        "values": [e.value for e in result.evaluations],
        "satisfied": [e.satisfied for e in result.evaluations],
    }


def _progress(total: int, *, initial: int, disable: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=disable, unit="eval", file=sys.stderr,
                dynamic_ncols=True, desc="optimize")


def _optimize_show(r: dict[str, Any]) -> str:
    params = ", ".join(f"{k}={v:.4g}" for k, v in r["best_params"].items())
    ts = r["TS"] if r["TS"] is not None else "fail"
    return "\n".join([
        f"{r['optimizer']} on {r['task']} ({r['environment']}), metric {r['metric']}, "
        f"seed {r['seed']}: {r['budget']} evaluations in {r['wall_time']:.1f} s",
        f"best {r['metric']} = {r['best_value']:.6g} at evaluation {r['best_index']} "
        f"(satisfied: {_fmt(r['best_satisfied'])})",
        f"best parameters: {params}",
        f"SR = {100 * r['SR']:.1f}% ({sum(r['satisfied'])} of {r['budget']} satisfy), TS = {ts}",
    ] + ([f"stored in {r['db']}"] if r["db"] else []))


# ------------------------------------------------------------------- study
def _study_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="a study file (TOML), e.g. examples/paper-study.toml")
    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.add_argument("--executor", default="local", help="local (process pool) or ray")
    p.add_argument("--address", default=None, help="with --executor ray: the cluster address")
    p.add_argument("--db", default="results.db", help="the SQLite store (default results.db)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _study_run(args: argparse.Namespace) -> dict[str, Any]:
    from .study.runner import run_study
    from .study.spec import load_study
    from .study.store import Store
    from .study.summary import format_summary, summarize

    study = load_study(args.study)
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    result = run_study(study, args.db, workers=args.workers, executor=args.executor,
                       address=args.address, source=args.study,
                       base=Path(args.study).resolve().parent,
                       progress=not (args.no_progress or args.json))
    store = Store(args.db)
    try:
        cells = summarize(store, study.name)
    finally:
        store.close()
    result["table"] = format_summary(cells, "table")
    result["summary"] = [dataclasses.asdict(c) for c in cells]
    return result


def _study_show(r: dict[str, Any]) -> str:
    lines = [f"study {r['study']}: {r['runs']} runs ({r['resumed_from']} already done) in "
             f"{r['wall_time']:.1f} s, stored in {r['db']}", "", r["table"]]
    if r["failed"]:
        lines += ["", f"{len(r['failed'])} run(s) failed:"] + [f"  {e}" for e in r["failed"]]
    return "\n".join(lines)


def _summary_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", help="a study database (SQLite)")
    p.add_argument("--format", default="table", choices=("table", "csv", "md", "json"))
    p.add_argument("--study", default=None, help="the study's name (default: every study)")


def _summary_run(args: argparse.Namespace) -> dict[str, Any]:
    from .study.store import Store
    from .study.summary import format_summary, run_states, summarize

    if not Path(args.db).is_file():
        raise UsageError(f"no database {args.db!r}")
    store = Store(args.db)
    try:
        cells = summarize(store, args.study)
        states = run_states(store, args.study)
    finally:
        store.close()
    total, done = sum(states.values()), states.get("done", 0)
    if done < total:  # on stderr: the table on stdout stays machine-readable
        print(f"stlopt summary: partial study: {done} of {total} runs done "
              f"({states.get('running', 0)} not finished, {states.get('failed', 0)} failed); "
              "the table covers the done runs; re-running `stlopt study` on the same "
              "database resumes the rest", file=sys.stderr)
    fmt = "json" if args.json else args.format
    return {"text": format_summary(cells, fmt), "cells": len(cells)}


# ------------------------------------------------------------------- report
def _report_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", help="a study database (SQLite)")
    p.add_argument("-o", "--out", default="report", help="output folder (default report/)")
    p.add_argument("--study", default=None, help="the study's name (default: the latest)")
    p.add_argument("--properties", default=None, metavar="JSON",
                   help="the measured Table I (stlopt properties --out FILE)")


def _report_run(args: argparse.Namespace) -> dict[str, Any]:
    from .report.html import write_report

    if not Path(args.db).is_file():
        raise UsageError(f"no database {args.db!r}")
    index = write_report(args.db, args.out, study=args.study, properties=args.properties)
    return {"index": str(index), "files": sorted(p.name for p in index.parent.iterdir())}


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


def _properties_run(args: argparse.Namespace) -> dict[str, Any]:
    from .properties.audit import AUDITED_METRICS, audit
    from .properties.table import counterexamples, format_table

    metrics = tuple(args.metric) if args.metric else AUDITED_METRICS
    for m in metrics:
        METRICS[m]
    if args.samples < 1:
        raise UsageError(f"--samples must be at least 1, got {args.samples}")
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


# ------------------------------------------------------------------- demo
def _demo_args(p: argparse.ArgumentParser) -> None:
    pass


def _demo_run(args: argparse.Namespace) -> dict[str, Any]:
    from .demo import paper_demo

    return paper_demo()


def _demo_show(result: dict[str, Any]) -> str:
    headers = ["metric", *result["traces"]]
    rows = [(m, *vals) for m, vals in result["table"].items()]
    rows.append(("satisfied", *result["satisfied"]))
    return (f"specification: {result['spec']}\n\n" + _table(headers, rows) +
            f"\n\n{result['note']}")


# ------------------------------------------------------------------- table
Command = tuple[str, Callable[[argparse.ArgumentParser], None],
                Callable[[argparse.Namespace], dict[str, Any]],
                Callable[[dict[str, Any]], str]]

COMMANDS: dict[str, Command] = {
    "eval": ("evaluate a specification on a trace", _eval_args, _eval_run, _eval_show),
    "simulate": ("run one episode of a task and score it under every metric",
                 _simulate_args, _simulate_run, _simulate_show),
    "optimize": ("maximise a metric over a task's parameters with one optimiser",
                 _optimize_args, _optimize_run, _optimize_show),
    "study": ("run (or resume) a grid of runs from a study file", _study_args, _study_run,
              _study_show),
    "summary": ("Table II of a study database: SR and TS per metric and optimiser",
                _summary_args, _summary_run, lambda r: r["text"]),
    "report": ("write the HTML report of a study database", _report_args, _report_run,
               lambda r: f"wrote {r['index']} ({len(r['files'])} files)"),
    "properties": ("measure the metric properties of the paper's Table I", _properties_args,
                   _properties_run,
                   lambda r: r["text"] + ("\n\n" + r["details"] if r["details"] else "")),
    "demo": ("two episodes of the paper task (planar), scored under every metric", _demo_args,
             _demo_run, _demo_show),
}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="stlopt", description="STL robustness and task optimisation")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"stlopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (help_text, add_args, _, _) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        add_args(p)
        p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        _, _, run, show = COMMANDS[args.command]
        result = run(args)
    except Error as exc:
        print(f"stlopt: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("stlopt: interrupted; every completed evaluation is stored (with --db), and "
              "re-running the same command resumes", file=sys.stderr)
        return 130
    if args.json and args.command in ("summary", "properties"):
        print(result["text"])
    elif args.json:
        print(json.dumps(_jsonable(result), indent=2))
    else:
        print(show(result))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
