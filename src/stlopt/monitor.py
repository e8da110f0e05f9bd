"""`Monitor`: robustness online, sample by sample or in chunks, as values become known.

A formula's value at sample k reads samples k - P .. k + H (H its horizon in samples,
docs/semantics.md section 1.4; P how far its past-time operators reach back, section
3.1) and nothing else, so it is determined as soon as sample k + H has arrived (past
operators add no delay), and only the samples those reads cover need to be kept.

Two routes. Space robustness streams through the compiled program of
`semantics/kernels/streaming.py`: every operator, O(1) amortised per sample (until and
release O(b)), the offline signal's floats bit for bit, one numba call per update or
chunk. The other metrics re-evaluate the window with the offline evaluator (one
implementation of every metric, not a second online one to keep in step): an update
that brings m samples evaluates P + H + m samples, so O(1) amortised per sample when
updates come in chunks of at least P + H samples and O(P + H) per sample one at a time.
Their window sums start at the window's first sample, so the last bits of a value can
differ from the offline signal's (docs/monitoring.md states the bound a test checks).

Every check, and every predicate, runs before any state changes: a refused update
(an error) leaves the monitor exactly as it was.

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
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from .errors import Error, EvaluationError
from .semantics import METRICS
from .semantics.evaluator import horizon_samples, past_samples, robustness
from .semantics.kernels.offline import OfflineProgram
from .semantics.kernels.streaming import build, streamable
from .stl import Formula
from .stl.transforms import channels as formula_channels
from .trace import Trace, hold_last

__all__ = ["Monitor", "MonitorError", "Verdict"]

_TIME_RTOL = 1e-6  # of dt: a sample time off the grid by more is an error


class MonitorError(Error, ValueError):
    """A sample the monitor cannot take (off the time grid, a missing channel, NaN)."""


class Verdict(NamedTuple):
    """The value at one sample time, known from ``known_at`` (the last sample it reads).
    (A named tuple: made per value, it must be cheap.)"""

    t: float
    value: float
    known_at: float


class Monitor:
    """Online robustness of ``spec`` under ``metric``.

    ``update(t, x=..., y=...)`` takes one sample, ``update_many(t=[...], x=[...])`` a
    chunk; each returns the `Verdict` values that became known with it, in time order.
    Samples are on a uniform grid of step ``dt`` starting at the first sample's time.
    ``bounds`` are the channel bounds (AGM); metric parameters are keywords.
    ``route``: ``"auto"`` streams space robustness (the compiled program of
    `semantics/kernels/streaming.py`), ``"window"`` always re-evaluates the window with
    the offline evaluator. A sample or chunk that is refused (an error) leaves the
    monitor exactly as it was.
    """

    def __init__(self, spec: str | Formula, metric: str = "space", *, dt: float,
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 route: str = "auto", **params: Any) -> None:
        self.formula = checked_formula(spec, metric)
        if METRICS[metric].online is not None:
            raise MonitorError(f"metric {metric!r} cannot be monitored online: "
                               f"{METRICS[metric].online}")
        METRICS[metric].resolve_params(params)
        checked_dt(dt, self.formula)
        if not METRICS[metric].accepts(self.formula):  # refused now, not at the horizon
            from .semantics.evaluator import _semantics

            probe = Trace({c: np.zeros(1) for c in formula_channels(self.formula)} or
                          {"_": np.zeros(1)}, dt=1.0)
            try:
                _semantics(metric, params).check(self.formula, probe)
            except Error as exc:
                raise MonitorError(str(exc)) from None
            raise MonitorError(f"metric {metric!r} cannot evaluate {self.formula}")
        self.metric, self.params, self.dt = metric, dict(params), float(dt)
        self.bounds = dict(bounds or {})
        self.channels = tuple(sorted(formula_channels(self.formula)))
        # a formula of constants reads no channel; a trace needs one: keep a placeholder
        self._store = self.channels or ("_",)
        self.horizon = horizon_samples(self.formula, self.dt)  # H, in samples
        self.past = past_samples(self.formula, self.dt)  # P: how far back a value reads
        self.t0: float | None = None
        self.n = 0  # samples received
        self.emitted = 0  # values given out: samples 0 .. emitted - 1
        self._buf: dict[str, np.ndarray] = {c: np.empty(0) for c in self._store}
        self._first = 0  # sample index of _buf's first entry
        if route not in ("auto", "window", "streaming"):
            raise MonitorError(f"route must be 'auto', 'window' or 'streaming', got {route!r}")
        self._min_max = METRICS[metric].min_max  # read once: held() asks per call
        can_stream = self._min_max and streamable(self.formula)
        if route == "streaming" and not can_stream:
            raise MonitorError("the streaming route serves space robustness (a min / max "
                               "metric) only; use route='auto'")
        self.route = "window"
        if can_stream and route != "window":
            self.route = "streaming"
            # the program keeps the samples `held` reads, too
            self._prog = build(self.formula, self.dt, self.horizon + self.past + 1)
        self._held_prog: OfflineProgram | None = None  # `held`'s, built on first use
        self._fast = self.route == "streaming" and bool(self.channels)
        self._tol = _TIME_RTOL * self.dt  # the fast path's grid check (small times)
        self._late = self.horizon * self.dt

    def __repr__(self) -> str:
        return (f"Monitor({str(self.formula)!r}, metric={self.metric!r}, dt={self.dt}, "
                f"horizon={self.horizon} samples, received={self.n}, emitted={self.emitted})")

    @property
    def memory(self) -> int:
        """Samples (or, streaming, values) held: at most what the pending values read
        (the horizon and the past reach) plus the last update's chunk."""
        if self.route == "streaming":
            return self._prog.memory
        return int(next(iter(self._buf.values())).shape[0]) if self._buf else 0

    def update(self, t: float, **channels: float) -> list[Verdict]:
        """One sample at time ``t``: a number per channel."""
        if self._fast and self.t0 is not None:
            # the fast path: plain floats; anything unusual takes the checked path
            try:
                tf = float(t)
                row = [float(channels[c]) for c in self.channels]
            except (KeyError, TypeError, ValueError):
                return self._update(t, channels, True)
            expect = self.t0 + self.n * self.dt
            # a non-finite value makes the sum non-finite; then the checked path decides
            if abs(tf - expect) <= self._tol and math.isfinite(sum(row)):
                prog = self._prog
                x1 = prog.x1
                for i, v in enumerate(row):
                    x1[i, 0] = v
                count = prog.feed1()  # raises before any change
                self.n += 1
                if not count:
                    return []
                k = self.emitted
                self.emitted += 1
                t_k = self.t0 + k * self.dt
                return [Verdict(t_k, float(prog._out1[0]), t_k + self._late)]
        return self._update(t, channels, True)

    def update_many(self, t: Any, **channels: Any) -> list[Verdict]:
        """A chunk of samples: ``t`` and each channel 1-D of equal length. Refused
        whole (an error, the monitor unchanged) if any sample is bad."""
        return self._update(t, channels, False)

    def _checked(self, t: Any, channels: Mapping[str, Any], single: bool
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The chunk's times and its channels (in `channels` order) as float arrays,
        checked; raises `MonitorError` naming the first problem. Changes nothing."""
        what = "a time in seconds" if single else "a 1-D sequence of times in seconds"
        try:
            times = np.asarray(t, dtype=float)
        except (TypeError, ValueError):
            raise MonitorError(f"t must be {what}, got {t!r}") from None
        if times.ndim != (0 if single else 1):
            raise MonitorError(f"t must be {what}, got {t!r} (shape {times.shape})")
        times = times.reshape(-1)
        bad_t = ~np.isfinite(times)
        if bad_t.any():
            raise MonitorError(f"time {times[int(np.argmax(bad_t))]} at position "
                               f"{int(np.argmax(bad_t))}: times must be finite")
        missing = [c for c in self.channels if c not in channels]
        if missing:
            raise MonitorError(f"sample at t = {times[0] if times.size else '?'}: no value for "
                               f"channel(s) {', '.join(missing)} (the formula reads "
                               f"{', '.join(self.channels)})")
        X = np.empty((len(self.channels), times.size))
        for i, c in enumerate(self.channels):
            raw = channels[c]
            try:
                v = np.asarray(raw, dtype=float)
            except (TypeError, ValueError):
                raise MonitorError(f"channel {c!r} must be {'a number' if single else 'numbers'}"
                                   f", got {raw!r}") from None
            if single and v.ndim:
                raise MonitorError(f"channel {c!r} must be a number, got {raw!r} (use "
                                   "update_many for chunks)")
            if v.ndim > 1 or v.size != times.size:
                raise MonitorError(f"channel {c!r} has {v.size} values for {times.size} times "
                                   f"(shape {v.shape}): one value per time, 1-D")
            v = v.reshape(-1)
            bad = ~np.isfinite(v)
            if bad.any():
                j = int(np.argmax(bad))
                raise MonitorError(f"channel {c!r} is {v[j]} at t = {times[j]:g}: values must be "
                                   "finite")
            X[i] = v
        if times.size:
            t0 = float(times[0]) if self.t0 is None else self.t0
            expect = t0 + (self.n + np.arange(times.size)) * self.dt
            # off the grid by more than a millionth of dt (or, for large times such as
            # epoch seconds, than the rounding of the time stamps themselves)
            tol = _TIME_RTOL * self.dt + 8 * np.spacing(np.abs(expect))
            off = np.abs(times - expect) > tol
            if off.any():
                i = int(np.argmax(off))
                raise MonitorError(f"sample {self.n + i} is at t = {times[i]:.15g}, expected "
                                   f"{expect[i]:.15g} (t0 {t0:.15g} + {self.n + i} x dt "
                                   f"{self.dt:g})")
        return times, X

    def update_arrays(self, t: Any, **channels: Any) -> tuple[np.ndarray, np.ndarray]:
        """`update_many` as arrays, for throughput: ``(times, values)`` of the values that
        became known (each known at its time plus the horizon), no object per value."""
        first, values = self._advance(t, channels, False)
        return self.t0 + (first + np.arange(values.size)) * self.dt if values.size else \
            np.empty(0), values

    def _update(self, t: Any, channels: Mapping[str, Any], single: bool) -> list[Verdict]:
        first, values = self._advance(t, channels, single)
        t0, dt, late = self.t0, self.dt, self.horizon * self.dt
        return [Verdict(t0 + (first + i) * dt, v, t0 + (first + i) * dt + late)
                for i, v in enumerate(values.tolist())]

    def _advance(self, t: Any, channels: Mapping[str, Any], single: bool
                 ) -> tuple[int, np.ndarray]:
        """Take the chunk (checked first; nothing changes if it is refused): the index
        of the first new value and the new values."""
        times, X = self._checked(t, channels, single)
        first = self.emitted
        if times.size == 0:
            return first, np.empty(0)
        t0 = float(times[0]) if self.t0 is None else self.t0
        if self.route == "streaming":
            values = self._prog.feed(X)  # raises before any change
            self.t0 = t0
            self.n += times.size
            self.emitted += values.size
            return first, values
        new = dict(zip(self.channels, X, strict=True)) if self.channels else {
            "_": np.zeros(times.size)}
        buf = {c: np.concatenate([self._buf[c], new[c]]) for c in self._store}
        values, state = self._flush(buf, self.n + times.size, t0)  # raises before any change
        self.t0 = t0
        self.n += times.size
        self._buf, self._first, self.emitted = state
        return first, values

    def held(self) -> Verdict | None:
        """The value at the first sample not yet determined, if every channel held its
        last sample up to that sample's horizon (None while every sample received has
        its value: before the first, or always for a formula without a horizon). It is
        the sample's value as soon as its horizon has arrived. Space robustness pads
        only as far as the held tail can change a value (min / max ignore repeats), so
        the cost grows with the samples received, not with the formula's horizon;
        other metrics count repeats and pad to the horizon, refused beyond
        ``HELD_LIMIT`` samples."""
        if self.n == self.emitted:
            return None
        e = self.emitted
        start = max(e - self.past, 0)  # the first sample the value at e reads
        if self.route == "streaming":
            window = self._prog.recent(self.n - start) if self.channels else {
                "_": np.zeros(self.n - start)}
        else:
            window = {c: b[start - self._first:] for c, b in self._buf.items()}
        formula, horizon = self.formula, self.horizon
        if self._min_max and self.channels and self.past + horizon < _HELD_FUSED:
            # the fused offline program (built once) on the tail padded to the whole
            # horizon: one compiled call, where a held formula would walk a new formula
            if self._held_prog is None:
                self._held_prog = OfflineProgram(self.formula, self.dt)
            # one length for every call (e - start <= past), so the program's buffers
            # are laid out once; samples past e's horizon change nothing at e
            length = self.past + horizon + 1
            cols = hold_last(window, length)
            prog = self._held_prog
            try:
                value = prog.signal([cols[c] for c in prog.channels], length,
                                    start=e - start, stop=e - start + 1)[0]
                t = self.t0 + e * self.dt
                return Verdict(t, float(value), self.t0 + (self.n - 1) * self.dt)
            except EvaluationError:  # a sample no operator reads? the walk below decides
                pass
        if self._min_max:
            formula = held_formula(formula, self.n - 1 - start, self.dt)
            horizon = horizon_samples(formula, self.dt)
        length = (e - start) + horizon + 1
        if length > HELD_LIMIT:
            raise MonitorError(f"held() would pad the {self.n - start} samples it reads to "
                               f"{length} (the formula's horizon is {self.horizon} samples), "
                               f"more than {HELD_LIMIT}: under {self.metric!r} every held "
                               "sample counts, so no shorter trace gives the value")
        window = hold_last(window, length)
        t = self.t0 + e * self.dt
        trace = Trace(window, dt=self.dt, t0=self.t0 + start * self.dt,
                      bounds={k: v for k, v in self.bounds.items() if k in window})
        value = robustness(formula, trace, self.metric, at=t, **self.params)
        return Verdict(t, float(value), self.t0 + (self.n - 1) * self.dt)

    def _flush(self, buf: dict[str, np.ndarray], n: int, t0: float
               ) -> tuple[np.ndarray, tuple[dict[str, np.ndarray], int, int]]:
        """The window route: the values that ``n`` samples determine, and the state to
        keep (buffers, their first sample, values emitted), computed without changing
        the monitor."""
        ready = n - self.horizon  # samples 0 .. ready - 1 are determined
        if ready <= self.emitted:
            return np.empty(0), (buf, self._first, self.emitted)
        # from the first sample the first pending value reads to the newest
        lo = max(self.emitted - self.past, 0)
        window = {c: b[lo - self._first:] for c, b in buf.items()}
        trace = Trace(window, dt=self.dt, t0=t0 + lo * self.dt,
                      bounds={k: v for k, v in self.bounds.items() if k in window})
        sig = robustness(self.formula, trace, self.metric, at="all", **self.params)
        skip, count = self.emitted - lo, ready - self.emitted
        values = np.asarray(sig.values, dtype=float)[skip:skip + count]
        first = max(ready - self.past, 0)  # value k reads k - P .. k + H: older are done
        kept = {c: b[first - self._first:] for c, b in buf.items()}
        return values, (kept, first, ready)


HELD_LIMIT = 10**7  # samples: the longest padded window `held` builds (80 MB a channel)
# below this many padded samples, a min / max metric's `held` pads to the whole horizon and
# runs the fused offline program; beyond, it cuts the formula to the tail (`held_formula`)
_HELD_FUSED = 1 << 16


def held_formula(f: Formula, last: int, dt: float) -> Formula:
    """``f`` with each future interval cut to what a signal that is constant from
    sample ``last`` on (a held tail; sample 0 the first one read) can distinguish,
    which gives the same value under space robustness: min and max ignore repeats.

    Every node's value is constant from sample ``L`` on (``L = last`` at the
    predicates; a past window ``[a, b]`` adds ``b``, prev 1). A future window at
    ``j >= 0`` that reaches past its operand's ``L`` sees the operand's values up to
    ``L`` and then repeats of the constant, so ``[a, b]`` can become
    ``[min(a, L + 1), max(a', min(b, L + 1))]``: the same set of values (until and
    release: the terms beyond ``L`` only decrease, the first of them is kept)."""
    from .semantics.evaluator import sample_offsets
    from .stl.ast import FUTURE, PAST, Interval, Prev
    from .stl.transforms import children, with_children

    def walk(g: Formula) -> tuple[Formula, int]:
        kids = [walk(c) for c in children(g)]
        new = with_children(g, tuple(k for k, _ in kids)) if kids else g
        L = max((lc for _, lc in kids), default=last)
        if isinstance(new, Prev):
            return new, L + 1
        if isinstance(new, PAST):
            return new, L + sample_offsets(new.interval, dt)[1]
        if isinstance(new, FUTURE):
            a, b = sample_offsets(new.interval, dt)
            a2 = min(a, L + 1)
            b2 = max(a2, min(b, L + 1))
            if (a2, b2) != (a, b):
                new = type(new)(Interval(a2 * dt, b2 * dt), *children(new))
        return new, L

    return walk(f)[0]


def checked_formula(spec: object, metric: object) -> Formula:
    """The formula of ``spec`` (text or a Formula), and ``metric`` a registered name:
    the checks every monitor makes first."""
    from .semantics.evaluator import _formula

    if not isinstance(spec, (str, Formula)):
        raise MonitorError(f"the specification must be text or a stlopt.Formula, got "
                           f"{type(spec).__name__} {spec!r}")
    formula = _formula(spec)
    if not isinstance(metric, str):
        raise MonitorError(f"metric must be a metric's name, got {metric!r}")
    if metric not in METRICS:
        METRICS[metric]  # raises with suggestions
    return formula


def checked_dt(dt: object, formula: Formula) -> None:
    """``dt`` a finite number of seconds > 0 at which every interval of ``formula``
    holds a sample (refused now, as offline)."""
    from .semantics.evaluator import _check_intervals

    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
            or dt <= 0:
        raise MonitorError(f"dt must be a finite number of seconds > 0, got {dt!r}")
    try:
        _check_intervals(formula, float(dt))
    except Error as exc:
        raise MonitorError(str(exc)) from None
