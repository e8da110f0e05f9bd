"""Offline evaluation of a log too long for memory: in chunks, with the horizon's overlap.

The value at sample ``k`` reads samples ``k - P .. k + H`` and nothing else (``H`` the
horizon in samples, `horizon_samples`; ``P`` how far past-time operators look back,
`past_samples`): every operator's window at ``k`` lies there, and so do the windows of
its operands at the samples it reads. So a chunk of rows ``[s, s + n)`` evaluated on its
own gives the in-memory value at each of its rows ``s + P .. s + n - H`` (from ``s`` on
for the first chunk, to its end for the last, whose windows clip at the log's ends as the
in-memory evaluation's do). The evaluator keeps the rows of each chunk it could not emit
and the ``P`` before them, reads the next block after them and evaluates again: memory is
one chunk plus the reach, whatever the log's length, and the values are the in-memory
ones (bit for bit for space robustness, whose operators are min and max; the tests
check).

The time metric is refused: a predicate's value is the length of its current run of
truth, which reaches arbitrarily far ahead, so no overlap suffices.
"""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import (
    Error,
    EvaluationError,
    HorizonError,
    TraceError,
    UnknownChannelError,
    did_you_mean,
)
from ..semantics.evaluator import horizon_samples, past_samples, robustness, satisfied
from ..stl import ast
from ..stl.transforms import channels as formula_channels
from ..stl.transforms import horizon
from ..trace import _UNIFORM_RTOL, Trace
from .sources import ArraySource, LogSource, open_source

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = ["LogResult", "evaluate_log", "DEFAULT_CHUNK"]

DEFAULT_CHUNK = 1 << 20  # rows per chunk: 8 MB per channel, a few times that in flight
_UNBOUNDED = {"time": "its predicates' values are run lengths, which reach arbitrarily "
                      "far ahead, so no overlap of chunks gives the in-memory value"}


@dataclass(frozen=True)
class LogResult:
    """One log's evaluation: the value at its first sample (what ``stlopt eval`` prints)
    and the extremes of the robustness signal over the samples whose horizon lies inside
    the log (``complete``): ``min`` is the value of "always, over the whole log". In dense
    time (``interpolation``) ``dt`` is NaN and the extremes are over the signal's domain,
    ``[start, end - horizon]``."""

    log: str
    metric: str
    samples: int
    dt: float
    t0: float
    horizon: float
    robustness: float
    satisfied: bool
    complete: int
    min: float
    t_min: float
    max: float
    t_max: float
    out: str | None = None
    interpolation: str | None = None  # dense time (`stlopt.logs.Log`); None: the grid's

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def _peek(it: Iterator[dict[str, np.ndarray]]
          ) -> Iterator[tuple[dict[str, np.ndarray], bool]]:
    """Each block with whether it is the last one."""
    previous = next(it, None)
    while previous is not None:
        nxt = next(it, None)
        yield previous, nxt is None
        previous = nxt


