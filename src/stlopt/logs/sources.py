"""Logs read in blocks, for evaluation in bounded memory (`stlopt.logs.chunked`).

A source knows its channels, its length and its first and last time stamps without
reading its body, and hands out consecutive blocks of rows. Every source checks what it
reads and says where a problem is: the file, the column and the row.

- `NpySource`: a ``.npy`` file with named fields (a structured array: ``t, x, y``), or a
  directory of one 1-D ``.npy`` file per column (``t.npy``, ``x.npy``, ...). Blocks are
  read with ``seek`` + ``readinto``, not through a memory map: pages of a map stay resident
  (and count in the process's peak memory) after they are read, so a 1.6 GB log would
  cost 1.6 GB; reads cost one block.
- `ArraySource`: arrays already in the process (an ``np.memmap`` the caller opened, say).
- `ParquetSource`: a Parquet file, read one row group batch at a time with pyarrow (the
  ``logs`` extra).

A log without a time column is on a grid the caller states (``dt``, ``t0``).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import TraceError, did_you_mean

__all__ = ["LogSource", "NpySource", "ArraySource", "ParquetSource", "CsvSource", "open_source",
           "CHUNKED_SUFFIXES"]

_TIME_NAMES = ("t", "time")
CHUNKED_SUFFIXES = (".npy", ".parquet", ".pq")


class LogSource(Protocol):
    """What the chunked evaluator needs of a log."""

    where: str  # the file, for messages
    names: tuple[str, ...]  # channels (the time column excluded)
    length: int
    time_name: str | None  # None: no time column (the caller gives dt)

    def span(self) -> tuple[float, float]:
        """The first and last time stamps (a source without time column: unused)."""
        ...

    def blocks(self, names: Sequence[str], size: int) -> Iterator[dict[str, np.ndarray]]:
        """Consecutive blocks of at most ``size`` rows: the columns ``names`` and the time
        column (if any, under its name), each as float64."""
        ...


def _pick_time(columns: Sequence[str], time_column: str | None, where: str) -> str | None:
    if time_column is not None:
        if time_column not in columns:
            raise TraceError(f"{where}: no column {time_column!r}"
                             f"{did_you_mean(time_column, list(columns))}; columns are "
                             f"{', '.join(columns)}")
        return time_column
    named = [c for c in columns if c.lower() in _TIME_NAMES]
    if len(named) > 1:
        raise TraceError(f"{where}: columns {' and '.join(map(repr, named))} could each be the "
                         "time column; pass time_column= to choose")
    return named[0] if named else None


def _numeric(dtype: np.dtype, where: str, column: str) -> None:
    if dtype.kind not in "biuf":
        raise TraceError(f"{where}: column {column!r} is not numeric (dtype {dtype}); "
                         "channels and time stamps must be numbers")


# ------------------------------------------------------------------ .npy
class _NpyColumn:
    """One column of a ``.npy`` file: its header, read once, and row reads by offset."""

    def __init__(self, path: Path, *, in_directory: bool = True) -> None:
        self.path = path
        try:
            with path.open("rb") as fh:
                version = np.lib.format.read_magic(fh)
                reader = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                          else np.lib.format.read_array_header_2_0)
                shape, fortran, dtype = reader(fh)
                self.offset = fh.tell()
        except OSError as exc:
            raise TraceError(f"cannot read log file {str(path)!r}: {exc.strerror}") from None
        except ValueError as exc:
            raise TraceError(f"{path}: not a .npy file ({exc})") from None
        if dtype.hasobject:
            raise TraceError(f"{path}: holds Python objects; a log needs numeric columns")
        self.dtype, self.shape = dtype, shape
        if dtype.names is None and shape and len(shape) > 1 and not (
                len(shape) == 2 and shape[1] == 1 and not fortran):
            # a 2-D array is an error either way; say the one that helps
            if not in_directory:
                raise TraceError(
                    f"{path}: a plain {dtype} array of shape {shape} has no column names; "
                    "save a structured array (fields t, x, ...) or a directory of one .npy "
                    "per column")
            raise TraceError(f"{path}: shape {shape}; a log column is 1-D (one value per row)")
        if len(shape) != 1 and not (len(shape) == 2 and shape[1] == 1 and not fortran):
            raise TraceError(f"{path}: shape {shape}; a log column is 1-D (one value per row)")
        self.length = int(shape[0])
        need = self.offset + self.length * dtype.itemsize
        size = os.path.getsize(path)
        if size < need:
            rows = (size - self.offset) // dtype.itemsize
            raise TraceError(f"{path}: truncated: its header says {self.length} rows, the file "
                             f"holds {max(rows, 0)} (row {max(rows, 0)} is cut off)")

    def read(self, fh: Any, start: int, stop: int) -> np.ndarray:
        n = stop - start
        buf = np.empty(n, dtype=self.dtype)
        fh.seek(self.offset + start * self.dtype.itemsize)
        got = fh.readinto(memoryview(buf).cast("B"))
        if got != n * self.dtype.itemsize:  # the file shrank since it was opened
            raise TraceError(f"{self.path}: truncated at row {start + got // self.dtype.itemsize}")
        return buf


class NpySource:
    """A structured ``.npy`` (fields are columns) or a directory of 1-D ``.npy`` columns."""

    def __init__(self, path: str | Path, *, time_column: str | None = None) -> None:
        path = Path(path)
        self.where = str(path)
        if path.is_dir():
            files = sorted(path.glob("*.npy"))
            if not files:
                raise TraceError(f"{path}: a directory log holds one .npy file per column; "
                                 "there are none")
            self._cols = {f.stem: _NpyColumn(f) for f in files}
            self._record = None
        else:
            col = _NpyColumn(path, in_directory=False)
            if col.dtype.names is None:
                raise TraceError(
                    f"{path}: a plain {col.dtype} array has no column names; save a structured "
                    "array (fields t, x, ...) or a directory of one .npy per column")
            self._record = col
            self._cols = {}
        columns = list(self._cols) if self._record is None else list(self._record.dtype.names)
        for c in columns:
            dtype = (self._cols[c].dtype if self._record is None
                     else self._record.dtype.fields[c][0])  # type: ignore[index]
            if dtype.shape:
                raise TraceError(f"{path}: column {c!r} has shape {dtype.shape} per row; "
                                 "columns are scalars")
            _numeric(dtype, self.where, c)
        if self._record is None:
            lengths = {c: col.length for c, col in self._cols.items()}
            if len(set(lengths.values())) > 1:
                raise TraceError(f"{path}: the columns have different lengths ("
                                 + ", ".join(f"{c}: {n}" for c, n in lengths.items()) + ")")
            self.length = next(iter(lengths.values()))
        else:
            self.length = self._record.length
        self.time_name = _pick_time(columns, time_column, self.where)
        self.names = tuple(c for c in columns if c != self.time_name)
        if not self.names:
            raise TraceError(f"{path}: no channel besides the time column")
        if self.length == 0:
            raise TraceError(f"{path}: the log is empty (0 rows)")

    def _read(self, names: Sequence[str], start: int, stop: int) -> dict[str, np.ndarray]:
        if self._record is not None:
            with self._record.path.open("rb") as fh:
                rows = self._record.read(fh, start, stop)
            return {n: rows[n].astype(float) for n in names}
        out = {}
        for n in names:
            col = self._cols[n]
            with col.path.open("rb") as fh:
                out[n] = col.read(fh, start, stop).astype(float, copy=False).reshape(-1)
        return out

    def span(self) -> tuple[float, float]:
        assert self.time_name is not None
        first = self._read([self.time_name], 0, 1)[self.time_name][0]
        last = self._read([self.time_name], self.length - 1, self.length)[self.time_name][0]
        return float(first), float(last)

    def blocks(self, names: Sequence[str], size: int) -> Iterator[dict[str, np.ndarray]]:
        want = list(names) + ([self.time_name] if self.time_name else [])
        for start in range(0, self.length, size):
            yield self._read(want, start, min(start + size, self.length))


# ------------------------------------------------------------------ arrays
class ArraySource:
    """Columns already in memory or mapped by the caller (``np.load(..., mmap_mode="r")``):
    blocks are slices, converted to float64 one block at a time."""

    def __init__(self, columns: Mapping[str, Any], *, where: str = "the log",
                 time_column: str | None = None) -> None:
        self.where = where
        self._cols = {}
        for k, v in columns.items():
            a = v if isinstance(v, np.ndarray) else np.asarray(v)
            if a.ndim != 1:
                raise TraceError(f"{where}: column {k!r} has shape {a.shape}; columns are 1-D")
            _numeric(a.dtype, where, k)
            self._cols[str(k)] = a
        if not self._cols:
            raise TraceError(f"{where}: no columns")
        lengths = {k: a.shape[0] for k, a in self._cols.items()}
        if len(set(lengths.values())) > 1:
            raise TraceError(f"{where}: the columns have different lengths ("
                             + ", ".join(f"{c}: {n}" for c, n in lengths.items()) + ")")
        self.length = int(next(iter(lengths.values())))
        self.time_name = _pick_time(list(self._cols), time_column, where)
        self.names = tuple(c for c in self._cols if c != self.time_name)
        if not self.names:
            raise TraceError(f"{where}: no channel besides the time column")
        if self.length == 0:
            raise TraceError(f"{where}: the log is empty (0 rows)")

    def span(self) -> tuple[float, float]:
        assert self.time_name is not None
        t = self._cols[self.time_name]
        return float(t[0]), float(t[-1])

    def blocks(self, names: Sequence[str], size: int) -> Iterator[dict[str, np.ndarray]]:
        want = list(names) + ([self.time_name] if self.time_name else [])
        for start in range(0, self.length, size):
            stop = min(start + size, self.length)
            yield {n: np.asarray(self._cols[n][start:stop], dtype=float) for n in want}


# ------------------------------------------------------------------ Parquet
class ParquetSource:
    """A Parquet file (pyarrow, the ``logs`` extra), read in record batches."""

    def __init__(self, path: str | Path, *, time_column: str | None = None) -> None:
        try:
            import pyarrow.parquet as pq
        except ImportError:
            raise TraceError(f"{path}: reading Parquet needs pyarrow: pip install "
                             "'stlopt[logs]'") from None
        self.where = str(path)
        try:
            self._file = pq.ParquetFile(str(path))
        except OSError as exc:
            raise TraceError(f"cannot read log file {str(path)!r}: {exc}") from None
        except Exception as exc:  # pyarrow's ArrowInvalid: not Parquet, or cut off
            raise TraceError(f"{path}: not a readable Parquet file ({exc})") from None
        schema = self._file.schema_arrow
        columns = list(schema.names)
        for field in schema:
            try:
                dtype = np.dtype(field.type.to_pandas_dtype())
            except (NotImplementedError, TypeError):
                dtype = np.dtype(object)
            _numeric(dtype, self.where, field.name)
        self.length = int(self._file.metadata.num_rows)
        self.time_name = _pick_time(columns, time_column, self.where)
        self.names = tuple(c for c in columns if c != self.time_name)
        if not self.names:
            raise TraceError(f"{path}: no channel besides the time column")
        if self.length == 0:
            raise TraceError(f"{path}: the log is empty (0 rows)")

    def _column(self, table: Any, name: str, row: int) -> np.ndarray:
        col = table.column(name)
        if col.null_count:
            import pyarrow.compute as pc

            first = int(pc.index(pc.is_null(col), True).as_py())
            raise TraceError(f"{self.where}: column {name!r} is empty at row {row + first}; "
                             "a chunked log needs every column in every row")
        return col.to_numpy().astype(float, copy=False)

    def span(self) -> tuple[float, float]:
        assert self.time_name is not None
        meta = self._file.metadata
        first = self._file.read_row_group(0, columns=[self.time_name])
        last = self._file.read_row_group(meta.num_row_groups - 1, columns=[self.time_name])
        return (float(self._column(first, self.time_name, 0)[0]),
                float(self._column(last, self.time_name, 0)[-1]))

    def blocks(self, names: Sequence[str], size: int) -> Iterator[dict[str, np.ndarray]]:
        want = list(names) + ([self.time_name] if self.time_name else [])
        row = 0
        try:
            for batch in self._file.iter_batches(batch_size=size, columns=want):
                yield {n: self._column(batch, n, row) for n in want}
                row += batch.num_rows
        except TraceError:
            raise
        except Exception as exc:  # a corrupt or cut-off page
            raise TraceError(f"{self.where}: unreadable after row {row} ({exc})") from None


# ------------------------------------------------------------------ CSV
class CsvSource:
    """A CSV log streamed row by row (`csvlog.CsvRows`, the reader of ``stlopt eval``), for
    files whose rows do not fit in memory as Python objects (a 1e7-row CSV read whole is
    gigabytes of floats in lists). The length and the last stamp come from a first pass
    over the lines that parses only the last one; every cell must hold a number."""

    def __init__(self, path: str | Path, *, time_column: str | None = None) -> None:
        import csv
        from decimal import Decimal, InvalidOperation

        from .csvlog import CsvRows

        self.path = Path(path)
        self.where = str(self.path)
        self._time_column = time_column
        try:
            with self.path.open(newline="", encoding="utf-8-sig") as fh:
                rows = CsvRows(fh, self.where, time_column=time_column, missing=False)
                self.time_name: str | None = rows.header[rows.time_index]
                self.names = tuple(rows.channels)
                if next(iter(rows), None) is None:
                    raise TraceError(f"{self.where}: the trace is empty (0 samples)")
                origin: Decimal = rows._origin  # type: ignore[assignment]
                count, last, last_line = 1, None, 0
                # the rows CsvRows would not skip: some cell not blank
                for number, line in enumerate(fh, start=rows._reader.line_num + 1):
                    if any(c.strip() for c in line.split(",")):
                        count, last, last_line = count + 1, line, number
        except OSError as exc:
            raise TraceError(f"cannot read log file {self.where!r}: {exc.strerror}") from None
        except UnicodeDecodeError:
            raise TraceError(f"{self.where}: not UTF-8 text; is it a binary file?") from None
        self.length = count
        self.origin = float(origin)
        self._last = 0.0
        if last is not None:
            try:  # the exact decimal difference, as CsvRows computes every row's time
                cells = next(csv.reader([last]))
                self._last = float(Decimal(cells[rows.time_index].strip()) - origin)
            except (InvalidOperation, IndexError, csv.Error):
                raise TraceError(f"{self.where}:{last_line}: the last row's time stamp is "
                                 f"not a number ({last.strip()[:40]!r}); is the file cut "
                                 "off?") from None

    def span(self) -> tuple[float, float]:
        """Times relative to the first row's stamp, as `Trace.from_csv` keeps them."""
        return 0.0, self._last

    def blocks(self, names: Sequence[str], size: int) -> Iterator[dict[str, np.ndarray]]:
        from .csvlog import CsvRows

        with self.path.open(newline="", encoding="utf-8-sig") as fh:
            rows = CsvRows(fh, self.where, time_column=self._time_column, missing=False)
            index = [rows.channels.index(n) for n in names]
            t: list[float] = []
            cols: list[list[float]] = [[] for _ in names]
            for row in rows:
                t.append(row.t)
                for col, j in zip(cols, index, strict=True):
                    col.append(row.values[j])  # type: ignore[arg-type]
                if len(t) == size:
                    yield self._block(names, t, cols)
                    t, cols = [], [[] for _ in names]
            if t:
                yield self._block(names, t, cols)

    def _block(self, names: Sequence[str], t: list[float], cols: list[list[float]]
               ) -> dict[str, np.ndarray]:
        out = {n: np.array(c, dtype=float) for n, c in zip(names, cols, strict=True)}
        out[self.time_name] = np.array(t, dtype=float)  # type: ignore[index]
        return out


def open_source(path: str | Path, *, time_column: str | None = None) -> LogSource:
    """The source for a path: a ``.npy`` file or a directory of them, or Parquet."""
    p = Path(path)
    if not p.exists():
        raise TraceError(f"cannot read log file {str(p)!r}: no such file or directory")
    if p.is_dir() or p.suffix == ".npy":
        return NpySource(p, time_column=time_column)
    if p.suffix in (".parquet", ".pq"):
        return ParquetSource(p, time_column=time_column)
    if p.suffix.lower() == ".csv":
        return CsvSource(p, time_column=time_column)
    raise TraceError(f"{p}: chunked evaluation reads .npy files, directories of them, "
                     f"Parquet (.parquet) and CSV; got {p.suffix or 'no suffix'}")
