"""`STLReward`: a Gymnasium wrapper whose reward is an STL specification's robustness.

One job: turn a specification into a reinforcement-learning reward under any of
stlopt's metrics, without the user writing a monitor. The wrapper records the
channels the specification reads (observation entries or ``info`` keys) at the reset
and after every step, and pays:

- ``mode="terminal"``: 0 on every step but the last; at the end of the episode
  (terminated or truncated) the episode's robustness at its first sample, as
  `stlopt.robustness` computes it offline on the recorded trace.
- ``mode="step"``: a dense, potential-based reward ``r_t = rho_t - rho_{t-1}`` where
  ``rho_t`` is the robustness of the trace recorded up to step t. Its sum over an
  episode telescopes to the terminal robustness minus ``rho_0``, the value at the reset
  (which no action changes), so an episode's return ranks episodes as the terminal
  reward does while each step says how much it improved the specification's margin
  (potential-based shaping in the sense of Ng, Harada and Russell 1999, with the
  recorded history as the state and no discount).

The prefix choice. The value at the first sample reads ``H`` samples beyond it (the
formula's horizon), which a prefix of t + 1 samples does not have. **The prefix is
padded to the horizon by holding its last sample**: ``rho_t`` is the robustness if
the system stayed where it is now. Why this one: it is finite for every metric and
future-time formula at every step (the clipped signal of ``at="all"`` gives the empty
window's identity instead: -inf for ``F``, +inf for ``G``, which is no reward; a
past-time operator at the top, read at the first sample, sees no past and is such an
identity for the whole episode: its steps pay 0, its terminal value is infinite); it is the
convention of the Gymnasium environment adapter (`stlopt.envs.gym`), whose terminated
episodes hold their last observation, so a wrapper and an adapter score the same
episode alike; and once the horizon is recorded the padding is gone, so ``rho_t`` is
exactly the terminal value and the sum telescopes exactly. Beyond the horizon nothing
changes the value at the first sample (for every metric whose windows read only the
horizon: all built-ins but ``time``), so those steps pay 0 without evaluating. Time
robustness reads a predicate's run to the trace end, so under ``time`` every step
evaluates the whole prefix (O(t) per step). An episode that ends before the horizon is
scored on its trace padded the same way, in both modes.

The step mode runs on stlopt's online `Monitor` (``stlopt.monitor``), fed each sample
once it is final: ``rho_t`` is the monitor's `held` value of the first sample (the
padding above) until the horizon has arrived, then that sample's value, so a step
costs one bounded-window evaluation (space robustness streams). Time robustness,
which the monitor cannot take, evaluates the prefix instead.

The robustness goes into ``info["stl_robustness"]`` (in step mode at every step and at
the reset; in terminal mode at the last step). ``keep_reward=True`` adds the wrapped
environment's own reward to every step. ``bounds`` (channel -> (lo, hi), for AGM)
default to the observation space's finite bounds of the observation channels. ``dt``
defaults as the adapter's does: ``unwrapped.dt``, else ``1 / metadata["render_fps"]``,
else 1.0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, SupportsFloat

import numpy as np

from .envs.gym import INFO, default_dt, gymnasium_module, parse_channels
from .errors import Error, did_you_mean
from .semantics import METRICS
from .semantics.evaluator import _check_intervals, evaluate, horizon_samples
from .stl import Formula, nnf, parse
from .stl.transforms import channels as formula_channels
from .trace import Trace

gymnasium = gymnasium_module("stlopt.gym_reward (STLReward)")

__all__ = ["STLReward", "STLRewardError", "UnmappedChannelError", "ObservationError", "MODES"]

MODES = ("terminal", "step")


class STLRewardError(Error, ValueError):
    """A wrapper that cannot be built or used as asked (mode, dt, order of calls)."""


class UnmappedChannelError(STLRewardError):
    """A channel the specification reads that ``channels`` does not map, or a mapping
    that names no observation entry."""


class ObservationError(STLRewardError):
    """A recorded value that is not a finite number (NaN, inf, a missing info key)."""


class STLReward(gymnasium.Wrapper):
    """The robustness of ``spec`` as the reward of ``env`` (see the module docstring).

    ``channels`` maps each channel the specification reads to an observation index
    (into the flattened observation) or ``"info:KEY"``; metric parameters are keywords
    (``k=10``)::

        env = STLReward(gymnasium.make("MountainCarContinuous-v0"),
                        "F[0, 10] x >= 0.45 & G[0, 10] abs(v) < 0.06",
                        channels={"x": 0, "v": 1}, metric="smooth", mode="step")
    """

    def __init__(self, env: Any, spec: str | Formula, channels: Mapping[str, int | str],
                 metric: str = "space", mode: str = "terminal", dt: float | None = None, *,
                 keep_reward: bool = False,
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 **metric_params: Any) -> None:
        super().__init__(env)
        set_up(self, env.observation_space, spec, channels, metric, mode,
               default_dt(env) if dt is None else dt, keep_reward, bounds, metric_params)
        self._index = [(n, s) for n, s in self.sources.items() if isinstance(s, int)]
        self._idx = np.array([s for _, s in self._index], dtype=int)
        self._buf: dict[str, np.ndarray] = {}
        self._n = 0  # samples recorded in this episode (0: no reset yet)
        self._rho: float | None = None  # the last prefix value (step mode)
        self._monitor: Any = None  # the step mode's online monitor (None: time robustness)
        self._first: float | None = None  # sample 0's value, once the monitor knows it
        self._fed = 0  # samples given to the monitor
        self._late: list[str] = []  # channels of sample 0 waiting for step 1's info

    # ------------------------------------------------------------ recording
    def _record(self, obs: Any, info: Mapping[str, Any], step: int) -> None:
        values: dict[str, float] = {}
        if self._index:  # (a Dict or other observation space holds only info channels)
            flat = np.asarray(obs, dtype=float).reshape(-1)
            values = dict(zip((n for n, _ in self._index), flat[self._idx].tolist(),
                              strict=True))
        late: list[str] = []  # info keys absent at the reset: filled from step 1
        for name, key in self._info:
            if key not in info:
                if step == 0:  # many environments fill info only in step
                    late.append(name)
                    values[name] = 0.0
                    continue
                present = ", ".join(map(repr, info)) or "none"
                raise ObservationError(f"channel {name!r}: info key {key!r} is missing from the "
                                       f"info of step {step} (its keys: {present})")
            raw = info[key]
            try:
                v = None if isinstance(raw, str | bytes) else np.asarray(raw, dtype=float)
            except (TypeError, ValueError):
                v = None
            if v is None or v.size != 1:
                raise ObservationError(f"channel {name!r}: info[{key!r}] at step {step} is "
                                       f"{raw!r}, not one number")
            values[name] = float(v.reshape(()))
        for name, v in values.items():
            if not math.isfinite(v):
                src = self.sources[name]
                where = f"observation[{src}]" if isinstance(src, int) else f"info[{src[5:]!r}]"
                raise ObservationError(f"channel {name!r} ({where}) is {v} at step {step}: "
                                       "the robustness of a trace needs finite values")
        n = self._n
        if n == 0:
            cap = max(min(self.horizon + 1, 4096), 64)  # doubles as the episode goes on
            self._buf = {c: np.empty(cap) for c in self.sources}
        elif n == next(iter(self._buf.values())).shape[0]:
            self._buf = {c: np.concatenate([b, np.empty(b.shape[0])])
                         for c, b in self._buf.items()}
        for name, v in values.items():
            self._buf[name][n] = v
        if n == 1:
            for name in self._late:
                self._buf[name][0] = self._buf[name][1]
        self._late = late if n == 0 else []
        self._n = n + 1

    @property
    def trace(self) -> Trace:
        """The samples recorded in this episode (reset and one per step), unpadded."""
        if self._n == 0:
            raise STLRewardError("no episode recorded yet: call reset() first")
        return Trace({c: b[:self._n].copy() for c, b in self._buf.items()}, dt=self.dt,
                     bounds=self.bounds)

    def _value(self, n: int) -> float:
        """Robustness at the first sample of the first ``n`` recorded samples, padded to
        the horizon by holding the last one (`padded_value`)."""
        return float(padded_value(self, {c: b[:n] for c, b in self._buf.items()}))

    def _prefix_value(self) -> float:
        """``rho_t`` of the step mode: the monitor's held value of sample 0, then its
        value (time robustness: the padded prefix, evaluated whole)."""
        if self._monitor is None:
            return self._value(self._n)
        if self._first is None:
            lo, hi = self._fed, self._n
            out = self._monitor.update_many(
                t=np.arange(lo, hi) * self.dt, **{c: b[lo:hi] for c, b in self._buf.items()})
            self._fed = hi
            if out:
                self._first = out[0].value
        if self._first is not None:
            return self._first
        held = self._monitor.held()
        assert held is not None
        return held.value

    def _start_monitor(self) -> None:
        from .monitor import Monitor

        self._monitor = None
        self._first, self._fed = None, 0
        if self.mode == "step" and self._local:
            self._monitor = Monitor(self.formula, self.metric, dt=self.dt, bounds=self.bounds,
                                    **self.metric_params)

    # ------------------------------------------------------------ the Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._n, self._rho, self._late = 0, None, []
        self._record(obs, info, 0)
        self._start_monitor()
        if self.mode == "step" and not self._late:
            self._rho = self._prefix_value()
            info = {**info, "stl_robustness": self._rho}
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._n == 0:
            raise STLRewardError("step() before reset(): call reset() to start an episode")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._record(obs, info, self._n)
        own = float(reward) if self.keep_reward else 0.0
        if self.mode == "terminal":
            if terminated or truncated:
                rho = self._value(self._n)
                info = {**info, "stl_robustness": rho}
                return obs, rho + own, terminated, truncated, info
            return obs, own, terminated, truncated, info
        if self._rho is None:  # sample 0 waited for this step's info
            self._rho = self._value(1)
        rho = self._prefix_value()
        # equal values (an infinite one too: a top-level past operator at sample 0) pay 0
        shaped, self._rho = (0.0 if rho == self._rho else rho - self._rho), rho
        info = {**info, "stl_robustness": rho}
        return obs, shaped + own, terminated, truncated, info


def set_up(reward: Any, space: Any, spec: object, channels: Mapping[str, int | str],
           metric: str, mode: str, dt: object, keep_reward: bool,
           bounds: Mapping[str, tuple[float, float]] | None,
           metric_params: Mapping[str, Any]) -> None:
    """What `STLReward` and the vector environments' wrapper check and derive alike, set
    on ``reward`` (``space``: one copy's observation space): the formula, metric and
    mode, each channel's source, dt and the horizon, the bounds, and what the metric
    needs of the formula (AGM: bounds) before any episode (`padded_value` reads these)."""
    reward.formula = checked_spec(spec, mode, metric)
    reward.metric, reward.mode, reward.keep_reward = metric, mode, bool(keep_reward)
    reward.metric_params = dict(metric_params)
    reward._sem = METRICS[metric].build(**metric_params)
    reward.sources = channel_sources(reward.formula, space, channels)
    reward.dt = checked_seconds(dt)
    _check_intervals(reward.formula, reward.dt)
    reward.horizon = horizon_samples(reward.formula, reward.dt)  # H: the value reads 0 .. H
    reward.bounds = space_bounds(reward.sources, space, bounds)
    reward._local = METRICS[metric].window_local
    reward._min_max = METRICS[metric].min_max
    reward._info = [(n, s[len(INFO):]) for n, s in reward.sources.items()
                    if isinstance(s, str)]
    probe = Trace({c: np.zeros(1) for c in reward.sources}, dt=reward.dt, bounds=reward.bounds)
    reward._sem.check(reward.formula, probe)
    reward._sem.prepare(nnf(reward.formula) if reward._sem.needs_nnf else reward.formula, probe)


def channel_sources(formula: Formula, space: Any, channels: Mapping[str, int | str]
                    ) -> dict[str, int | str]:
    """Each channel's source (an index into the flattened observation of ``space``, or
    ``"info:KEY"``), checked: every channel the formula reads is mapped, to an entry
    that exists. Shared by `STLReward` and the vector environments' wrapper."""
    box = isinstance(space, gymnasium.spaces.Box)
    n_obs = int(np.prod(space.shape)) if box else None
    try:
        sources = parse_channels(channels, n_obs if box else None)
    except ValueError as exc:
        raise UnmappedChannelError(str(exc)) from None
    if not box and any(isinstance(s, int) for s in sources.values()):
        raise UnmappedChannelError(f"channels index the observation, but the observation "
                                   f"space is {space}, not a Box; use \"info:KEY\"")
    missing = sorted(formula_channels(formula) - set(sources))
    if missing:
        hint = did_you_mean(missing[0], sources)
        raise UnmappedChannelError(f"the specification reads channel(s) "
                                   f"{', '.join(missing)}, which channels does not map"
                                   f"{hint}; mapped: {', '.join(sources)}")
    return sources


