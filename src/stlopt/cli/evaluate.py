"""``stlopt eval`` (a trace, a log, many logs, dense time) and ``stlopt monitor``
(samples in, values out as soon as they are known)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import METRICS, Error, Trace, parse, robustness, satisfied
from ..stl.transforms import horizon
from .common import (
    UsageError,
    _csv,
    _fmt,
    _log_options,
    _metric_names,
    _na,
    _output,
    _params_for,
    _parse_at,
    _parse_bounds,
    _parse_params,
    _read_spec,
    _table,
    _when,
)

if TYPE_CHECKING:
    from ..logs.csvlog import CsvRows
    from ..stl import Formula


# ------------------------------------------------------------------- eval
def _eval_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="a specification file, or the specification text")
    p.add_argument("trace", nargs="+", help="a log: CSV (a time column, t or time, or "
                   "--time-column, and one per channel), .npy, Parquet, a bag (.mcap, .db3, "
                   ".bag, a rosbag2 folder); or several, or a quoted glob ('logs/*.csv'): "
                   "one row per log")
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
    p.add_argument("--interpolation", default=None, metavar="hold|linear[,CH=hold|linear]",
                   help="dense time, each channel on its own stamps: zero-order hold, or the "
                   "exact value of the piecewise-linear signal; per channel: linear,gear=hold "
                   "(space only; bags: hold unless given)")
    p.add_argument("--channel", action="append", default=[], metavar="NAME=/TOPIC.FIELD",
                   help="a bag field as a channel, e.g. x=/odom.pose.pose.position.x "
                   "(repeatable; else TOPIC__FIELD names: odom__pose_pose_position_x)")
    p.add_argument("--stamp", choices=("log", "header"), default="log",
                   help="bags: the receive times (log, default) or the messages' "
                   "header.stamp (when the sensor measured)")
    p.add_argument("--chunk", type=int, default=None, metavar="ROWS",
                   help="evaluate in chunks of ROWS rows (.npy and Parquet always are; a CSV "
                   "with --chunk is streamed): memory is one chunk plus the horizon")
    p.add_argument("--jobs", type=int, default=None,
                   help="a glob of logs: processes (default: one per core)")
    p.add_argument("--executor", choices=("local", "ray"), default=None,
                   help="a glob of logs: a local process pool (default) or Ray tasks")
    p.add_argument("--results", default=None, metavar="FILE.jsonl",
                   help="a glob of logs: append each row here; a re-run skips the logs "
                   "already there")


def _eval_run(args: argparse.Namespace) -> dict[str, object]:
    import glob

    from ..logs.bags import is_bag

    text, source = _read_spec(args.spec)
    formula = parse(text, source=source)
    logs = args.trace
    many = len(logs) > 1 or glob.has_magic(logs[0])
    if not many and (args.jobs is not None or args.results or args.executor):
        raise UsageError("--jobs, --executor and --results are for many logs: give several, "
                         "or a quoted glob ('logs/*.csv')")
    if args.resample is not None and args.interpolation:
        raise UsageError("--resample puts the log on a grid; --interpolation evaluates it on "
                         "its own stamps: give one")
    if many:
        return _eval_many(args, formula, text, source)
    args.trace = logs[0]
    path = Path(args.trace)
    if (args.interpolation or is_bag(path) or path.is_dir() or args.chunk is not None
            or path.suffix.lower() in (".npy", ".parquet", ".pq")):
        return _eval_log(args, formula, text, source)
    if args.channel or args.stamp != "log":
        raise UsageError("--channel and --stamp are for bags; the log is not a bag")
    return _eval_csv(args, formula, text, source)


def _eval_csv(args: argparse.Namespace, formula: Formula, text: str, source: str
              ) -> dict[str, object]:
    """One CSV log read whole into a `Trace`: the value at ``--at`` (default t0) under
    each metric, or with ``--at all`` the robustness signal as CSV."""
    trace = Trace.from_csv(args.trace, time_column=args.time_column, resample=args.resample,
                           bounds=_parse_bounds(args.bounds))
    params = _parse_params(args.param)
    names = _metric_names(args.metric)
    known = {p.name for n in names for p in METRICS[n].param_specs} | {
        a for n in names for a in METRICS[n].aliases}
    stray = sorted(set(params) - known)
    if len(names) > 1 and stray:
        raise UsageError(f"no metric takes the parameter(s) {', '.join(stray)}"
                         f"; parameters: {', '.join(sorted(known)) or 'none'}")
    at = _parse_at(args.at)
    if args.out and at != "all":
        raise UsageError("--out writes the robustness signal: use it with --at all")
    out_path = _output(args.out) if args.out else None
    result: dict[str, object] = {
        "spec": source if source != "spec" else text,
        "trace": args.trace,
        "samples": trace.T,
        "horizon": horizon(formula),
        "at": "all" if at == "all" else (trace.t0 if at is None else at),
        "metrics": {},
    }
    if at == "all":
        return _eval_csv_signal(args, formula, trace, names, params, out_path, result)
    result["satisfied"] = bool(satisfied(formula, trace, at=at))
    single = len(names) == 1
    for name in names:
        own = _params_for(name, params, single)
        try:
            value = robustness(formula, trace, name, at=at, **own)
        except Error as exc:
            if single:
                raise
            result["metrics"][name] = {"robustness": None, "n/a": _na(name, exc)}
            continue
        result["metrics"][name] = {"robustness": float(value),
                                   "params": METRICS[name].resolve_params(own)}
    return result


def _eval_csv_signal(args: argparse.Namespace, formula: Formula, trace: Trace,
                     names: list[str], params: dict[str, object], out_path: Path | None,
                     result: dict[str, object]) -> dict[str, object]:
    """``--at all`` on a CSV log: one column per metric (with ``--metric all``, a metric
    that cannot score is a note in the result, not an error), ``satisfied`` and
    ``complete``, written to ``--out`` or returned as the result's ``csv``."""
    single = len(names) == 1
    sat = satisfied(formula, trace, at="all")
    columns = {"t": trace.t}
    complete = None
    for name in names:
        try:
            sig = robustness(formula, trace, name, at="all",
                             **_params_for(name, params, single))
        except Error as exc:
            if single:
                raise
            result["metrics"][name] = {"min": None, "max": None, "n/a": _na(name, exc)}
            continue
        columns[name] = np.asarray(sig.values)
        complete = sig.complete
        result["metrics"][name] = {"min": float(np.min(sig.values)),
                                   "max": float(np.max(sig.values))}
    columns["satisfied"] = np.asarray(sat.values).astype(int)
    if complete is None:
        raise UsageError("no metric could score this trace")
    columns["complete"] = complete.astype(int)
    csv_text = _csv(columns, step=trace.dt)
    if out_path is not None:
        out_path.write_text(csv_text)
        result["out"] = args.out
    else:
        result["csv"] = csv_text
    result["complete_samples"] = int(complete.sum())
    clipped = trace.T - result["complete_samples"]
    if clipped and any(not np.all(np.isfinite(c)) for c in columns.values()):
        result["note"] = (f"the last {clipped} samples have complete=0: their windows reach "
                          "past the trace end and are cut there; -inf is the value of an "
                          "empty F or U window, +inf of an empty G or R window")
        if out_path is None and not args.json:  # stdout stays CSV
            print(f"stlopt: note: {result['note']}", file=sys.stderr)
    return result


