"""The ``stlopt`` command: a table of sub-commands over the public API.

Each command is an ``(add_arguments, run)`` pair in `COMMANDS`; `run` returns a
result dict that the shared formatter prints as a table or, with ``--json``, as JSON.
Every `stlopt.Error` becomes a message on stderr and exit code 1, never a traceback.
Heavy imports (torch, mujoco) belong inside the commands that need them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import METRICS, Error, Trace, parse, robustness, satisfied
from .stl.transforms import horizon

if TYPE_CHECKING:
    from tqdm import tqdm

    from .logs.csvlog import CsvRows
    from .stl import Formula
    from .study.run import Evaluation

__all__ = ["main", "COMMANDS"]


class UsageError(Error):
    """A command line that cannot be carried out."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see `{self.prog} --help`)")


# ------------------------------------------------------------------- helpers
_SPEC_SUFFIXES = (".stl", ".spec", ".txt", ".toml")


def _read_spec(spec: str) -> tuple[str, str]:
    """SPEC is a file when such a file exists, else the specification text itself; a
    name that looks like a file (``phi.stl``) but does not exist is said to be missing
    rather than reported as a syntax error."""
    path = Path(spec)
    try:
        if path.is_file():
            try:
                return path.read_bytes().decode("utf-8"), str(path)
            except UnicodeDecodeError as exc:
                raise UsageError(f"{path}: not a text file (byte {exc.start} is not UTF-8); "
                                 "a specification file is plain text") from None
        if path.is_dir():
            raise UsageError(f"{path} is a folder, not a specification file")
    except OSError as exc:
        import errno

        if exc.errno == errno.ENAMETOOLONG:  # too long for a file name: the formula itself
            return spec, "spec"
        raise UsageError(f"cannot read {spec!r}: {exc.strerror}") from None
    if "\n" not in spec and path.suffix.lower() in _SPEC_SUFFIXES:
        raise UsageError(f"no specification file {spec!r} (to give the specification as "
                         "text, quote the formula itself)")
    return spec, "spec"


def _output(path: str, *, folder: bool = False) -> Path:
    """An output path whose folder exists and is writable (checked before the work)."""
    out = Path(path)
    parent = out if folder else out.parent
    if folder and out.exists() and not out.is_dir():
        raise UsageError(f"{out} exists and is not a folder")
    if not folder and out.is_dir():
        raise UsageError(f"{out} is a folder; give a file name")
    probe = parent if parent.exists() else None
    if probe is None and not folder:
        raise UsageError(f"cannot write {out}: the folder {str(parent)!r} does not exist")
    if probe is None and not out.parent.is_dir():  # a new output folder, made in one that exists
        raise UsageError(f"cannot make the folder {out}: {str(out.parent)!r} does not exist")
    if probe is None:
        probe = out.parent
    import os

    if probe is not None and not os.access(probe, os.W_OK):
        raise UsageError(f"cannot write into {str(probe)!r}: permission denied")
    return out


def _parse_params(items: Sequence[str]) -> dict[str, object]:
    params: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--param takes NAME=VALUE, got {item!r}")
        for kind in (int, float):  # "0" is an integer (an error then echoes 0, not 0.0)
            try:
                params[key.strip()] = kind(value)
                break
            except ValueError:
                continue
        else:
            params[key.strip()] = value.strip()
    return params