def space_bounds(sources: Mapping[str, int | str], space: Any,
                 given: Mapping[str, tuple[float, float]] | None
                 ) -> dict[str, tuple[float, float]]:
    """The channel bounds (AGM): those given, else the observation space's finite
    bounds of each observation channel."""
    out = {str(k): v for k, v in (given or {}).items()}
    unknown = sorted(set(out) - set(sources))
    if unknown:
        raise UnmappedChannelError(f"bounds given for channel(s) {', '.join(unknown)}, "
                                   f"which channels does not map"
                                   f"{did_you_mean(unknown[0], sources)}")
    if isinstance(space, gymnasium.spaces.Box):
        low = np.asarray(space.low, dtype=float).reshape(-1)
        high = np.asarray(space.high, dtype=float).reshape(-1)
        for name, src in sources.items():
            if name not in out and isinstance(src, int):
                lo, hi = low[src], high[src]
                if math.isfinite(lo) and math.isfinite(hi) and lo < hi:
                    out[name] = (float(lo), float(hi))
    return out


def padded_value(reward: Any, chans: Mapping[str, np.ndarray]) -> np.ndarray:
    """Robustness at the first sample of ``chans`` (``... x n``: a batch of prefixes of
    one length), each padded to the horizon by holding its last sample, under
    ``reward``'s formula, metric, ``dt`` and bounds. Under space robustness the padding
    stops where the held tail can no longer change the value (`monitor.held_formula`),
    so the cost is the prefix's, not the horizon's; other metrics count every held
    sample and are refused past `monitor.HELD_LIMIT` samples."""
    from .monitor import HELD_LIMIT, held_formula

    n = next(iter(chans.values())).shape[-1]
    formula, horizon = reward.formula, reward.horizon
    if reward._min_max:
        formula = held_formula(formula, n - 1, reward.dt)
        horizon = horizon_samples(formula, reward.dt)
    if horizon + 1 > HELD_LIMIT:
        raise STLRewardError(
            f"the episode's value pads its {n} samples to the horizon, {reward.horizon} "
            f"samples, more than {HELD_LIMIT}: under {reward.metric!r} every held sample "
            "counts; shorten the formula's intervals or use space robustness")
    pad = horizon + 1 - n
    if pad > 0:
        chans = {c: np.concatenate([v, np.repeat(v[..., -1:], pad, axis=-1)], axis=-1)
                 for c, v in chans.items()}
    tr = Trace(dict(chans), dt=reward.dt, bounds=reward.bounds)
    return np.asarray(evaluate(formula, tr, reward._sem, metric_name=reward.metric))


def checked_spec(spec: object, mode: object, metric: object) -> Formula:
    """The formula of ``spec``, with ``mode`` one of `MODES` and ``metric`` a metric's
    name: the reward wrappers' first checks."""
    formula = parse(spec) if isinstance(spec, str) else spec
    if not isinstance(formula, Formula):
        raise STLRewardError(f"spec must be specification text or a stlopt.Formula, got "
                             f"{type(spec).__name__}")
    if mode not in MODES:
        raise STLRewardError(f"mode must be one of {', '.join(MODES)}, got {mode!r}"
                             f"{did_you_mean(str(mode), MODES)}")
    if metric not in METRICS:
        METRICS[metric]  # raises, naming the metrics and the closest
    return formula


def checked_seconds(dt: object) -> float:
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
            or dt <= 0:
        raise STLRewardError(f"dt must be a finite number of seconds > 0, got {dt!r}")
    return float(dt)
