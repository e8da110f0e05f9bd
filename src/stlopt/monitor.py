"""`Monitor`: robustness online, sample by sample or in chunks, as values become known.

A future-time formula's value at sample k reads samples k .. k + H (H its horizon in
samples, docs/semantics.md section 1.4) and nothing else, so it is determined as soon
as sample k + H has arrived, and only the last H + 1 samples need to be kept. The
monitor keeps exactly those and evaluates the pending values with the offline
evaluator on that window: the values are the offline signal's by construction (one
implementation of every metric, not a second, online one to keep in step), for
every metric whose value at k reads only that window.

Two routes. Space robustness on formulas without until / release streams through
`semantics/kernels/streaming.py`: O(1) amortised per sample (monotonic deques), the
same floats. Every other case (the other metrics, until, release) re-evaluates the
window: an update that brings m samples evaluates a window of H + m samples, O(H + m)
vectorised work for m values, so O(1) amortised per sample when updates come in
chunks of at least H samples and O(H) per sample when they come one at a time.

Before a value is determined, `held` gives the value it would have if every channel
held its last sample to the horizon: a provisional value that becomes the value once
the horizon has arrived (what a dense reward needs at every step; `STLReward`'s step
mode is this).

Not supported: time robustness (``time``), whose predicates look to the end of the
current run of equal truth values, which may lie arbitrarily far ahead (section 5.2),
so no bounded window determines it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import Error
from .semantics.evaluator import expression_value, horizon_samples, robustness
from .semantics.kernels.streaming import build, streamable
from .stl import Formula, parse
from .stl.transforms import channels as formula_channels
from .trace import Trace, hold_last

__all__ = ["Monitor", "MonitorError", "Verdict", "UNSUPPORTED"]

UNSUPPORTED = {"time": "time robustness reads to the end of the current run of equal truth "
                       "values, arbitrarily far ahead: no bounded window determines it"}
_TIME_RTOL = 1e-6  # of dt: a sample time off the grid by more is an error


class MonitorError(Error, ValueError):
    """A sample the monitor cannot take (off the time grid, a missing channel, NaN)."""


@dataclass(frozen=True)
class Verdict:
    """The value at one sample time, known from ``known_at`` (the last sample it reads)."""

    t: float
    value: float
    known_at: float


class Monitor:
    """Online robustness of ``spec`` under ``metric``.

    ``update(t, x=..., y=...)`` takes one sample, ``update_many(t=[...], x=[...])`` a
    chunk; each returns the `Verdict` values that became known with it, in time order.
    Samples are on a uniform grid of step ``dt`` starting at the first sample's time.
    ``bounds`` are the channel bounds (AGM); metric parameters are keywords.
    ``route``: ``"auto"`` streams where it can (space robustness without until /
    release), ``"window"`` always re-evaluates the window, the faster choice when
    updates bring many samples at once (``bench/monitor.py``).
    """

    def __init__(self, spec: str | Formula, metric: str = "space", *, dt: float,
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 route: str = "auto", **params: Any) -> None:
        from .semantics import METRICS

        self.formula = parse(spec) if isinstance(spec, str) else spec
        if metric not in METRICS:
            METRICS[metric]  # raises with suggestions
        if metric in UNSUPPORTED:
            raise MonitorError(f"metric {metric!r} cannot be monitored online: "
                               f"{UNSUPPORTED[metric]}")
        METRICS[metric].resolve_params(params)
        if not METRICS[metric].accepts(self.formula):  # refused now, not at the horizon
            from .semantics.evaluator import _semantics

            probe = Trace({c: np.zeros(1) for c in formula_channels(self.formula)} or
                          {"_": np.zeros(1)}, dt=1.0)
            try:
                _semantics(metric, params).check(self.formula, probe)
            except Error as exc:
                raise MonitorError(str(exc)) from None
            raise MonitorError(f"metric {metric!r} cannot evaluate {self.formula}")
        from .stl.transforms import has_past

        if has_past(self.formula):  # until the monitor keeps the samples they read
            raise MonitorError("past-time operators (O, H, S, prev) are not monitored yet")
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
                or dt <= 0:
            raise MonitorError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        self.metric, self.params, self.dt = metric, dict(params), float(dt)
        self.bounds = dict(bounds or {})
        self.channels = tuple(sorted(formula_channels(self.formula)))
        # a formula of constants reads no channel; a trace needs one: keep a placeholder
        self._store = self.channels or ("_",)
        self.horizon = horizon_samples(self.formula, self.dt)  # H, in samples
        self.t0: float | None = None
        self.n = 0  # samples received
        self.emitted = 0  # values given out: samples 0 .. emitted - 1
        self._buf: dict[str, np.ndarray] = {c: np.empty(0) for c in self._store}
        self._first = 0  # sample index of _buf's first entry
        if route not in ("auto", "window", "streaming"):
            raise MonitorError(f"route must be 'auto', 'window' or 'streaming', got {route!r}")
        can_stream = metric == "space" and streamable(self.formula)
        if route == "streaming" and not can_stream:
            raise MonitorError("the streaming route serves space robustness on formulas "
                               "without until / release; use route='auto'")
        self.route = "window"
        if can_stream and route != "window":
            self.route = "streaming"
            self._root = build(self.formula, self.dt, expression_value)
            # the pending samples, for `held` (the streaming nodes keep values, not samples)
            self._recent = {c: deque(maxlen=self.horizon + 1) for c in self._store}

    def __repr__(self) -> str:
        return (f"Monitor({str(self.formula)!r}, metric={self.metric!r}, dt={self.dt}, "
                f"horizon={self.horizon} samples, received={self.n}, emitted={self.emitted})")

    @property
    def memory(self) -> int:
        """Samples (or, streaming, pending values) held: at most the horizon plus the
        last update's chunk."""
        if self.route == "streaming":
            return _held(self._root)
        return int(next(iter(self._buf.values())).shape[0]) if self._buf else 0

    def update(self, t: float, **channels: float) -> list[Verdict]:
        """One sample at time ``t``."""
        return self.update_many(t=[t], **{k: [v] for k, v in channels.items()})

    def update_many(self, t: Any, **channels: Any) -> list[Verdict]:
        """A chunk of samples: ``t`` and each channel 1-D of equal length."""
        times = np.asarray(t, dtype=float).reshape(-1)
        missing = [c for c in self.channels if c not in channels]
        if missing:
            raise MonitorError(f"sample at t = {times[0] if times.size else '?'}: no value for "
                               f"channel(s) {', '.join(missing)} (the formula reads "
                               f"{', '.join(self.channels)})")
        new = {}
        for c in self.channels:
            v = np.asarray(channels[c], dtype=float).reshape(-1)
            if v.shape != times.shape:
                raise MonitorError(f"channel {c!r} has {v.size} values for {times.size} times")
            bad = ~np.isfinite(v)
            if bad.any():
                i = int(np.argmax(bad))
                raise MonitorError(f"channel {c!r} is {v[i]} at t = {times[i]:g}: values must be "
                                   "finite")
            new[c] = v
        if times.size == 0:
            return []
        if self.t0 is None:
            self.t0 = float(times[0])
        expect = self.t0 + (self.n + np.arange(times.size)) * self.dt
        off = np.abs(times - expect) > _TIME_RTOL * self.dt
        if off.any():
            i = int(np.argmax(off))
            raise MonitorError(f"sample {self.n + i} is at t = {times[i]:g}, expected "
                               f"{expect[i]:g} (t0 {self.t0:g} + {self.n + i} x dt {self.dt:g})")
        if self.route == "streaming":
            return self._stream(times, new)
        if not self.channels:
            new["_"] = np.zeros(times.size)
        for c in self._store:
            self._buf[c] = np.concatenate([self._buf[c], new[c]])
        self.n += times.size
        return self._flush()

    def held(self) -> Verdict | None:
        """The value at the first sample not yet determined, if every channel held its
        last sample up to that sample's horizon (None while every sample received has
        its value: before the first, or always for a formula without a horizon). It is
        the sample's value as soon as its horizon has arrived, and it reads the same
        bounded window, so it costs one window evaluation."""
        if self.n == self.emitted:
            return None
        if self.route == "streaming":
            keep = self.n - self.emitted
            window = {c: np.fromiter(q, float)[len(q) - keep:] for c, q in self._recent.items()}
        else:
            window = {c: b[self.emitted - self._first:] for c, b in self._buf.items()}
        window = hold_last(window, self.horizon + 1)
        t = self.t0 + self.emitted * self.dt
        trace = Trace(window, dt=self.dt, t0=t,
                      bounds={k: v for k, v in self.bounds.items() if k in window})
        value = robustness(self.formula, trace, self.metric, **self.params)
        return Verdict(t, float(value), self.t0 + (self.n - 1) * self.dt)

    def _stream(self, times: np.ndarray, new: Mapping[str, np.ndarray]) -> list[Verdict]:
        out = []
        for c in self._store:
            self._recent[c].extend(new[c].tolist() if c in new else [0.0] * times.size)
        cols = [new[c].tolist() for c in self.channels]
        late = self.horizon * self.dt
        for i in range(times.size):
            sample = dict(zip(self.channels, (col[i] for col in cols), strict=True))
            for v in self._root.step(sample):
                t = self.t0 + self.emitted * self.dt
                out.append(Verdict(t, v, t + late))
                self.emitted += 1
        self.n += times.size
        return out

    def _flush(self) -> list[Verdict]:
        ready = self.n - self.horizon  # samples 0 .. ready - 1 are determined
        if ready <= self.emitted:
            return []
        # the window from the first pending sample to the newest
        lo = self.emitted - self._first
        window = {c: b[lo:] for c, b in self._buf.items()}
        trace = Trace(window, dt=self.dt, t0=self.t0 + self.emitted * self.dt,
                      bounds={k: v for k, v in self.bounds.items() if k in window})
        sig = robustness(self.formula, trace, self.metric, at="all", **self.params)
        count = ready - self.emitted
        values = np.asarray(sig.values)[:count]
        out = [Verdict(float(sig.t[i]), float(values[i]),
                       float(sig.t[i]) + self.horizon * self.dt) for i in range(count)]
        self.emitted = ready
        keep = self.emitted - self._first  # value k reads k .. k + H: older ones are done
        self._buf = {c: b[keep:] for c, b in self._buf.items()}
        self._first = self.emitted
        return out


def _held(node: Any) -> int:
    """Values a streaming node tree keeps (its deques and pending queues)."""
    own = len(getattr(node, "window", ())) + sum(len(q) for q in getattr(node, "pending", ()))
    kids = getattr(node, "children", None) or [c for c in (getattr(node, "child", None),) if c]
    return own + sum(_held(c) for c in kids)