class _Stamps:
    """Checks a log's time stamps block by block against the grid ``t0 + k dt`` with the
    tolerance of `Trace.from_samples` (so a log that loads in memory loads here)."""

    def __init__(self, where: str, name: str, first: float, last: float, n: int) -> None:
        self.where, self.name = where, name
        if not (math.isfinite(first) and math.isfinite(last)):
            raise TraceError(f"{where}: column {name!r}: the first or last time stamp is not "
                             f"finite ({first!r}, {last!r})")
        if n < 2:
            raise TraceError(f"{where}: one time stamp gives no time step")
        if last <= first:
            raise TraceError(f"{where}: column {name!r}: the last time stamp ({last!r}) is not "
                             f"after the first ({first!r}); time stamps must increase")
        self.t0, self.dt = first, (last - first) / (n - 1)
        self.tol = _UNIFORM_RTOL * self.dt + 4 * float(np.spacing(max(abs(first), abs(last))))
        self.previous: float | None = None
        self.row = 0

    def check(self, t: np.ndarray) -> None:
        bad = ~np.isfinite(t)
        if bad.any():
            raise TraceError(f"{self.where}: row {self.row + int(np.argmax(bad))}: column "
                             f"{self.name!r} holds {float(t[int(np.argmax(bad))])}; time stamps "
                             "must be finite")
        full = t if self.previous is None else np.concatenate([[self.previous], t])
        base = self.row - (0 if self.previous is None else 1)  # the row of full[0]
        steps = np.diff(full)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            how = "repeats" if steps[i] == 0 else "is before"
            now, before = float(full[i + 1]), float(full[i])
            raise TraceError(f"{self.where}: row {base + i + 1}: the time stamp {now!r} {how} "
                             f"the previous row's ({before!r}); time stamps must be strictly "
                             "increasing")
        dev = np.abs(steps - self.dt)
        if (dev > self.tol).any():
            i = int(np.argmax(dev > self.tol))  # the first row off the grid
            raise TraceError(
                f"{self.where}: row {base + i + 1}: the time step is {steps[i]:g} s, but "
                f"{self.dt:g} s on average: chunked evaluation needs uniform stamps; "
                "evaluate it in memory with interpolation='hold' or 'linear' (dense time) "
                "or resample it")
        self.previous = float(t[-1]) if t.size else self.previous
        self.row += t.size


def _check_values(where: str, block: Mapping[str, np.ndarray], names: list[str],
                  row: int) -> None:
    for n in names:
        bad = ~np.isfinite(block[n])
        if bad.any():
            i = int(np.argmax(bad))
            raise TraceError(f"{where}: row {row + i}: column {n!r} holds {float(block[n][i])}; "
                             "values must be finite")


class _NpyWriter:
    """The signal written as a 1-D float64 ``.npy`` as it is computed (no memory map,
    whose dirty pages would stay resident)."""

    def __init__(self, path: Path, length: int) -> None:
        self.path = path
        self.fh = path.open("wb")
        header = {"descr": np.lib.format.dtype_to_descr(np.dtype("<f8")),
                  "fortran_order": False, "shape": (length,)}
        np.lib.format.write_array_header_2_0(self.fh, header)

    def write(self, values: np.ndarray) -> None:
        self.fh.write(np.ascontiguousarray(values, dtype="<f8").tobytes())

    def close(self) -> None:
        self.fh.close()


