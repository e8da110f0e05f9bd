"""The one CSV reader of stlopt: `Trace.from_csv`, ``stlopt eval`` and ``stlopt monitor``.

Both commands used to parse CSV their own way and disagreed on the same file (``t,x,x``,
``t`` beside ``time``, a ``T`` column); the header rule, the cell checks and the time
stamps now live here once. Time stamps are read as decimals and kept relative to the first
one: a 100 Hz log stamped in epoch seconds (1.7e9) has float stamps 2.4e-7 s apart in
their last bit, 2.4e-5 of its step, which read as jitter to a uniform-grid check; the
decimal differences are exact, so such a log is as uniform as its text says.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import IO

import numpy as np

from ..errors import TraceError

__all__ = ["CsvRows", "Row", "read_csv", "time_column_of", "time_text"]

_TIME_NAMES = ("t", "time")


def time_column_of(header: list[str], time_column: str | None, where: str) -> int:
    """The index of the time column: ``time_column`` if given, else the one column named
    ``t`` or ``time`` in any case (``T``, ``Time``); none, or both, is an error."""
    if time_column is None:
        named = [h for h in header if h.lower() in _TIME_NAMES]
        if not named:
            raise TraceError(f"{where}: no time column: name it 't' or 'time', or pass "
                             f"time_column= (the columns are {', '.join(header)})")
        if len(named) > 1:
            raise TraceError(f"{where}: columns {' and '.join(map(repr, named))} could each "
                             "be the time column; pass time_column= to choose")
        time_column = named[0]
    if time_column not in header:
        raise TraceError(f"{where}: no column {time_column!r}; columns are {', '.join(header)}")
    if len(header) < 2:
        raise TraceError(f"{where}: needs a time column and at least one channel column")
    return header.index(time_column)


def _check_header(cells: list[str], where: str) -> list[str]:
    header = [h.strip() for h in cells]
    first: dict[str, int] = {}
    for j, h in enumerate(header, start=1):
        if not h:
            raise TraceError(f"{where}:1: column {j} of the header has no name")
        if not h.isprintable():
            raise TraceError(f"{where}:1: the name of column {j}, {h!r}, holds a control "
                             "character; is it a binary file?")
        if h in first:
            raise TraceError(f"{where}:1: columns {first[h]} and {j} are both named {h!r}")
        first[h] = j
    return header


@dataclass(frozen=True, slots=True)
class Row:
    """One data row: its line in the file, its time relative to the first row's, and one
    value per channel (None for an empty cell: no sample of that channel at this time)."""

    line: int
    t: float
    values: list[float | None]


class CsvRows:
    """A CSV stream read row by row (the monitor reads a pipe as it fills).

    The header is read and checked on construction; iterating yields `Row` values,
    each checked: as many fields as the header, numbers only, a finite time stamp later
    than the previous row's. ``missing=False`` refuses empty cells (the monitor needs
    every channel at every sample).
    """

    def __init__(self, stream: IO[str], where: str, *, time_column: str | None = None,
                 missing: bool = True) -> None:
        self.where, self._missing = where, missing
        self._reader = csv.reader(stream)
        first = next(self._rows(), None)
        if first is None:
            raise TraceError(f"{where}: empty: no CSV header (t,x,y,...)")
        self.header = _check_header(first, where)
        self.time_index = time_column_of(self.header, time_column, where)
        self.channels = [h for j, h in enumerate(self.header) if j != self.time_index]
        self.origin: float | None = None  # the first row's time stamp, in seconds
        self._origin: Decimal | None = None

    def _rows(self) -> Iterator[list[str]]:
        """Non-blank raw rows, with the reader's and the decoder's errors as messages."""
        it = iter(self._reader)
        while True:
            try:
                row = next(it)
            except StopIteration:
                return
            except csv.Error as exc:
                raise TraceError(f"{self.where}:{self._reader.line_num}: not a readable "
                                 f"CSV row: {exc}") from None
            except UnicodeDecodeError as exc:
                raise TraceError(f"{self.where}: not UTF-8 text (byte "
                                 f"0x{exc.object[exc.start]:02x} cannot be decoded); is it a "
                                 "binary file?") from None
            if row and any(c.strip() for c in row):
                if self._reader.line_num == 1 and row[0].startswith("\ufeff"):
                    row[0] = row[0][1:]
                yield row

    def __iter__(self) -> Iterator[Row]:
        where, ti, width = self.where, self.time_index, len(self.header)
        previous: Decimal | None = None
        names = self.header
        for cells in self._rows():
            line = self._reader.line_num
            if len(cells) != width:
                raise TraceError(f"{where}:{line}: {len(cells)} fields, but the header has "
                                 f"{width}")
            stamp = cells[ti].strip()
            try:
                exact = Decimal(stamp)
            except InvalidOperation:
                raise TraceError(f"{where}:{line}: column {names[ti]!r} holds {stamp!r}, not "
                                 "a number") from None
            if not exact.is_finite():
                raise TraceError(f"{where}:{line}: the time stamp is {stamp!r}; time stamps "
                                 "must be finite numbers of seconds")
            if previous is not None and exact <= previous:
                how = "repeats" if exact == previous else "is before"
                raise TraceError(f"{where}:{line}: the time stamp {stamp} {how} the previous "
                                 f"row's ({previous}); time stamps must be strictly increasing")
            if self._origin is None:
                self._origin, self.origin = exact, float(exact)
            previous = exact
            values: list[float | None] = []
            for j, cell in enumerate(cells):
                if j == ti:
                    continue
                text = cell.strip()
                if not text and self._missing:
                    values.append(None)
                    continue
                try:
                    v = float(text)
                except ValueError:
                    raise TraceError(f"{where}:{line}: column {names[j]!r} holds {text!r}, not "
                                     "a number") from None
                if not math.isfinite(v):
                    raise TraceError(f"{where}:{line}: column {names[j]!r} holds {text}; "
                                     "values must be finite")
                values.append(v)
            yield Row(line, float(exact - self._origin), values)


def read_csv(path: str | Path, *, time_column: str | None = None
             ) -> tuple[float, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """A whole CSV file as ``(origin, {channel: (t, values)})``: times relative to the
    first row's stamp ``origin``; a channel's samples are its rows with a value (a log of
    channels at different rates leaves the other channels' cells empty)."""
    if not isinstance(path, str | Path):
        raise TraceError(f"from_csv takes a file path, got {type(path).__name__}")
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = CsvRows(fh, str(path), time_column=time_column)
            times: list[float] = []
            cols: list[list[float | None]] = [[] for _ in rows.channels]
            for row in rows:
                times.append(row.t)
                for col, v in zip(cols, row.values, strict=True):
                    col.append(v)
    except OSError as exc:
        raise TraceError(f"cannot read trace file {str(path)!r}: {exc.strerror}") from None
    if not times:
        raise TraceError(f"{path}: the trace is empty (0 samples)")
    t = np.asarray(times)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, col in zip(rows.channels, cols, strict=True):
        if None in col:
            keep = np.array([v is not None for v in col])
            if not keep.any():
                raise TraceError(f"{path}: column {name!r} has no values")
            out[name] = (t[keep], np.array([v for v in col if v is not None], dtype=float))
        else:
            out[name] = (t, np.array(col, dtype=float))
    assert rows.origin is not None
    return rows.origin, out


def time_text(t: float, step: float) -> str:
    """A time stamp printed to a millionth of the step, whatever its magnitude: epoch
    seconds (1.7e9) at 100 Hz need 12 significant digits, which ``%.10g`` cut to
    ``1700000000`` on every row; float noise below the step's resolution is dropped."""
    if not math.isfinite(t):
        return repr(t)
    places = max(0, 6 - math.floor(math.log10(step))) if step > 0 else 9
    if t != 0:  # no more digits than a float has (15 significant)
        places = min(places, max(0, 14 - math.floor(math.log10(abs(t)))))
    text = f"{t:.{places}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text
