"""`Trace`: sampled signals on one uniform time base.

Layout, fixed once for the whole library: each channel is an array of shape
``batch_shape x T`` (``[..., time]``), NumPy or torch; channels may have different
but broadcastable batch shapes (a constant obstacle beside a batch of robots, say).
A uniform grid is required because every window of metrics.md section 1 becomes a
fixed offset range in samples; non-uniform data is refused unless the caller asks
for `resample`, so no interpolation ever happens silently.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import array_api_compat
import numpy as np

from .errors import TraceError

__all__ = ["Trace", "resample"]

_UNIFORM_RTOL = 1e-6


def _as_array(name: str, value: Any) -> Any:
    if array_api_compat.is_torch_array(value):
        if not value.dtype.is_floating_point:
            value = value.double()
        return value
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TraceError(f"channel {name!r} is not numeric: {exc}") from None
    return arr


class Trace:
    """Named channels sampled at ``t_k = t0 + k dt``, ``k = 0..T-1``.

    Build one with `from_arrays`, `from_samples` (explicit time stamps), `from_dict`,
    `from_csv` or `from_pandas`. ``bounds`` maps a channel to the ``(lo, hi)`` range it
    is known to stay in; metrics that normalise (AGM) read it.
    """

    __slots__ = ("dt", "t0", "channels", "bounds", "T", "batch_shape", "_t")

    def __init__(
        self,
        channels: Mapping[str, Any],
        *,
        dt: float,
        t0: float = 0.0,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        if not channels:
            raise TraceError("a trace needs at least one channel")
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise TraceError(f"dt must be a positive finite number of seconds, got {dt}")
        t0 = float(t0)
        if not math.isfinite(t0):
            raise TraceError(f"t0 must be finite, got {t0}")
        arrays = {str(k): _as_array(str(k), v) for k, v in channels.items()}
        lengths = {k: (a.shape[-1] if a.ndim else None) for k, a in arrays.items()}
        for k, n in lengths.items():
            if n is None:
                raise TraceError(f"channel {k!r} is a scalar; channels have shape [..., time]")
        if len(set(lengths.values())) > 1:
            listing = ", ".join(f"{k}: {n}" for k, n in lengths.items())
            raise TraceError(f"channels have different numbers of samples ({listing})")
        T = next(iter(lengths.values()))
        if T == 0:
            raise TraceError("the trace is empty (0 samples)")
        try:
            batch = np.broadcast_shapes(*(tuple(a.shape[:-1]) for a in arrays.values()))
        except ValueError:
            listing = ", ".join(f"{k}: {tuple(a.shape)}" for k, a in arrays.items())
            raise TraceError(f"channel batch shapes do not broadcast ({listing})") from None
        kinds = {array_api_compat.is_torch_array(a) for a in arrays.values()}
        if len(kinds) > 1:
            raise TraceError("channels mix NumPy arrays and torch tensors; use one kind")
        for k, a in arrays.items():
            _check_finite(k, a, dt, t0)
        self.dt, self.t0, self.T, self.batch_shape = dt, t0, int(T), tuple(batch)
        self._t: np.ndarray | None = None
        self.channels: dict[str, Any] = arrays
        self.bounds: dict[str, tuple[float, float]] = {}
        for k, (lo, hi) in (bounds or {}).items():
            lo, hi = float(lo), float(hi)
            if not lo < hi:
                raise TraceError(f"bounds for channel {k!r} must satisfy lo < hi, got ({lo}, {hi})")
            self.bounds[str(k)] = (lo, hi)

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_arrays(
        cls,
        *,
        dt: float,
        t0: float = 0.0,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        **channels: Any,
    ) -> Trace:
        """Channels already on a uniform grid of step ``dt`` starting at ``t0``."""
        return cls(channels, dt=dt, t0=t0, bounds=bounds)

    @classmethod
    def from_samples(
        cls,
        t: Any,
        *,
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        source: str = "the time stamps",
        **channels: Any,
    ) -> Trace:
        """Channels with explicit time stamps ``t`` (1-D, strictly increasing).

        Stamps must be uniform (relative tolerance 1e-6 of the step) unless
        ``resample=DT`` is given, which interpolates every channel linearly onto the
        grid ``t[0], t[0] + DT, ...`` up to ``t[-1]``.
        """
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1:
            raise TraceError(f"{source} must be 1-D, got shape {t.shape}")
        if t.size == 0:
            raise TraceError("the trace is empty (0 samples)")
        bad = ~np.isfinite(t)
        if bad.any():
            raise TraceError(f"{source} hold a non-finite value at row {int(np.argmax(bad))}")
        steps = np.diff(t)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise TraceError(
                f"{source} are not strictly increasing: t[{i}] = {t[i]:g} is followed by "
                f"t[{i + 1}] = {t[i + 1]:g}"
            )
        for k, v in channels.items():
            shape = tuple(v.shape) if hasattr(v, "shape") else np.shape(v)
            n = shape[-1] if shape else None
            if n != t.size:
                raise TraceError(
                    f"channel {k!r} has {n} samples but there are {t.size} time stamps"
                )
        if resample is not None:
            return resample_samples(t, channels, float(resample), bounds=bounds)
        if t.size == 1:
            raise TraceError("one time stamp gives no time step; use from_arrays(dt=...)")
        dt = (t[-1] - t[0]) / (t.size - 1)
        dev = np.abs(steps - dt)
        if (dev > _UNIFORM_RTOL * dt).any():
            i = int(np.argmax(dev))
            raise TraceError(
                f"{source} are not uniform: the step is {steps[i]:g} s between rows {i} and "
                f"{i + 1} but {dt:g} s on average (min {steps.min():g}, max {steps.max():g}); "
                "pass resample=DT to interpolate onto a uniform grid"
            )
        return cls(channels, dt=dt, t0=float(t[0]), bounds=bounds)

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        *,
        time_key: str = "t",
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> Trace:
        """``{"t": [...], "x": [...], ...}``: one time entry and one entry per channel."""
        if time_key not in data:
            raise TraceError(f"no time entry {time_key!r}; the entries are {', '.join(data)}")
        chans = {k: v for k, v in data.items() if k != time_key}
        return cls.from_samples(data[time_key], resample=resample, bounds=bounds, **chans)

    @classmethod
    def from_csv(
        cls,
        path: str | Path,
        *,
        time_column: str | None = None,
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> Trace:
        """A CSV file with a header row: a time column (``t``, ``time``, or the first)
        and one column per channel."""
        path = Path(path)
        try:
            with path.open(newline="") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise TraceError(f"cannot read trace file {str(path)!r}: {exc.strerror}") from None
        rows = [r for r in rows if r and any(c.strip() for c in r)]
        if not rows:
            raise TraceError(f"{path}: the file is empty")
        header = [h.strip() for h in rows[0]]
        if time_column is None:
            time_column = next((h for h in header if h.lower() in ("t", "time")), header[0])
        if time_column not in header:
            raise TraceError(f"{path}: no column {time_column!r}; columns are {', '.join(header)}")
        if len(header) < 2:
            raise TraceError(f"{path}: needs a time column and at least one channel column")
        data = np.empty((len(rows) - 1, len(header)))
        for i, row in enumerate(rows[1:], start=2):
            if len(row) != len(header):
                raise TraceError(
                    f"{path}:{i}: {len(row)} fields, but the header has {len(header)}"
                )
            for j, cell in enumerate(row):
                try:
                    data[i - 2, j] = float(cell)
                except ValueError:
                    raise TraceError(
                        f"{path}:{i}: column {header[j]!r} holds {cell.strip()!r}, not a number"
                    ) from None
        tcol = header.index(time_column)
        chans = {h: data[:, j] for j, h in enumerate(header) if j != tcol}
        try:
            return cls.from_samples(data[:, tcol], resample=resample, bounds=bounds,
                                    source=f"{path}: the time stamps", **chans)
        except TraceError as exc:
            msg = str(exc)
            raise TraceError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None

    @classmethod
    def from_pandas(
        cls,
        df: Any,
        *,
        time_column: str | None = None,
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> Trace:
        """A DataFrame: time from ``time_column`` or, by default, a ``t``/``time``
        column, else the index (numeric seconds or a DatetimeIndex)."""
        cols = [str(c) for c in df.columns]
        if time_column is None:
            time_column = next((c for c in cols if c.lower() in ("t", "time")), None)
        if time_column is not None:
            t = df[time_column].to_numpy()
            chans = {str(c): df[c].to_numpy() for c in df.columns if str(c) != time_column}
        else:
            index = df.index
            if str(index.dtype).startswith("datetime"):
                t = np.asarray((index - index[0]).total_seconds(), dtype=np.float64)
            else:
                t = index.to_numpy()
            chans = {str(c): df[c].to_numpy() for c in df.columns}
        return cls.from_samples(t, resample=resample, bounds=bounds, **chans)

    # ------------------------------------------------------------ views
    @property
    def t(self) -> np.ndarray:
        """Sample times (computed once; read-only)."""
        if self._t is None:
            t = self.t0 + self.dt * np.arange(self.T)
            t.flags.writeable = False
            self._t = t
        return self._t

    @property
    def t_end(self) -> float:
        return self.t0 + self.dt * (self.T - 1)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.channels)

    def __getitem__(self, name: str) -> Any:
        return self.channels[name]

    def __len__(self) -> int:
        return self.T

    def __repr__(self) -> str:
        batch = f", batch_shape={self.batch_shape}" if self.batch_shape else ""
        return (f"Trace(channels={list(self.channels)}, T={self.T}, dt={self.dt:g}, "
                f"t0={self.t0:g}{batch})")


def _check_finite(name: str, a: Any, dt: float, t0: float) -> None:
    xp = array_api_compat.array_namespace(a)
    if bool(xp.all(xp.isfinite(a))):
        return
    values = _to_numpy(a)
    idx = np.argwhere(~np.isfinite(values))[0]
    k = int(idx[-1])
    kind = "NaN" if np.isnan(values[tuple(idx)]) else "an infinite value"
    where = f" (batch index {tuple(int(i) for i in idx[:-1])})" if len(idx) > 1 else ""
    raise TraceError(
        f"channel {name!r} holds {kind} at sample {k} (t = {t0 + k * dt:g} s){where}; "
        "remove or interpolate it before evaluating"
    )


def _to_numpy(a: Any) -> np.ndarray:
    if array_api_compat.is_torch_array(a):
        return a.detach().cpu().numpy()
    return np.asarray(a)


def resample_samples(
    t: np.ndarray,
    channels: Mapping[str, Any],
    dt: float,
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> Trace:
    """Linear interpolation of ``channels`` (stamped ``t``) onto a uniform grid of step ``dt``."""
    if not (math.isfinite(dt) and dt > 0):
        raise TraceError(f"resample step must be positive, got {dt}")
    n = math.floor((t[-1] - t[0]) / dt + 1e-9) + 1
    grid = t[0] + dt * np.arange(n)
    out = {}
    for k, v in channels.items():
        v = _to_numpy(_as_array(k, v))
        flat = v.reshape(-1, t.size)
        out[k] = np.stack([np.interp(grid, t, row) for row in flat]).reshape(*v.shape[:-1], n)
    return Trace(out, dt=dt, t0=float(t[0]), bounds=bounds)


def resample(t: Any, *, dt: float, bounds: Mapping[str, tuple[float, float]] | None = None,
             **channels: Any) -> Trace:
    """Public form of `Trace.from_samples(t, resample=dt, ...)`."""
    return Trace.from_samples(t, resample=dt, bounds=bounds, **channels)