def evaluate_log(formula: str | ast.Formula,
                 log: str | Path | LogSource | Mapping[str, np.ndarray],
                 metric: str = "space", *, dt: float | None = None, t0: float = 0.0,
                 time_column: str | None = None, chunk: int = DEFAULT_CHUNK,
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 out: str | Path | None = None, progress: bool | None = None,
                 **params: object) -> LogResult:
    """Evaluate ``formula`` over a whole log in chunks of ``chunk`` rows.

    ``log``: a ``.npy`` file (structured: one field per column), a directory of 1-D
    ``.npy`` columns, a Parquet file, a CSV file (streamed; every cell a number), a
    `LogSource`, or a mapping of column names to arrays (``np.memmap`` included). The
    time column (``t`` / ``time`` or ``time_column``) must be uniform, as
    `Trace.from_samples` requires; a log without one is on the grid ``t0 + k dt``.
    ``out``: write the whole robustness signal (clipped windows at the end, as
    ``at="all"``) to this ``.npy``. ``progress``: a progress bar on stderr (None: only
    on a terminal).
    """
    from ..stl.parser import parse

    f = parse(formula) if isinstance(formula, str) else formula
    if metric in _UNBOUNDED:
        raise EvaluationError(f"metric {metric!r} cannot be evaluated in chunks: "
                              f"{_UNBOUNDED[metric]}; load the log with Trace.from_samples")
    if isinstance(log, Mapping):
        source: LogSource = ArraySource(log, time_column=time_column)
    elif isinstance(log, str | Path):
        source = open_source(log, time_column=time_column)
    else:
        source = log
    where = source.where
    names = _channels_read(f, source)
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise EvaluationError(f"chunk= takes a positive number of rows, got {chunk!r}")
    if bounds is not None:
        bounds = _bounds_read(bounds, source, names)
    total = source.length
    stamps, dt, t0 = _time_base(source, dt, t0, total)
    H = horizon_samples(f, dt)
    hrz = horizon(f)
    if total - 1 < H:
        raise HorizonError(f"{where}: the log ends at {t0 + (total - 1) * dt:g} s, but "
                           f"evaluating at t = {t0:g} s needs samples up to {t0 + hrz:g} s "
                           f"(the specification's horizon is {hrz:g} s)")
    P = min(past_samples(f, dt), total)
    if chunk < P:  # every chunk would re-read all the rows before it: read the log whole
        warnings.warn(f"{where}: the specification looks back {P} rows (its past-time "
                      f"operators), more than a chunk of {chunk}: the log is evaluated in "
                      "one piece, in memory", stacklevel=2)
        chunk = total
    scan = _Scan(f, metric, params, names, dt, t0, H, P, total - H, bounds)
    writer = _NpyWriter(Path(out), total) if out is not None else None
    from tqdm import tqdm

    bar = tqdm(total=total, disable=(None if progress is None else not progress),
               unit="sample", unit_scale=True, file=sys.stderr, dynamic_ncols=True,
               desc=Path(where).name)
    try:
        scan.run(source, chunk, stamps, writer, bar)
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    if scan.read != total:
        raise TraceError(f"{where}: truncated: {total} rows announced, {scan.read} read")
    assert scan.first_value is not None and scan.first_sat is not None
    lo, hi = scan.lo, scan.hi
    return LogResult(
        log=where, metric=metric, samples=total, dt=dt, t0=t0, horizon=hrz,
        robustness=scan.first_value, satisfied=scan.first_sat, complete=total - H,
        min=lo[0], t_min=t0 + lo[1] * dt, max=hi[0], t_max=t0 + hi[1] * dt,
        out=None if out is None else str(out))


def _channels_read(f: ast.Formula, source: LogSource) -> list[str]:
    """The columns the formula reads (one, for a formula of constants), each checked
    to be in the log before any block is read."""
    names = sorted(formula_channels(f)) or [source.names[0]]
    for n in names:
        if n not in source.names:
            raise UnknownChannelError(f"{source.where}: no channel {n!r}"
                                      f"{did_you_mean(n, list(source.names))} (the "
                                      f"specification reads it); the log has "
                                      f"{', '.join(source.names)}")
    return names


def _bounds_read(bounds: Mapping[str, tuple[float, float]], source: LogSource,
                 names: list[str]) -> dict[str, tuple[float, float]]:
    """The bounds of the channels read: a bound for a channel the log lacks is an error
    (a typo), one for a channel the formula does not read is dropped."""
    for k in bounds:
        if k not in source.names:
            raise TraceError(f"{source.where}: bounds given for channel {k!r}"
                             f"{did_you_mean(str(k), list(source.names))}, which the log "
                             f"does not have; its channels are {', '.join(source.names)}")
    return {k: v for k, v in bounds.items() if k in names}


def _time_base(source: LogSource, dt: float | None, t0: float, total: int
               ) -> tuple[_Stamps | None, float, float]:
    """(the time column's checker, step, start): from the log's time column, or the
    ``dt`` / ``t0`` given for a log without one (not both: two steps could disagree)."""
    where = source.where
    stamps = None
    if source.time_name is not None:
        if dt is not None:
            raise TraceError(f"{where}: the log has a time column ({source.time_name!r}), "
                             "which gives the step; dt= is for logs without one")
        stamps = _Stamps(where, source.time_name, *source.span(), total)
        # a CSV's stamps are relative to its first (exact decimal differences), as
        # Trace.from_csv keeps them; its origin is the first stamp
        dt, t0 = stamps.dt, stamps.t0 + getattr(source, "origin", 0.0)
    elif dt is None:
        raise TraceError(f"{where}: no time column (t or time); pass dt= (and t0=) for a log "
                         "on a uniform grid, or time_column=")
    return stamps, float(dt), t0