def _eval_log(args: argparse.Namespace, formula: Formula, text: str, source: str
              ) -> dict[str, object]:
    """One log read by `stlopt.logs` (npy / Parquet in chunks, bags and ``--interpolation``
    in dense time): the JSON of a CSV's ``eval``, plus the extremes over the log."""
    from ..logs import evaluate_file, evaluate_log

    if args.resample is not None:
        raise UsageError("--resample is for CSV logs; a bag or --interpolation evaluates each "
                         "channel on its own stamps")
    params = _parse_params(args.param)
    names = _metric_names(args.metric)
    single = len(names) == 1
    opts = _log_options(args)
    from ..logs.bags import is_bag

    if args.at is not None and (args.interpolation or is_bag(Path(args.trace))):
        return _eval_dense_at(args, formula, text, source, names, opts)
    if args.at == "all":
        if not args.out or args.interpolation or not args.out.endswith(".npy"):
            raise UsageError("--at all on a .npy or Parquet log writes the signal with --out "
                             "FILE.npy (one metric); a dense-time signal (--interpolation, "
                             "bags) is piecewise: use stlopt.logs.Log(...).signal")
        if not single:
            raise UsageError("--at all --out writes one metric's signal; give --metric")
        r = evaluate_log(formula, args.trace, names[0], time_column=args.time_column,
                         out=_output(args.out), bounds=opts.get("bounds"),
                         **({"chunk": opts["chunk"]} if "chunk" in opts else {}),
                         **_params_for(names[0], params, True))
        return {"spec": source if source != "spec" else text, "trace": args.trace,
                "samples": r.samples, "horizon": r.horizon, "at": "all", "out": args.out,
                "metrics": {names[0]: {"min": r.min, "max": r.max}},
                "complete_samples": r.complete}
    if args.out:
        raise UsageError("--out writes the robustness signal: use it with --at all")
    if args.at is not None:
        raise UsageError("--at on a .npy or Parquet log: the value is at the first sample, "
                         "with the extremes over the log; --at all --out FILE.npy writes "
                         "the signal")
    result: dict[str, object] = {"spec": source if source != "spec" else text,
                              "trace": args.trace, "metrics": {}}
    first = None
    for name in names:
        try:
            r = evaluate_file(formula, args.trace, name, progress=None, **opts,
                              **_params_for(name, params, single))
        except Error as exc:
            if single:
                raise
            result["metrics"][name] = {"robustness": None, "n/a": _na(name, exc)}
            continue
        first = first or r
        result["metrics"][name] = {"robustness": r.robustness,
                                   "params": METRICS[name].resolve_params(
                                       _params_for(name, params, single)),
                                   "min": r.min, "t_min": r.t_min, "max": r.max,
                                   "t_max": r.t_max}
    if first is None:
        raise UsageError("no metric could score this log")
    result.update(samples=first.samples, horizon=first.horizon, at=first.t0,
                  satisfied=first.satisfied, complete_samples=first.complete,
                  interpolation=first.interpolation)
    return result