def _parse_bounds(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items:
        name, sep, rng = item.partition("=")
        if name.strip() in out:
            raise UsageError(f"--bounds gives channel {name.strip()!r} twice")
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


def _fmt(value: object) -> str:
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        return f"{float(value):.6g}" if math.isfinite(value) else str(float(value))
    return str(value)


def _table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    from .tables import render

    return render(headers, [[_fmt(c) for c in r] for r in rows])


def _jsonable(value: object) -> object:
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

    from .logs.bags import is_bag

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


def _parse_at(text: str | None) -> float | str | None:
    """``--at``: None (the trace's t0), ``"all"`` (the signal) or a finite time; parsed
    before any work so that a typo is the error, not a later evaluation's."""
    if text is None or text == "all":
        return text
    try:
        at = float(text)
        if not math.isfinite(at):
            raise ValueError
    except ValueError:
        raise UsageError(f"--at takes a finite time in seconds or 'all', got "
                         f"{text!r}") from None
    return at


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


def _channel_map(items: Sequence[str]) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, field = item.partition("=")
        if not (sep and name.strip() and field.strip()):
            raise UsageError(f"--channel takes NAME=/TOPIC.FIELD, got {item!r}")
        out[name.strip()] = field.strip()
    return out


def _interpolation(text: str | None) -> str | dict[str, str] | None:
    """``hold``, ``linear``, or per channel ``linear,gear=hold`` (the bare reading for
    the channels not named)."""
    if text is None:
        return None
    out: dict[str, str] = {}
    for part in (p.strip() for p in text.split(",")):
        name, sep, kind = part.rpartition("=")
        key = name.strip() if sep else "*"
        if kind not in ("hold", "linear") or (sep and not key) or key in out:
            raise UsageError(f"--interpolation takes hold, linear, or per channel "
                             f"linear,CHANNEL=hold; got {text!r}")
        out[key] = kind
    return out["*"] if list(out) == ["*"] else out


def _log_options(args: argparse.Namespace) -> dict[str, object]:
    """`stlopt.logs.evaluate_file`'s options from the command line."""
    opts: dict[str, object] = {"interpolation": _interpolation(args.interpolation),
                            "time_column": args.time_column}
    if args.channel:
        opts["fields"] = _channel_map(args.channel)
    if args.stamp != "log":
        opts["stamp"] = args.stamp
    if args.chunk is not None:
        if args.chunk < 1:
            raise UsageError(f"--chunk takes a positive number of rows, got {args.chunk}")
        opts["chunk"] = args.chunk
    if args.bounds:
        opts["bounds"] = _parse_bounds(args.bounds)
    return opts


def _eval_log(args: argparse.Namespace, formula: Formula, text: str, source: str
              ) -> dict[str, object]:
    """One log read by `stlopt.logs` (npy / Parquet in chunks, bags and ``--interpolation``
    in dense time): the JSON of a CSV's ``eval``, plus the extremes over the log."""
    from .logs import evaluate_file, evaluate_log

    if args.resample is not None:
        raise UsageError("--resample is for CSV logs; a bag or --interpolation evaluates each "
                         "channel on its own stamps")
    params = _parse_params(args.param)
    names = _metric_names(args.metric)
    single = len(names) == 1
    opts = _log_options(args)
    from .logs.bags import is_bag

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
    from .logs import Log
    from .logs.batch import interpolation_text
    from .logs.csvlog import time_text
    from .stl.transforms import channels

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
    from .logs import evaluate_logs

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


def _na(metric: str, exc: Error) -> str:
    """Why a metric of ``--metric all`` cannot score, said in the CLI's own terms."""
    text = str(exc)
    if METRICS[metric].needs_bounds and ("bound" in text or "scale" in text):
        return ("n/a: AGM needs each channel's range: give --bounds CHANNEL=LO:HI for every "
                "channel (or --param scale=S)")
    return f"n/a: {text}"


def _params_for(name: str, params: dict[str, object], single: bool) -> dict[str, object]:
    """A single metric gets every parameter (so a wrong one is an error naming it);
    with --metric all, each metric takes only the parameters it knows."""
    if single:
        return params
    specs = {p.name for p in METRICS[name].param_specs} | set(METRICS[name].aliases)
    return {k: v for k, v in params.items() if k in specs}


def _csv(columns: dict[str, np.ndarray], step: float | None = None) -> str:
    """Columns as CSV text; with ``step``, the ``t`` column to a millionth of it (epoch
    times keep their fraction)."""
    from .logs.csvlog import time_text

    names = list(columns)
    rows = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(time_text(v, step) if step and n == "t" else f"{v:.10g}"
                       for n, v in zip(names, row, strict=True)) for row in rows]
    return "\n".join(lines) + "\n"