class _Scan:
    """The block loop of `evaluate_log` and what it gathers: the value and satisfaction
    at t0, the extremes over the complete samples (value, row), and the rows read. Each
    block is evaluated after the rows of the one before that it did not emit (the
    last ``H``: their horizon was not read yet) and the ``P`` before those (the past
    that past-time operators read), so that the rows it emits have their in-memory
    values."""

    def __init__(self, f: ast.Formula, metric: str, params: Mapping[str, object],
                 names: list[str], dt: float, t0: float, H: int, P: int, n_complete: int,
                 bounds: Mapping[str, tuple[float, float]] | None) -> None:
        self.f, self.metric, self.params, self.names = f, metric, params, names
        self.dt, self.t0, self.H, self.n_complete, self.bounds = dt, t0, H, n_complete, bounds
        self.P = P
        self.first_value: float | None = None
        self.first_sat: bool | None = None
        self.lo: tuple[float, int] = (math.inf, -1)
        self.hi: tuple[float, int] = (-math.inf, -1)
        self.read = 0

    def run(self, source: LogSource, chunk: int, stamps: _Stamps | None,
            writer: _NpyWriter | None, bar: tqdm) -> None:
        names, H, P = self.names, self.H, self.P
        carry: dict[str, np.ndarray] | None = None
        base = 0  # the row of buf's first sample
        done = 0  # rows emitted: buf's first done - base rows are the past's, read again
        for block, last in _peek(source.blocks(names, chunk)):
            size = len(block[names[0]])
            if stamps is not None:
                stamps.check(block[source.time_name])  # type: ignore[index]
            _check_values(source.where, block, names, self.read)
            self.read += size
            buf = block if carry is None else {n: np.concatenate([carry[n], block[n]])
                                               for n in names}
            n = len(buf[names[0]])
            skip = done - base
            emit = n if last else n - H  # buf rows [skip, emit) have their in-memory values
            if emit <= skip:
                carry = buf
                continue
            values = self._values(source.where, buf, base, n)[skip:emit]
            if self.first_value is None:
                self.first_value = float(values[0])
            self._extremes(values[: max(0, min(len(values), self.n_complete - done))], done)
            if writer is not None:
                writer.write(values)
            done += len(values)
            bar.update(len(values))
            keep = max(emit - P, 0)  # the next rows' past: the last P rows emitted
            carry = None if last else {k: v[keep:].copy() for k, v in buf.items()}
            base += keep

    def _values(self, where: str, buf: Mapping[str, np.ndarray], start: int, n: int
                ) -> np.ndarray:
        """The robustness signal of the rows in ``buf`` (and, on the first block, the
        satisfaction at t0); an error names the rows."""
        f, names, dt, H, bounds = self.f, self.names, self.dt, self.H, self.bounds
        trace = Trace({k: buf[k] for k in names}, dt=dt, t0=self.t0 + start * dt,
                      bounds=bounds)
        try:
            values = np.asarray(robustness(f, trace, self.metric, at="all",
                                           **self.params).values)
            if self.first_sat is None:  # at t0: the first H + 1 rows are all it reads
                head = Trace({k: buf[k][: H + 1] for k in names}, dt=dt, t0=self.t0,
                             bounds=bounds)
                self.first_sat = bool(satisfied(f, head))
        except Error as exc:
            raise type(exc)(f"{where}: rows {start}..{start + n - 1}: {exc}") from None
        return values

    def _extremes(self, keep: np.ndarray, start: int) -> None:
        if keep.size:
            i, j = int(np.argmin(keep)), int(np.argmax(keep))
            if keep[i] < self.lo[0]:
                self.lo = (float(keep[i]), start + i)
            if keep[j] > self.hi[0]:
                self.hi = (float(keep[j]), start + j)
