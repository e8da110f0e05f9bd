"""Many logs, one row each: ``stlopt eval SPEC 'logs/*.csv'`` and `evaluate_logs`.

Each log is evaluated by `evaluate_file`, the one dispatch on the log's kind:

- ``.npy`` / a directory of ``.npy`` columns / Parquet, uniform stamps: chunked
  (`evaluate_log`), in bounded memory;
- CSV on a uniform grid: in memory, the discrete semantics of ``stlopt eval``;
- with ``interpolation`` (``hold`` / ``linear``), any log, and every bag (hold unless
  told): dense time (`Log`), each channel on its own stamps.

The rows are the same for every kind: the value at the first sample, whether it is
satisfied, and the extremes of the signal over the samples whose horizon is inside the
log. A log that cannot be evaluated is a row with its error, not the end of the run: a
fleet's logs include cut-off recordings. With ``results=FILE.jsonl`` each row is appended
as it is known, and a second run with the same specification, metric and interpolation
skips the logs already there (failed ones are retried), so an interrupted run resumes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from ..errors import Error, EvaluationError, TraceError
from ..semantics import METRICS
from ..semantics.dense import Jumpy
from ..stl import ast
from ..stl.printer import to_text
from ..stl.transforms import channels as formula_channels
from ..stl.transforms import horizon
from .chunked import DEFAULT_CHUNK, LogResult, evaluate_log
from .sources import CHUNKED_SUFFIXES

__all__ = ["evaluate_file", "evaluate_logs", "expand_logs", "ROW_KEYS"]

# a CSV up to this size is read whole (its rows as Python floats take some ten times the
# file's size); a larger one, or any with chunk=, is streamed in chunks: the same values
_CSV_IN_MEMORY = 64 * 2**20
ROW_KEYS = ("log", "samples", "robustness", "satisfied", "min", "t_min", "max", "t_max",
            "error")


def _formula(formula: str | ast.Formula) -> ast.Formula:
    from ..stl.parser import parse

    return parse(formula) if isinstance(formula, str) else formula


def interpolation_text(interpolation: str | Mapping[str, str]) -> str:
    """A reading, or readings per channel, as the command line writes them:
    ``linear,gear=hold`` (the bare one for every channel not named)."""
    if isinstance(interpolation, str):
        return interpolation
    parts = [interpolation["*"]] if "*" in interpolation else []
    return ",".join(parts + [f"{k}={v}" for k, v in interpolation.items() if k != "*"])


def _dense(f: ast.Formula, path: Path, metric: str, interpolation: str | Mapping[str, str],
           time_column: str | None, fields: Mapping[str, str] | None,
           stamp: str) -> LogResult:
    from .log import Log

    if not METRICS[metric].min_max:
        raise EvaluationError(f"{path}: dense time (interpolation "
                              f"{interpolation_text(interpolation)!r}) "
                              f"evaluates space robustness only, not {metric!r}; resample "
                              "the log onto a uniform grid for the other metrics")
    log = Log.read(path, time_column=time_column, names=sorted(formula_channels(f)),
                   fields=fields, stamp=stamp)
    sig = log.signal(f, interpolation=interpolation)
    value = float(sig.at(sig.start))
    # a hold signal is constant between its steps, a linear one linear between vertices:
    # the extremes are at the vertices either way (with readings mixed, the infimum or
    # supremum may be a limit from the left at a jump, approached but not attained)
    values = np.maximum(sig.v, sig.vl) if isinstance(sig, Jumpy) else sig.v
    lows = np.minimum(sig.v, sig.vl) if isinstance(sig, Jumpy) else sig.v
    i, j = int(np.argmin(lows)), int(np.argmax(values))
    samples = len(np.unique(np.concatenate([t for t, _ in log.channels.values()])))
    return LogResult(
        log=str(path), metric=metric, samples=samples, dt=math.nan, t0=log.origin + sig.start,
        horizon=horizon(f), robustness=value, satisfied=value > 0, complete=samples,
        min=float(lows[i]), t_min=log.origin + float(sig.t[i]), max=float(values[j]),
        t_max=log.origin + float(sig.t[j]), interpolation=interpolation_text(interpolation))


def _csv(f: ast.Formula, path: Path, metric: str, time_column: str | None,
         bounds: Mapping[str, tuple[float, float]] | None, params: Mapping[str, object]
         ) -> LogResult:
    from ..semantics.evaluator import robustness, satisfied
    from ..trace import Trace

    trace = Trace.from_csv(path, time_column=time_column, bounds=bounds)
    sig = robustness(f, trace, metric, at="all", **params)
    values = np.asarray(sig.values)
    n = sig.n_complete
    if n == 0:
        robustness(f, trace, metric, **params)  # raises the HorizonError of `eval`
    i, j = int(np.argmin(values[:n])), int(np.argmax(values[:n]))
    return LogResult(
        log=str(path), metric=metric, samples=trace.T, dt=trace.dt, t0=trace.t0,
        horizon=sig.horizon, robustness=float(values[0]),
        satisfied=bool(satisfied(f, trace)), complete=n, min=float(values[i]),
        t_min=trace.t0 + i * trace.dt, max=float(values[j]), t_max=trace.t0 + j * trace.dt)


def evaluate_file(formula: str | ast.Formula, path: str | Path, metric: str = "space", *,
                  interpolation: str | Mapping[str, str] | None = None,
                  time_column: str | None = None,
                  fields: Mapping[str, str] | None = None, stamp: str = "log",
                  chunk: int | None = None,
                  bounds: Mapping[str, tuple[float, float]] | None = None,
                  progress: bool | None = False, **params: object) -> LogResult:
    """One log, whatever its kind (see the module's docstring)."""
    from .bags import is_bag

    f = _formula(formula)
    p = Path(path)
    if not p.exists():
        raise TraceError(f"cannot read log file {str(p)!r}: no such file or directory")
    if is_bag(p) or interpolation is not None:
        return _dense(f, p, metric, interpolation or "hold", time_column, fields, stamp)
    if fields or stamp != "log":
        raise TraceError(f"{p}: channel mappings (--channel) and header stamps (--stamp) "
                         "are for bags")
    if p.is_dir() or p.suffix.lower() in CHUNKED_SUFFIXES:
        kw = {} if chunk is None else {"chunk": chunk}
        return evaluate_log(f, p, metric, time_column=time_column, bounds=bounds,
                            progress=progress, **kw, **params)
    if p.suffix.lower() == ".csv":
        if chunk is None and p.stat().st_size <= _CSV_IN_MEMORY:
            return _csv(f, p, metric, time_column, bounds, params)
        return evaluate_log(f, p, metric, time_column=time_column, bounds=bounds,
                            progress=progress, chunk=chunk or DEFAULT_CHUNK, **params)
    raise TraceError(f"{p}: not a log stlopt reads (CSV, .npy, Parquet, .mcap, .db3, .bag, "
                     "or a directory of .npy columns / a rosbag2 directory)")


def expand_logs(patterns: Iterable[str]) -> list[Path]:
    """Glob patterns (``logs/*.csv``, ``fleet/**/*.mcap``) and plain paths, sorted, each
    once; a pattern that matches nothing is an error (a typo should not give an empty
    table)."""
    import glob

    out: dict[str, Path] = {}
    for pattern in patterns:
        if glob.has_magic(pattern):
            hits = sorted(glob.glob(pattern, recursive=True))
            if not hits:
                raise TraceError(f"no log matches {pattern!r}")
            for h in hits:
                out.setdefault(str(Path(h)), Path(h))
        else:
            out.setdefault(str(Path(pattern)), Path(pattern))
    return list(out.values())


def _row(result: LogResult | None, log: str, error: str | None) -> dict[str, object]:
    if result is None:
        return {k: (log if k == "log" else error if k == "error" else None) for k in ROW_KEYS}
    d = result.as_dict()
    return {k: d.get(k) for k in ROW_KEYS}


def _one(text: str, log: str, metric: str, options: dict[str, object]) -> dict[str, object]:
    """A worker's job: one log to one row (errors become the row's ``error``)."""
    try:
        return _row(evaluate_file(text, log, metric, **options), log, None)
    except Error as exc:
        return _row(None, log, str(exc))
    except (OSError, MemoryError) as exc:
        return _row(None, log, f"{type(exc).__name__}: {exc}")


def _key(text: str, metric: str, options: Mapping[str, object]) -> str:
    """What a stored row was computed from (its log aside): resuming with another
    specification or metric must not reuse it."""
    blob = json.dumps([text, metric, {k: options[k] for k in sorted(options)}],
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _stored(results: Path, key: str) -> dict[str, dict[str, object]]:
    """The rows of a results file computed with ``key`` and without error. A last line
    cut off by a killed run is removed from the file (appending after it would glue the
    next row to it); a bad line before the end is an error."""
    done: dict[str, dict[str, object]] = {}
    if not results.exists():
        return done
    data = results.read_bytes()
    lines = data.split(b"\n")
    offset = 0
    for number, line in enumerate(lines, start=1):
        if line.strip():
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                if any(rest.strip() for rest in lines[number:]):
                    raise TraceError(f"{results}:{number}: not a JSON row; is it a results "
                                     "file of stlopt eval?") from None
                with results.open("r+b") as fh:
                    fh.truncate(offset)
                break
            if isinstance(row, dict) and row.get("key") == key and row.get("error") is None:
                done[row["log"]] = row
        offset += len(line) + 1
    return done


EXECUTORS = ("local", "ray")


def _ray_rows(text: str, todo: list[str], metric: str, options: dict[str, object],
              finish: Callable[[dict[str, object]], None]) -> None:
    """The logs as Ray tasks (one CPU each), on the cluster ``ray.init`` finds (or a local
    one), as the study's ``--executor ray`` does; rows are finished as they arrive."""
    try:
        import ray
    except ImportError:
        raise EvaluationError("executor 'ray' needs Ray: install the 'dist' extra "
                              "(pip install 'stlopt[dist]')") from None
    if not ray.is_initialized():
        ray.init(include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1)(_one)
    refs = [task.remote(text, p, metric, options) for p in todo]
    while refs:
        ready, refs = ray.wait(refs, timeout=0.5)
        for row in ray.get(ready):
            finish(row)


def evaluate_logs(formula: str | ast.Formula, logs: Iterable[str | Path],
                  metric: str = "space", *, jobs: int | None = None,
                  executor: str = "local", results: str | Path | None = None,
                  progress: bool | None = None,
                  on_row: Callable[[dict[str, object]], None] | None = None,
                  **options: object) -> list[dict[str, object]]:
    """One row per log (glob patterns expanded), in the order of the logs, on ``jobs``
    processes (default: one per core, at most one per log; ``jobs=1`` runs here), or with
    ``executor="ray"`` as Ray tasks (the study's engine; ``jobs`` does not apply). The
    processes are spawned, as the study's are (no inherited thread state), so a script
    that calls this with ``jobs > 1`` needs the ``if __name__ == "__main__":`` guard.
    ``options`` go to `evaluate_file` (``interpolation``, ``time_column``, ``fields``,
    ``chunk``, ``bounds``, metric parameters). ``results``: a JSON-lines file the rows are
    appended to as they finish; logs already there (same specification, metric and
    options, no error) are not evaluated again."""
    f = _formula(formula)
    text = to_text(f)
    paths = [str(p) for p in expand_logs([str(x) for x in logs])]
    if not paths:
        raise TraceError("no logs to evaluate")
    if jobs is not None and (not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1):
        raise EvaluationError(f"jobs= takes a positive number of processes, got {jobs!r}")
    if executor not in EXECUTORS:
        raise EvaluationError(f"unknown executor {executor!r}; executors: "
                              f"{', '.join(EXECUTORS)}")
    key = _key(text, metric, options)
    out_path = None if results is None else Path(results)
    done = {} if out_path is None else _stored(out_path, key)
    rows: dict[str, dict[str, object]] = {p: done[p] for p in paths if p in done}
    todo = [p for p in paths if p not in rows]
    from tqdm import tqdm

    bar = tqdm(total=len(paths), initial=len(rows), unit="log", file=sys.stderr,
               disable=(None if progress is None else not progress), dynamic_ncols=True,
               desc="eval")
    sink = None if out_path is None else out_path.open("a", encoding="utf-8")

    def finish(row: dict[str, object]) -> None:
        rows[row["log"]] = row
        if sink is not None:
            sink.write(json.dumps({**row, "key": key}, default=_json_float) + "\n")
            sink.flush()
        if on_row is not None:
            on_row(row)
        bar.update(1)

    workers = min(jobs or os.cpu_count() or 1, len(todo)) if todo else 0
    try:
        if executor == "ray" and todo:
            _ray_rows(text, todo, metric, options, finish)
        elif workers <= 1:
            for p in todo:
                finish(_one(text, p, metric, options))
        else:
            import multiprocessing

            # spawn: the parent may hold threads (numba, BLAS) that a fork would copy
            # mid-operation
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = {pool.submit(_one, text, p, metric, options): p for p in todo}
                for fut in as_completed(futures):
                    try:
                        row = fut.result()
                    except Exception as exc:  # a worker killed (out of memory, a signal):
                        # this log's row says so, and a resumed run tries it again
                        row = _row(None, futures[fut], f"the worker evaluating it died "
                                   f"({type(exc).__name__}: {exc})")
                    finish(row)
    finally:
        bar.close()
        if sink is not None:
            sink.close()
    return [{k: v for k, v in rows[p].items() if k != "key"} for p in paths]


def _json_float(value: object) -> object:
    if isinstance(value, np.floating | np.integer):
        return value.item()
    return str(value)


def rows_table(rows: Sequence[Mapping[str, object]]) -> list[list[object]]:
    """The rows as table cells, in `ROW_KEYS` order (the CLI's table)."""
    return [[r.get(k) for k in ROW_KEYS] for r in rows]