def _when(t: float | None) -> str | None:
    """A time in a table: every digit it has (epoch stamps need 15), not 6."""
    return None if t is None else f"{t:.15g}"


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


# ------------------------------------------------------------------- simulate
def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help=_TASK_HELP)
    p.add_argument("--env", default=None,
                   help="an environment the task can run on (default: the task's)")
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
            if key.strip() in out:
                raise UsageError(f"--params gives {key.strip()} twice")
            out[key.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--params takes NAME=VALUE,NAME=VALUE,..., got {item!r}") from None
    return out


_TASK_HELP = ("a packaged task by name (paper, obstacle, mountain-car, ...: "
              "stlopt.tasks.packaged_tasks()) or a task file (TOML)")


def _simulate_run(args: argparse.Namespace) -> dict[str, object]:
    import time as _time

    from .scoring import score
    from .tasks import task_from_ref

    task = task_from_ref(args.task)
    params = task.params_from(_parse_assignments(args.params) if args.params else {})
    if args.seed is not None:
        from .study.run import check_seed

        check_seed(args.seed)
    outputs = {k: _output(getattr(args, k)) for k in ("plot", "render", "out")
               if getattr(args, k)}
    for k in ("plot", "render"):
        if k in outputs and outputs[k].suffix.lower() != ".png":
            raise UsageError(f"--{k} writes a PNG image: give a file name ending in .png, "
                             f"not {str(outputs[k])!r}")
    if "render" in outputs and not task.env_info(args.env).renders:
        from .envs import ENVIRONMENTS

        able = ", ".join(n for n, e in ENVIRONMENTS.items() if e.renders)
        raise UsageError(f"--render needs an environment that renders ({able}), not "
                         f"{args.env or task.environment!r}")
    env = task.make_env(args.env)
    start = _time.perf_counter()
    trace = env.run(params, seed=args.seed)
    sim_seconds = _time.perf_counter() - start
    result: dict[str, object] = {
        "task": task.name, "environment": env.name,
        "params": dict(zip(task.param_names, map(float, params), strict=True)),
        "seed": args.seed, "samples": trace.T, "duration": trace.t_end,
        "sim_seconds": sim_seconds,
        "metrics": {},
    }
    from .errors import HorizonError

    try:
        scores = score(task.formula, trace, task.metric_params)
    except HorizonError as exc:  # at='all' is not this command's: the episode is short
        raise HorizonError(str(exc).replace("use a longer trace, or at='all' for the clipped "
                                            "signal", f"lengthen the episode (the "
                                            f"{env.name} environment's duration setting)")
                           ) from None
    result["satisfied"] = scores.satisfied
    for name, value in scores.values.items():  # a metric that cannot score says why
        result["metrics"][name] = value if value is not None else f"n/a: {scores.reasons[name]}"
    if args.plot:
        from .report.episode import plot_episode

        result["plot"] = str(plot_episode(trace, task.formula, outputs["plot"],
                                          title=f"{task.name} on {env.name}", spec=task.spec))
    if args.render:
        result["render"] = str(env.render(params, outputs["render"], formula=task.formula,
                                          trace=trace))
    if args.out:
        outputs["out"].write_text(_csv({"t": trace.t, **{k: np.asarray(v) for k, v in
                                                         trace.channels.items()}}))
        result["out"] = args.out
    return result


def _simulate_show(result: dict[str, object]) -> str:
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
    p.add_argument("task", help=_TASK_HELP)
    p.add_argument("--metric", default="space", help="the metric to maximise (default: space, "
                   "as for eval and monitor)")
    from .optim import OPTIMIZERS

    p.add_argument("--optimizer", default="auto",
                   help=f"one of {', '.join(OPTIMIZERS)} (default auto: chosen from the "
                   "task's parameters, the budget and the metric, and printed)")
    p.add_argument("--budget", type=int, default=60, help="evaluations (default 60)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env", default=None,
                   help="an environment the task can run on (default: the task's)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of the metric, e.g. k=20 for lse (repeatable)")
    p.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                   help="an optimiser option, e.g. sigma0=0.3 (repeatable)")
    p.add_argument("--db", default=None, help="store the run's evaluations in this SQLite file")
    p.add_argument("--study", default=None, help="with --db: the study the run is stored in "
                   "(default optimize-TASK-ENV)")
    p.add_argument("--threads", type=int, default=1, help="simulate the points of one batch "
                   "(--option batch=Q, a CMA-ES generation) on this many threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _optimize_run(args: argparse.Namespace) -> dict[str, object]:
    from .study.run import RunConfig, check_config, check_seed, run_optimization
    from .study.runner import single_thread
    from .tasks import task_from_ref

    single_thread()  # one BLAS / torch thread, as in study workers
    task = task_from_ref(args.task)
    check_seed(args.seed)
    if args.budget < 1:
        raise UsageError(f"--budget must be at least 1 evaluation, got {args.budget}")
    spec = RunConfig(task=task, metric=args.metric, optimizer=args.optimizer, seed=args.seed,
                   budget=args.budget, env=args.env, metric_params=_parse_params(args.param),
                   options=_parse_params(args.option))
    if args.study and not args.db:
        raise UsageError("--study names where --db stores the run: give --db too")
    if args.threads < 1:
        raise UsageError(f"--threads must be at least 1, got {args.threads}")
    task.env_info(spec.env_name)  # an unknown or unsuitable environment, before any work
    check_config(spec)  # bad options, metric parameters: one line, before the progress bar
    bars: list[tqdm] = []
    state = {"best": -math.inf, "sat": False}

    def before(done: list[Evaluation]) -> None:  # the stored evaluations of a resumed run
        state["best"] = max((e.value for e in done), default=-math.inf)
        state["sat"] = any(e.satisfied for e in done)
        bars.append(_progress(args.budget, initial=len(done),
                              disable=args.no_progress or args.json))

    def seen(ev: Evaluation) -> None:
        state["best"] = max(state["best"], ev.value)
        state["sat"] = state["sat"] or ev.satisfied
        sat = "yes" if state["sat"] else "no"
        bars[0].set_postfix_str(f"best {state['best']:.4g}, satisfied {sat}")
        bars[0].update(1)

    try:
        if args.db:
            from .api import run_stored

            result = run_stored(spec, args.db, study=args.study, on_evaluation=seen,
                                before=before, threads=args.threads)
        else:
            before([])
            result = run_optimization(spec, on_evaluation=seen, threads=args.threads)
    finally:
        for bar in bars:
            bar.close()
    best = result.best
    return {
        "task": task.name, "environment": spec.env_name, "metric": spec.metric,
        "optimizer": spec.optimizer, "seed": spec.seed, "budget": spec.budget,
        "best_value": best.value, "best_index": best.index + 1,
        "best_params": dict(zip(task.param_names, map(float, best.params), strict=True)),
        "best_satisfied": best.satisfied,
        "SR": result.success_rate, "TS": result.first_success,
        "wall_time": result.wall_time, "db": args.db,
        "optimizer_choice": result.stop.get("auto"),
        "optimizer_notes": {k: v for k, v in result.stop.items() if k != "auto"},
        "values": [e.value for e in result.evaluations],
        "satisfied": [e.satisfied for e in result.evaluations],
    }


def _progress(total: int, *, initial: int, disable: bool) -> tqdm:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=disable, unit="eval", file=sys.stderr,
                dynamic_ncols=True, desc="optimize")


