"""`VectorMonitor`: one monitor over N episodes in lock step, arrays in and out.

Reinforcement learning steps 64-1024 copies of an environment at once (Gymnasium's
vector environments), each in its own episode, resetting at its own times. One
`Monitor` per copy costs N Python calls per step; this is one call, one kernel
(`semantics/kernels/vector_streaming.py`): each episode's values are exactly what its
own `Monitor` gives (the same compiled program, the offline signal's floats bit for
bit), at the same samples.

Space robustness only: the other metrics' online route re-evaluates a window with the
offline evaluator per episode, which a batch does not make one call (episodes that
reset at different times have windows of different lengths). For those, use one
`Monitor` per episode.

Every check runs before any state changes: a refused update (a missing channel, a
batch of the wrong shape, NaN) leaves every episode as it was.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from typing import NamedTuple

import numpy as np

from .errors import Error
from .monitor import MonitorError, checked_dt, checked_formula
from .semantics import METRICS
from .stl import Formula

__all__ = ["VectorMonitor", "VectorVerdicts"]


class VectorVerdicts(NamedTuple):
    """What one step told about each episode: ``known[e]`` whether a value became
    known for episode e, ``value[e]`` that value (NaN where none did) and ``sample[e]``
    the index, in episode e, of the sample it is the value at (-1 where none)."""

    known: np.ndarray
    value: np.ndarray
    sample: np.ndarray


class VectorMonitor:
    """Space robustness of ``spec`` online over ``episodes`` episodes at once.

    ``update(x=xs, y=ys)`` takes one sample of every episode (each channel an array of
    ``episodes`` numbers) and returns `VectorVerdicts`; ``update_many`` takes ``m``
    samples of each (arrays ``episodes x m``). A sample's value is known once its
    horizon (``horizon`` samples) has arrived in its episode. ``reset(which)`` starts
    the episodes ``which`` (a boolean mask, indices, or all) anew: their next sample is
    their sample 0.
    """

    def __init__(self, spec: str | Formula, episodes: int, *, dt: float,
                 metric: str = "space") -> None:
        from .semantics.kernels.vector_streaming import VectorProgram

        self.formula = checked_formula(spec, metric)
        if METRICS[metric].online is not None:
            raise MonitorError(f"metric {metric!r} cannot be monitored online: "
                               f"{METRICS[metric].online}")
        if not METRICS[metric].min_max:
            raise MonitorError(
                f"VectorMonitor streams space robustness (a min / max metric) only, not "
                f"{metric!r}: its online route re-evaluates a window per episode; use one "
                "stlopt.Monitor per episode")
        if isinstance(episodes, bool | np.bool_) or not isinstance(episodes, numbers.Integral) \
                or episodes < 1:
            raise MonitorError(f"episodes must be a whole number >= 1, got {episodes!r}")
        checked_dt(dt, self.formula)  # (as Monitor: a float32 dt is not the float it reads as)
        episodes = int(episodes)
        try:  # a state too large
            self._prog = VectorProgram(self.formula, float(dt), episodes)
        except Error as exc:
            raise MonitorError(str(exc)) from None
        self.metric, self.dt, self.episodes = metric, float(dt), episodes
        self.channels = self._prog.channels
        self.horizon = self._prog.delay  # H, in samples
        self._emitted = np.zeros(episodes, dtype=np.int64)  # values given out, per episode
        self._one = np.zeros((len(self.channels), 1, episodes))  # `update`'s sample buffer

    def __repr__(self) -> str:
        return (f"VectorMonitor({str(self.formula)!r}, episodes={self.episodes}, "
                f"dt={self.dt}, horizon={self.horizon} samples)")

    @property
    def received(self) -> np.ndarray:
        """Samples received in each episode since its reset."""
        return self._prog.received.copy()

    @property
    def emitted(self) -> np.ndarray:
        """Values given out in each episode since its reset (a copy)."""
        return self._emitted.copy()

    @property
    def memory_bytes(self) -> int:
        """The state's size, fixed at build time (every ring at its full length)."""
        return self._prog.memory_bytes

    def update(self, /, **channels: object) -> VectorVerdicts:
        """One sample of every episode: each channel an array of ``episodes`` numbers."""
        X = self._plain(channels)
        if X is None:  # anything unusual: the checked path (its message, if it is refused)
            X = self._checked(channels, single=True)
        values, got = self._prog.feed(X)  # raises before any change
        known = got > 0
        value = values[:, 0]
        value[~known] = math.nan
        sample = np.where(known, self._emitted, -1)
        self._emitted += got
        return VectorVerdicts(known, value, sample)

    def _plain(self, channels: Mapping[str, object]) -> np.ndarray | None:
        """The fast path of `update`: float64 arrays of the episodes' length, finite,
        copied into the sample buffer; None where anything else came (then `_checked`)."""
        X = self._one
        for i, c in enumerate(self.channels):
            raw = channels.get(c)
            if type(raw) is not np.ndarray or raw.dtype != np.float64 \
                    or raw.shape != (self.episodes,):
                return None
            X[i, 0] = raw
        return X if np.isfinite(X).all() else None

    def update_many(self, /, **channels: object) -> tuple[np.ndarray, np.ndarray]:
        """``m`` samples of every episode (each channel ``episodes x m``): ``(values,
        counts)``, episode e's new values in ``values[e, :counts[e]]`` (NaN after), at
        its samples ``emitted[e] - counts[e]`` onwards (``emitted`` after the call)."""
        X = self._checked(channels, single=False)
        values, got = self._prog.feed(X)
        values[np.arange(values.shape[1])[None, :] >= got[:, None]] = math.nan
        self._emitted += got
        return values, got

    def reset(self, which: int | Iterable[int] | np.ndarray | None = None) -> None:
        """Start the episodes ``which`` anew: a boolean mask of ``episodes`` (a vector
        environment's ``terminated | truncated``), episode numbers (an int or a list of
        them, ``0 .. episodes - 1``), or None for all."""
        mask = self._mask(which)
        self._prog.reset(mask)
        self._emitted[mask] = 0

    def _mask(self, which: int | Iterable[int] | np.ndarray | None) -> np.ndarray:
        N = self.episodes
        if which is None:
            return np.ones(N, dtype=bool)
        if isinstance(which, bool | np.bool_):
            raise MonitorError(f"reset: {which!r} is neither a mask of {N} booleans nor "
                               "episode numbers")
        if isinstance(which, numbers.Integral):
            which = [int(which)]
        if isinstance(which, Mapping):
            raise MonitorError(f"reset: expected a mask of {N} booleans or episode numbers, "
                               f"got a mapping {which!r}")
        try:
            arr = np.asarray(which if isinstance(which, np.ndarray) else list(which))
        except TypeError:
            raise MonitorError(f"reset: expected a mask of {N} booleans or episode numbers, "
                               f"got {which!r}") from None
        if arr.dtype == bool:
            if arr.shape != (N,):
                raise MonitorError(f"reset: a mask must have one entry per episode ({N}), "
                                   f"got shape {arr.shape}")
            return arr.copy()
        if arr.ndim > 1:
            raise MonitorError(f"reset: expected a mask of {N} booleans or episode numbers, "
                               f"got shape {arr.shape}")
        if arr.size and arr.dtype.kind not in "iu":
            raise MonitorError(f"reset: episode numbers must be whole numbers (a mask must "
                               f"be booleans, e.g. dones.astype(bool)), got {arr.tolist()!r}")
        if arr.size and (arr.min() < 0 or arr.max() >= N):
            raise MonitorError(f"reset: episodes are numbered 0 .. {N - 1}, got "
                               f"{arr.tolist()!r}")
        if np.unique(arr).size < arr.size:  # (0 / 1 integers meant as a mask, say)
            raise MonitorError(f"reset: episode numbers repeat in {arr.tolist()!r}; a mask "
                               "must be booleans (e.g. dones.astype(bool))")
        mask = np.zeros(N, dtype=bool)
        mask[arr.astype(int)] = True
        return mask

    def _checked(self, channels: Mapping[str, object], single: bool) -> np.ndarray:
        """The batch as channels x m x episodes floats, checked (changes nothing)."""
        N = self.episodes
        missing = [c for c in self.channels if c not in channels]
        if missing:
            raise MonitorError(f"no value for channel(s) {', '.join(missing)} (the formula "
                               f"reads {', '.join(self.channels)})")
        shape = "(episodes,)" if single else "(episodes, samples)"
        arrays = []
        for c in self.channels:
            raw = channels[c]
            try:
                a = np.asarray(raw)
            except (TypeError, ValueError, RuntimeError) as exc:  # (torch: requires_grad)
                raise MonitorError(f"channel {c!r} must be numbers, got {raw!r} "
                                   f"({exc})") from None
            if a.dtype.kind not in "biuf" or np.ma.is_masked(raw):
                what = "masked values" if np.ma.is_masked(raw) else f"dtype {a.dtype}"
                raise MonitorError(f"channel {c!r} must be real numbers, got {what}: "
                                   f"{raw!r}")
            v = a.astype(float, copy=False)
            if (v.shape != (N,)) if single else (v.ndim != 2 or v.shape[0] != N):
                raise MonitorError(f"channel {c!r} has shape {v.shape}; expected {shape} "
                                   f"with {N} episodes")
            v = v.reshape(N, -1)
            if not np.isfinite(v).all():
                e, j = (int(i) for i in np.argwhere(~np.isfinite(v))[0])
                at = "" if single else f" (its sample {j} of this update)"
                raise MonitorError(f"channel {c!r} is {v[e, j]} in episode {e}{at}: values "
                                   "must be finite")
            arrays.append(v)
        counts = {a.shape[1] for a in arrays}
        if len(counts) > 1:
            got = ", ".join(f"{c}: {a.shape[1]}" for c, a in zip(self.channels, arrays,
                                                                   strict=True))
            raise MonitorError(f"every channel needs the same number of samples per "
                               f"episode, got {got}")
        if not arrays:  # a formula of constants reads no channel
            if not single:
                raise MonitorError("update_many counts samples by the channels, and this "
                                   "formula reads none: use update, one sample a call")
            return np.zeros((0, 1, N))
        return np.stack([a.T for a in arrays])