def _eval_dense_at(args: argparse.Namespace, formula: Formula, text: str, source: str,
                   names: list[str], opts: dict[str, object]) -> dict[str, object]:
    """``--at T`` / ``--at all`` in dense time: the value at T, or the signal's breakpoints
    as CSV (held: the value from each time to the next; linear: the vertices)."""
    from ..logs import Log
    from ..logs.batch import interpolation_text
    from ..logs.csvlog import time_text
    from ..stl.transforms import channels

    if len(names) != 1 or not METRICS[names[0]].min_max:
        raise UsageError("dense time (--interpolation, bags) evaluates space robustness "
                         "only: give --metric space")
    kind = opts.get("interpolation") or "hold"
    log = Log.read(args.trace, time_column=args.time_column,
                   names=sorted(channels(formula)), fields=opts.get("fields"),
                   stamp=opts.get("stamp", "log"))
    result: dict[str, object] = {"spec": source if source != "spec" else text,
                              "trace": args.trace, "horizon": horizon(formula),
                              "interpolation": interpolation_text(kind)}
    if args.at != "all":
        if args.out:
            raise UsageError("--out writes the robustness signal: use it with --at all")
        try:
            at = float(args.at)
            if not math.isfinite(at):
                raise ValueError
        except ValueError:
            raise UsageError(f"--at takes a finite time in seconds or 'all', got "
                             f"{args.at!r}") from None
        value = log.robustness(formula, interpolation=kind, at=at)
        result.update(at=at, satisfied=value > 0,
                      metrics={"space": {"robustness": value, "params": {}}})
        return result
    sig = log.signal(formula, interpolation=kind)
    lines = ["t,space"] + [f"{time_text(log.origin + t, 1e-9)},{v:.10g}"
                           for t, v in zip(sig.t, sig.v, strict=True)]
    csv_text = "\n".join(lines) + "\n"
    result.update(at="all", samples=int(sig.t.size), complete_samples=int(sig.t.size),
                  metrics={"space": {"min": float(sig.v.min()), "max": float(sig.v.max())}})
    if args.out:
        _output(args.out).write_text(csv_text)
        result["out"] = args.out
    else:
        result["csv"] = csv_text
    return result