def _optimize_show(r: dict[str, object]) -> str:
    params = ", ".join(f"{k}={v:.4g}" for k, v in r["best_params"].items())
    ts = r["TS"] if r["TS"] is not None else "fail"
    choice = r["optimizer_choice"]
    chose = (f"auto chose {choice['optimizer']}: {choice['reason']}" if choice else None)
    return "\n".join(([chose] if chose else []) + [
        f"{r['optimizer']} on {r['task']} ({r['environment']}), metric {r['metric']}, "
        f"seed {r['seed']}: {r['budget']} evaluations in {r['wall_time']:.1f} s",
        f"best {r['metric']} = {r['best_value']:.6g} at evaluation {r['best_index']} "
        f"(satisfied: {_fmt(r['best_satisfied'])})",
        f"best parameters: {params}",
        f"SR = {100 * r['SR']:.1f}% ({sum(r['satisfied'])} of {r['budget']} satisfy), TS = {ts}",
    ] + ([f"optimizer notes: {r['optimizer_notes']}"] if r["optimizer_notes"] else [])
      + ([f"stored in {r['db']}"] if r["db"] else []))


# ------------------------------------------------------------------- study
def _study_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="a study file (TOML), e.g. examples/paper-study.toml")
    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.add_argument("--executor", default="local", help="local (process pool), ray, or inline "
                   "(serial, in this process)")
    p.add_argument("--address", default=None, help="with --executor ray: the cluster address")
    p.add_argument("--db", default="results.db", help="the SQLite store (default results.db)")
    p.add_argument("--name", default=None, help="store the study under this name instead of "
                   "the file's [study] name (e.g. after changing it)")
    p.add_argument("--extend", action="store_true", help="allow seeds, metrics, optimizers or "
                   "tasks added to a stored study whose configuration is otherwise unchanged")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _study_run(args: argparse.Namespace) -> dict[str, object]:
    from .study.config import load_study
    from .study.runner import run_study
    from .study.store import Store
    from .study.summary import cell_records, format_summary, summarize

    study = load_study(args.study)
    if args.name is not None:
        study = study.renamed(args.name)
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    _output(args.db)
    result = run_study(study, args.db, workers=args.workers, executor=args.executor,
                       address=args.address, source=args.study,
                       base=Path(args.study).resolve().parent,
                       progress=not (args.no_progress or args.json), extend=args.extend)
    store = Store(args.db, readonly=True)
    try:
        cells = summarize(store, study.name)
    finally:
        store.close()
    result["table"] = format_summary(cells, "table")
    result["summary"] = cell_records(cells)
    return result


