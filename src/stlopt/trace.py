"""`Trace`: sampled signals on one uniform time base.

Layout, fixed once for the whole library: each channel is an array of shape
``batch_shape x T`` (``[..., time]``), NumPy or torch; channels may have different
but broadcastable batch shapes (a constant obstacle beside a batch of robots, say).
A uniform grid is required because every window (docs/semantics.md section 1.2) becomes a
fixed offset range in samples; non-uniform data is refused unless the caller asks
for `resample`, so no interpolation ever happens silently.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import array_api_compat
import numpy as np

from .errors import TraceError, did_you_mean

if TYPE_CHECKING:
    import pandas as pd
    import torch
    from numpy.typing import ArrayLike

    from .semantics.backend import Array

__all__ = ["Trace", "resample", "stack_traces", "hold_last"]

_UNIFORM_RTOL = 1e-6
_MAX_SAMPLES = 10**7  # resample's grid: 80 MB per channel (10^9 asked for 8 GB each and
# died of a MemoryError); a finer grid than this over a whole file is a typo


def _torch_float64() -> torch.dtype:
    import torch

    return torch.float64


def _as_array(name: str, value: object) -> Array:
    """A channel's samples as a float array (torch tensors stay torch), or a `TraceError`."""
    if array_api_compat.is_torch_array(value):
        if value.dtype.is_complex:
            raise TraceError(f"channel {name!r} holds complex numbers; channels are real")
        # float64 whatever came in: the kernels' identities and paddings (and their
        # precision guarantees) are float64's; the cast is differentiable, so gradients
        # still reach a float32 leaf (float32 / float16 traces crashed LSE and smooth)
        if value.dtype != _torch_float64():
            value = value.double()
        return value
    if value is None:
        raise TraceError(f"channel {name!r} is None, not an array of numbers")
    if isinstance(value, (str, bytes, Mapping)):
        raise TraceError(f"channel {name!r} is a {type(value).__name__}, not an array of "
                         "numbers")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TraceError(f"channel {name!r} is not an array of numbers: {exc}") from None
    if raw.dtype.kind == "c":
        raise TraceError(f"channel {name!r} holds complex numbers; channels are real")
    if raw.dtype.kind not in "biufO":
        raise TraceError(f"channel {name!r} is not numeric: it holds {raw.dtype} values")
    try:
        return raw.astype(np.float64, copy=False)
    except (TypeError, ValueError) as exc:
        raise TraceError(f"channel {name!r} is not numeric: {exc}") from None


def _number(what: str, value: object) -> float:
    """A scalar argument (``dt``, ``t0``, ``resample``, a bound) as a float, or a `TraceError`."""
    if value is None:
        raise TraceError(f"{what} must be a number, got None")
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise TraceError(f"{what} must be a number, got {type(value).__name__} {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise TraceError(f"{what} must be a number, got {type(value).__name__} "
                         f"{value!r}") from None


def _bounds(bounds: object, names: Collection[str]) -> dict[str, tuple[float, float]]:
    if bounds is None:
        return {}
    if not isinstance(bounds, Mapping):
        raise TraceError("bounds must map channel names to (lo, hi) pairs, got "
                         f"{type(bounds).__name__}")
    out: dict[str, tuple[float, float]] = {}
    for k, pair in bounds.items():
        k = str(k)
        if k not in names:
            hint = did_you_mean(k, names)
            raise TraceError(f"bounds given for channel {k!r}{hint}, which the trace does not "
                             f"have; its channels are {', '.join(names)}")
        if isinstance(pair, (str, bytes, Mapping)) or not hasattr(pair, "__len__"):
            raise TraceError(f"bounds for channel {k!r} must be a (lo, hi) pair, got {pair!r}")
        if len(pair) != 2:
            raise TraceError(f"bounds for channel {k!r} must be a (lo, hi) pair, got "
                             f"{len(pair)} values {tuple(pair)!r}")
        lo = _number(f"the lower bound of channel {k!r}", pair[0])
        hi = _number(f"the upper bound of channel {k!r}", pair[1])
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise TraceError(f"bounds for channel {k!r} must be finite, got ({lo}, {hi})")
        if not lo < hi:
            raise TraceError(f"bounds for channel {k!r} must satisfy lo < hi, got ({lo}, {hi})")
        out[k] = (lo, hi)
    return out


