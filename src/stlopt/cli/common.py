"""What every ``stlopt`` command shares: reading a specification, parameters,
bounds and output paths from the command line, and printing tables, CSV and JSON."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import METRICS, Error

if TYPE_CHECKING:
    from tqdm import tqdm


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
    from ..tables import render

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
    from ..logs.csvlog import time_text

    names = list(columns)
    rows = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(time_text(v, step) if step and n == "t" else f"{v:.10g}"
                       for n, v in zip(names, row, strict=True)) for row in rows]
    return "\n".join(lines) + "\n"


def _when(t: float | None) -> str | None:
    """A time in a table: every digit it has (epoch stamps need 15), not 6."""
    return None if t is None else f"{t:.15g}"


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


def _progress(total: int, *, initial: int, disable: bool) -> tqdm:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=disable, unit="eval", file=sys.stderr,
                dynamic_ncols=True, desc="optimize")