def _study_show(r: dict[str, object]) -> str:
    lines = [f"study {r['study']}: {r['runs']} runs ({r['resumed_from']} already done) in "
             f"{r['wall_time']:.1f} s, stored in {r['db']}", "", r["table"]]
    if r["failed"]:
        lines += ["", f"{len(r['failed'])} run(s) failed:"] + [f"  {e}" for e in r["failed"]]
    if r.get("skipped"):
        cells = ", ".join(f"{c['metric']} on {c['task']}" for c in r["skipped"])
        lines += ["", f"not run (the metric cannot evaluate the task's specification; "
                      f"docs/semantics.md says which formulas each metric takes): {cells}"]
    return "\n".join(lines)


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
    from .study.store import Store
    from .study.summary import format_cross_task, format_summary, summarize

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
        from .study.summary import format_matrix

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
    from .report.html import write_report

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
    from .properties.audit import audit
    from .properties.table import counterexamples, format_table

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
    from .study.store import Store

    with Store(args.db, readonly=True) as store:
        studies = store.studies()
        keep = None
        if args.compact:
            from .report.html import traced_runs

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
    from .logs.csvlog import CsvRows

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
    from .logs.csvlog import time_text
    from .monitor import Monitor, MonitorError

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


def _episodes_args(p: argparse.ArgumentParser) -> None:
    pass


def _episodes_run(args: argparse.Namespace) -> dict[str, object]:
    from .episodes import paper_episodes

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


# ------------------------------------------------------------------- table
Command = tuple[str, Callable[[argparse.ArgumentParser], None],
                Callable[[argparse.Namespace], dict[str, object]],
                Callable[[dict[str, object]], str]]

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
               _report_show),
    "properties": ("measure the metric properties of the paper's Table I", _properties_args,
                   _properties_run,
                   lambda r: r["text"] + ("\n\n" + r["details"] if r["details"] else "")),
    "export": ("copy a study database into one consistent file (to resume or report "
               "elsewhere)", _export_args, _export_run, _export_show),
    "monitor": ("monitor a specification online: CSV samples in, robustness values out as "
                "soon as they are known", _monitor_args, _monitor_run,
                lambda r: ""),  # the values went out as they came; stdout stays CSV
    "episodes": ("two episodes of the paper task (planar), scored under every metric",
                 _episodes_args, _episodes_run, _episodes_show),
    "demo": ("deprecated name of `episodes`", _episodes_args, _episodes_run, _episodes_show),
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