def _time_stamps(t: object, source: str) -> np.ndarray:
    if t is None or isinstance(t, (str, bytes, Mapping)):
        what = "None" if t is None else f"a {type(t).__name__}"
        raise TraceError(f"{source} must be an array of numbers, got {what}")
    try:
        return np.asarray(_to_numpy(t), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TraceError(f"{source} are not numbers: {exc}") from None


class Trace:
    """Named channels sampled at ``t_k = t0 + k dt``, ``k = 0..T-1``.

    Build one with `from_arrays`, `from_samples` (explicit time stamps), `from_dict`,
    `from_csv` or `from_pandas`. ``bounds`` maps a channel to the ``(lo, hi)`` range it
    is known to stay in; metrics that normalise (AGM) read it.
    """

    __slots__ = ("dt", "t0", "channels", "bounds", "T", "batch_shape", "_t")

    def __init__(
        self,
        channels: Mapping[str, ArrayLike],
        *,
        dt: float,
        t0: float = 0.0,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        if channels is None or (isinstance(channels, Mapping) and not channels):
            raise TraceError("a trace needs at least one channel")
        if not isinstance(channels, Mapping):
            raise TraceError("channels must be a mapping of names to arrays, got "
                             f"{type(channels).__name__}")
        dt = _number("dt", dt)
        if not (math.isfinite(dt) and dt > 0):
            raise TraceError(f"dt must be a positive finite number of seconds, got {dt}")
        t0 = _number("t0", t0)
        if not math.isfinite(t0):
            raise TraceError(f"t0 must be finite, got {t0}")
        arrays: dict[str, Array] = {}
        for key, v in channels.items():
            k = str(key)
            if not k:
                raise TraceError("a channel has an empty name")
            if k in arrays:
                raise TraceError(f"two channels are named {k!r}")
            arrays[k] = _as_array(k, v)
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
        self.channels: dict[str, Array] = arrays
        self.bounds: dict[str, tuple[float, float]] = _bounds(bounds, arrays)

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_arrays(
        cls,
        /,
        *,
        dt: float,
        t0: float = 0.0,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        **channels: ArrayLike,
    ) -> Trace:
        """Channels already on a uniform grid of step ``dt`` starting at ``t0``.

        Channels named ``dt``, ``t0`` or ``bounds`` cannot be keywords here: pass a
        mapping to the constructor, ``Trace({"dt": ...}, dt=0.01)``.
        """
        return cls(channels, dt=dt, t0=t0, bounds=bounds)

    @classmethod
    def from_samples(
        cls,
        t: ArrayLike,
        /,
        *,
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        source: str = "the time stamps",
        **channels: ArrayLike,
    ) -> Trace:
        """Channels with explicit time stamps ``t`` (1-D, strictly increasing).

        Stamps must be uniform (to 1e-6 of the step, plus the stamps' own float spacing:
        epoch seconds are 2.4e-7 s apart in their last bit) unless
        ``resample=DT`` is given, which interpolates every channel linearly onto the
        grid ``t[0], t[0] + DT, ...`` up to ``t[-1]``. A channel may be called ``t``;
        channels named ``resample``, ``bounds`` or ``source`` need `from_dict`.
        """
        return cls._from_samples(t, channels, resample=resample, bounds=bounds, source=source)

    @classmethod
    def _from_samples(
        cls,
        t: ArrayLike,
        channels: Mapping[str, ArrayLike | tuple[np.ndarray, ArrayLike]],
        *,
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        source: str = "the time stamps",
        origin: float | None = None,
    ) -> Trace:
        """``origin``: when given, ``t`` is relative to it (exact differences of decimal
        stamps, `logs.csvlog`); else ``t`` is absolute and its float spacing is allowed
        for in the uniformity check."""
        t = _time_stamps(t, source)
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
        channels = {str(k): _as_array(str(k), v) for k, v in channels.items()}
        for k, v in channels.items():
            n = v.shape[-1] if v.ndim else None
            if n is None:
                raise TraceError(f"channel {k!r} is a scalar; channels have shape [..., time]")
            if n != t.size:
                raise TraceError(
                    f"channel {k!r} has {n} samples but there are {t.size} time stamps"
                )
        if origin is None:
            # absolute float stamps: each is off its true time by up to half an ulp of its
            # magnitude (1.2e-7 s at epoch times), which is not jitter
            slack = 2 * float(np.spacing(np.abs(t).max()))
            origin, t = float(t[0]), t - t[0]
        else:
            slack = 2 * float(np.spacing(np.abs(t).max()))
        if resample is not None:
            return resample_samples(t, channels, _number("resample", resample), bounds=bounds,
                                    origin=origin)
        if t.size == 1:
            raise TraceError("one time stamp gives no time step; use from_arrays(dt=...)")
        dt = (t[-1] - t[0]) / (t.size - 1)
        dev = np.abs(steps - dt)
        if (dev > _UNIFORM_RTOL * dt + 2 * slack).any():
            i = int(np.argmax(dev))
            raise TraceError(
                f"{source} are not uniform: the step is {steps[i]:g} s between rows {i} and "
                f"{i + 1} but {dt:g} s on average (min {steps.min():g}, max {steps.max():g}); "
                "pass resample=DT to interpolate onto a uniform grid"
            )
        return cls(channels, dt=dt, t0=origin + float(t[0]), bounds=bounds)

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, ArrayLike],
        *,
        time_key: str = "t",
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> Trace:
        """``{"t": [...], "x": [...], ...}``: one time entry and one entry per channel
        (channels may have any name)."""
        if not isinstance(data, Mapping):
            raise TraceError(f"from_dict takes a mapping, got {type(data).__name__}")
        if time_key not in data:
            raise TraceError(f"no time entry {time_key!r}; the entries are {', '.join(data)}")
        chans = {k: v for k, v in data.items() if k != time_key}
        return cls._from_samples(data[time_key], chans, resample=resample, bounds=bounds)

    @classmethod
    def from_csv(
        cls,
        path: str | Path,
        *,
        time_column: str | None = None,
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> Trace:
        """A UTF-8 CSV file with a header row: a time column and one column per channel.

        The time column is ``time_column`` if given, else the one column named ``t`` or
        ``time`` (any case); a file with neither, or with both, needs ``time_column=``.
        Every column needs a distinct, non-empty name (a leading byte-order mark is
        dropped); channels may have any name, ``t`` included when another column is time.
        """
        from .logs.csvlog import read_csv

        origin, chans = read_csv(path, time_column=time_column)
        return _from_columns(cls, str(path), origin, chans, resample=resample, bounds=bounds)

    @classmethod
    def from_pandas(
        cls,
        df: pd.DataFrame,
        *,
        time_column: str | None = None,
        resample: float | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> Trace:
        """A DataFrame: time from ``time_column`` or, by default, the one ``t``/``time``
        column (any case; both is an error), else the index (numeric seconds or a
        DatetimeIndex)."""
        cols = [str(c) for c in df.columns]
        dup = next((c for i, c in enumerate(cols) if c in cols[:i]), None)
        if dup is not None:
            raise TraceError(f"two columns are named {dup!r}")
        if time_column is None:
            named = [c for c in cols if c.lower() in ("t", "time")]
            if len(named) > 1:
                raise TraceError(f"columns {' and '.join(map(repr, named))} could each be the "
                                 "time column; pass time_column= to choose")
            time_column = named[0] if named else None
        if time_column is not None:
            if time_column not in cols:
                raise TraceError(f"no column {time_column!r}; columns are {', '.join(cols)}")
            by_name = dict(zip(cols, df.columns, strict=True))
            t = df[by_name[time_column]].to_numpy()
            chans = {str(c): df[c].to_numpy() for c in df.columns if str(c) != time_column}
        else:
            index = df.index
            if str(index.dtype).startswith("datetime"):
                t = np.asarray((index - index[0]).total_seconds(), dtype=np.float64)
            else:
                t = index.to_numpy()
            chans = {str(c): df[c].to_numpy() for c in df.columns}
        return cls._from_samples(t, chans, resample=resample, bounds=bounds)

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

    def __getitem__(self, name: str) -> Array:
        return self.channels[name]

    def __len__(self) -> int:
        return self.T

    def __repr__(self) -> str:
        batch = f", batch_shape={self.batch_shape}" if self.batch_shape else ""
        return (f"Trace(channels={list(self.channels)}, T={self.T}, dt={self.dt:g}, "
                f"t0={self.t0:g}{batch})")


def hold_last(channels: Mapping[str, np.ndarray], length: int) -> dict[str, np.ndarray]:
    """Channels (1-D, non-empty) extended to ``length`` samples by holding each one's last
    sample: the convention for a trace that stops before its horizon (an episode that
    ends early, a prefix scored as if the system stayed where it is)."""
    return {c: np.concatenate([v, np.full(length - v.size, v[-1])]) if v.size < length else v
            for c, v in channels.items()}


def stack_traces(traces: list[Trace]) -> Trace:
    """Unbatched traces of one grid (same channels, dt, t0, length) as a batch ``(N,)``:
    episodes of a simulator without a batched form, run one by one."""
    if not traces:
        raise TraceError("no traces to stack")
    first = traces[0]
    for i, tr in enumerate(traces):
        if tr.batch_shape:
            raise TraceError(f"trace {i} is already batched (shape {tr.batch_shape})")
        if (set(tr.channels) != set(first.channels) or tr.T != first.T
                or tr.dt != first.dt or tr.t0 != first.t0):
            raise TraceError(f"trace {i} differs from trace 0 in channels, length, dt or t0 "
                             f"({sorted(tr.channels)}, {tr.T} samples, dt {tr.dt:g}, t0 "
                             f"{tr.t0:g}; trace 0: {sorted(first.channels)}, {first.T}, "
                             f"{first.dt:g}, {first.t0:g})")
    xp = array_api_compat.array_namespace(*first.channels.values())
    chans = {k: xp.stack([tr.channels[k] for tr in traces]) for k in first.channels}
    return Trace(chans, dt=first.dt, t0=first.t0, bounds=first.bounds)


def _check_finite(name: str, a: Array, dt: float, t0: float) -> None:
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


def _to_numpy(a: ArrayLike) -> np.ndarray:
    if array_api_compat.is_torch_array(a):
        return a.detach().cpu().numpy()
    return np.asarray(a)


def resample_samples(
    t: np.ndarray,
    channels: Mapping[str, ArrayLike | tuple[np.ndarray, ArrayLike]],
    dt: float,
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    origin: float = 0.0,
) -> Trace:
    """Linear interpolation of ``channels`` (stamped ``origin + t``) onto a uniform grid of
    step ``dt``; a channel may have its own stamps, given as ``(t, values)``."""
    if not (math.isfinite(dt) and dt > 0):
        raise TraceError(f"resample step must be positive, got {dt}")
    span = (t[-1] - t[0]) / dt
    if span >= _MAX_SAMPLES:
        raise TraceError(f"resample={dt:g} s over {t[-1] - t[0]:g} s would make {span:.3g} "
                         f"samples (at most {_MAX_SAMPLES:.0e})")
    n = math.floor(span + 1e-9) + 1
    try:
        grid = t[0] + dt * np.arange(n)
        out = {}
        for k, v in channels.items():
            own = t
            if isinstance(v, tuple):
                own, v = v
            v = _to_numpy(_as_array(k, v))
            flat = v.reshape(-1, own.size)
            out[k] = np.stack([np.interp(grid, own, row) for row in flat]).reshape(
                *v.shape[:-1], n)
    except MemoryError:
        raise TraceError(f"resample={dt:g} s makes {n} samples per channel, more than this "
                         "machine's memory holds; resample more coarsely") from None
    return Trace(out, dt=dt, t0=origin + float(t[0]), bounds=bounds)


def _from_columns(cls: type[Trace], where: str, origin: float,
                  chans: Mapping[str, tuple[np.ndarray, np.ndarray]], *,
                  resample: float | None, bounds: Mapping[str, tuple[float, float]] | None
                  ) -> Trace:
    """A trace of a read log's channels (`logs.csvlog.read_csv`): one uniform grid, or
    resampled onto one; channels with their own time stamps need ``resample``."""
    stamps = [t for t, _ in chans.values()]
    shared = all(s is stamps[0] for s in stamps)
    try:
        if shared:
            return cls._from_samples(stamps[0], {k: v for k, (_, v) in chans.items()},
                                     resample=resample, bounds=bounds, origin=origin,
                                     source=f"{where}: the time stamps")
        if resample is None:
            sparse = next(k for k, (t, _) in chans.items() if t.size < max(map(len, stamps)))
            raise TraceError(f"{where}: channel {sparse!r} has empty cells (its own time "
                             "stamps); pass resample=DT to interpolate onto a uniform grid, "
                             "or evaluate in dense time (stlopt.logs.Log)")
        lo = max(float(t[0]) for t in stamps)
        hi = min(float(t[-1]) for t in stamps)
        if hi <= lo:
            raise TraceError(f"{where}: the channels' time spans do not overlap")
        grid = np.array([lo, hi])
        return resample_samples(grid, dict(chans), _number("resample", resample),
                                bounds=bounds, origin=origin)
    except TraceError as exc:
        msg = str(exc)
        raise TraceError(msg if msg.startswith(where) else f"{where}: {msg}") from None


def resample(t: ArrayLike, /, *, dt: float, bounds: Mapping[str, tuple[float, float]] | None = None,
             **channels: ArrayLike) -> Trace:
    """Public form of `Trace.from_samples(t, resample=dt, ...)`."""
    return Trace._from_samples(t, channels, resample=_number("dt", dt), bounds=bounds)