def _eval_many(args: argparse.Namespace, formula: Formula, text: str, source: str
               ) -> dict[str, object]:
    from ..logs import evaluate_logs

    for flag, value in (("--at", args.at), ("--out", args.out),
                        ("--resample", args.resample)):
        if value is not None:
            raise UsageError(f"{flag} is for one log; many logs give one row each")
    names = _metric_names(args.metric)
    if len(names) != 1:
        raise UsageError("many logs are scored under one metric: give --metric NAME")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs takes a positive number of processes, got {args.jobs}")
    params = _parse_params(args.param)
    if args.executor == "ray" and args.jobs is not None:
        raise UsageError("--jobs sizes the local pool; Ray schedules its own workers")
    rows = evaluate_logs(formula, args.trace, names[0], jobs=args.jobs,
                         executor=args.executor or "local",
                         results=args.results, **_log_options(args), **params)
    return {"spec": source if source != "spec" else text, "metric": names[0],
            "logs": rows, "failed": sum(r["error"] is not None for r in rows)}


def _eval_show(result: dict[str, object]) -> str:
    if "logs" in result:
        rows = [[r["log"], r["samples"], r["robustness"], r["satisfied"], r["min"],
                 _when(r["t_min"]), r["error"] or ""] for r in result["logs"]]
        cells = [[c if c is not None else "" for c in row] for row in rows]
        failed = result["failed"]
        return (_table(["log", "samples", "robustness", "satisfied", "min", "t_min", "error"],
                       cells)
                + f"\n{len(rows)} logs, {failed} failed ({result['metric']})")
    if any("t_min" in v for v in result["metrics"].values()):
        # a log read by stlopt.logs: the extremes too
        rows = [(m, v["robustness"], v["min"], _when(v["t_min"])) if "n/a" not in v
                else (m, v["n/a"], "", "") for m, v in result["metrics"].items()]
        how = (f"dense time, {result['interpolation']}" if result["interpolation"]
               else f"{result['samples']} samples")
        return (_table(["metric", "robustness", "min over the log", "at t"], rows) +
                f"\nsatisfied: {_fmt(result['satisfied'])}  (at t = {result['at']:.15g} s; "
                f"{how})")
    if "csv" in result:
        return result["csv"].rstrip("\n")
    if "out" in result:
        rows = [(m, v["min"], v["max"]) if "n/a" not in v else (m, v["n/a"], "")
                for m, v in result["metrics"].items()]
        return (_table(["metric", "min", "max"], rows) +
                f"\nwrote {result['samples']} samples to {result['out']} "
                f"({result['complete_samples']} with the full horizon)"
                + (f"\nnote: {result['note']}" if "note" in result else ""))
    rows = [(m, v["robustness"] if "n/a" not in v else v["n/a"])
            for m, v in result["metrics"].items()]
    return (_table(["metric", "robustness"], rows) +
            f"\nsatisfied: {_fmt(result['satisfied'])}  (at t = {result['at']:.15g} s)")