# messages written for the Python API name its keywords; on the command line, the flags
_CLI_WORDS = (("pass time_column= to choose", "give --time-column to choose"),
              ("time_column=", "--time-column"), ("pass resample=DT", "pass --resample DT"),
              ("at='all'", "--at all"),
              ("(stlopt.logs.Log)", "(--interpolation hold|linear)"))


def _fail(message: str, as_json: bool) -> int:
    """One message, never a traceback; under --json, a JSON object on stdout too."""
    for api, flag in _CLI_WORDS:
        message = message.replace(api, flag)
    print(f"stlopt: error: {message}", file=sys.stderr)
    if as_json:
        print(json.dumps({"error": message}))
    return 1


def _warning_once() -> Callable[..., None]:
    """A ``warnings.showwarning`` for the terminal: ``stlopt: warning: MESSAGE``, no file
    path or source line, and each once (AGM's clipping once per predicate and bound
    left: a monitor re-evaluates every chunk, and printed it hundreds of times)."""
    seen: set[tuple[str, str]] = set()

    def show(message: Warning | str, category: type, *_: object, **__: object) -> None:
        keys = {(category.__name__, k) for k in getattr(message, "keys", (str(message),))}
        if keys - seen:
            seen.update(keys)
            print(f"stlopt: warning: {message}", file=sys.stderr, flush=True)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    import os

    argv_given = argv
    argv = list(sys.argv[1:] if argv is None else argv)
    as_json = "--json" in argv
    parser = build_parser()
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    try:
        args = parser.parse_args(argv)
        _, _, run, show = COMMANDS[args.command]
        with warnings.catch_warnings():
            warnings.showwarning = _warning_once()
            result = run(args)
        if args.json and args.command in ("summary", "properties"):
            text = result["text"]
        elif args.json:
            text = json.dumps(_jsonable(result), indent=2)
        else:
            text = show(result)
        if text or args.json:
            print(text)
        sys.stdout.flush()
        if args.command == "eval" and result.get("failed"):
            print(f"stlopt: error: {result['failed']} of {len(result['logs'])} logs could not "
                  "be evaluated (their rows say why)", file=sys.stderr)
            return 1
        if args.command == "study" and result.get("failed"):
            return 1  # the table is printed; the failed runs are listed and stored
    except Error as exc:
        return _fail(str(exc), as_json)
    except ModuleNotFoundError as exc:
        from .extras import missing_extra

        return _fail(str(missing_extra(exc, f"stlopt {argv[0]}")), as_json)
    except BrokenPipeError:  # `stlopt summary db | head -1`: the reader has gone
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # an output that cannot be written (full disk, read-only)
        where = f" {exc.filename}" if exc.filename else ""
        return _fail(f"cannot write{where}: {exc.strerror or exc}", as_json)
    except RecursionError:
        return _fail("the specification is nested too deeply to evaluate", as_json)
    except Exception as exc:  # raised by a user's plug-in or simulator: one message
        from .study.runner import describe_error

        text = describe_error(exc)
        if "raised outside stlopt" not in text or os.environ.get("STLOPT_DEBUG"):
            raise  # stlopt's own bug (or STLOPT_DEBUG=1): the traceback is the report
        return _fail(f"{text} (STLOPT_DEBUG=1 shows the traceback)", as_json)
    except KeyboardInterrupt as exc:
        from .study.runner import StudyInterrupted

        if isinstance(exc, StudyInterrupted):  # says how far the study got
            print(f"stlopt: {exc}", file=sys.stderr)
            if argv_given is None:  # the program itself: end now (the store is closed
                # and its workers are gone; torch's teardown took 2-3 s on a loaded
                # machine, and Ctrl-C should end the command within a second)
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(130)
        else:
            print("stlopt: interrupted; every completed evaluation is stored (with --db), "
                  "and re-running the same command resumes", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