# ------------------------------------------------------------------- monitor
def _monitor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="a specification file, or the specification text")
    p.add_argument("--metric", default="space", help="a metric name (default: space; time "
                   "robustness cannot be monitored online)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a metric parameter, e.g. k=20 (repeatable)")
    p.add_argument("--bounds", action="append", default=[], metavar="CH=LO:HI",
                   help="channel bounds for normalising metrics (repeatable)")
    p.add_argument("--dt", type=float, default=None,
                   help="the sample step in seconds (default: the first two time stamps')")
    p.add_argument("--time-column", default=None, help="the time column (default: t or time)")
    p.add_argument("--input", default="-", metavar="CSV",
                   help="read samples from this file instead of standard input")


def _monitor_run(args: argparse.Namespace) -> dict[str, object]:
    """Reads CSV lines (a header first) and writes ``t,value`` lines as each value
    becomes known, flushing each: usable at the end of a pipe from a running robot.
    The rows are read by `logs.csvlog.CsvRows`, the reader of ``eval``; the monitor gets
    times relative to the first row's (exact for epoch stamps), printed back absolute."""
    from ..logs.csvlog import CsvRows

    text, source = _read_spec(args.spec)
    formula = parse(text, source=source)
    where = "standard input" if args.input == "-" else args.input
    try:
        stream = sys.stdin if args.input == "-" else open(args.input, encoding="utf-8")  # noqa: SIM115
    except OSError as exc:
        raise UsageError(f"cannot read {args.input}: {exc.strerror or exc}") from None
    params, bounds = _parse_params(args.param), _parse_bounds(args.bounds)
    try:
        return _monitor_rows(CsvRows(stream, where, time_column=args.time_column,
                                     missing=False), args, formula, params, bounds)
    finally:
        if stream is not sys.stdin:
            stream.close()


def _monitor_rows(rows: CsvRows, args: argparse.Namespace, formula: Formula,
                  params: dict[str, object],
                  bounds: dict[str, tuple[float, float]]) -> dict[str, object]:
    from ..logs.csvlog import time_text
    from ..monitor import Monitor, MonitorError

    where, names = rows.where, rows.channels
    pending: list[tuple[float, dict[str, float], int]] = []
    emitted = 0
    step = args.dt

    def start(dt: float) -> Monitor:
        """The monitor, checked against the header, before anything is written."""
        try:
            made = Monitor(formula, args.metric, dt=dt, bounds=bounds, **params)
        except MonitorError as exc:
            raise UsageError(str(exc)) from None
        missing = [c for c in made.channels if c not in names]
        if missing:
            raise UsageError(f"{where}: the specification reads {', '.join(missing)}, which "
                             f"the header ({','.join(rows.header)}) does not have")
        print("t,value", flush=True)
        return made

    def feed(t: float, sample: dict[str, float], line: int) -> None:
        nonlocal emitted
        try:
            verdicts = mon.update(t, **sample)  # type: ignore[union-attr]
        except MonitorError as exc:
            shift = f" (times relative to the first row's, {rows.origin!r})" if rows.origin \
                else ""
            raise UsageError(f"{where}: line {line}: {exc}{shift}") from None
        for v in verdicts:
            print(f"{time_text(rows.origin + v.t, step)},{v.value:.10g}", flush=True)  # as eval
            emitted += 1

    mon: Monitor | None = None if args.dt is None else start(args.dt)
    for row in rows:
        sample = dict(zip(names, row.values, strict=True))
        if mon is None:  # the step comes from the first two time stamps
            pending.append((row.t, sample, row.line))
            if len(pending) < 2:
                continue
            step = pending[1][0] - pending[0][0]
            mon = start(step)
            for pt, ps, pl in pending:
                feed(pt, ps, pl)
            pending = []
            continue
        feed(row.t, sample, row.line)
    if mon is None and pending:
        raise UsageError(f"{where}: one sample gives no time step; give --dt")
    if mon is None:
        print("t,value", flush=True)  # no samples: the header alone
    n, h = (0, 0) if mon is None else (mon.n, mon.horizon)
    print(f"stlopt monitor: {emitted} values from {n} samples (horizon {h} samples; the "
          f"last {min(n, h)} samples' values need samples that did not come)", file=sys.stderr)
    return {"values": emitted, "samples": n, "horizon_samples": h}
