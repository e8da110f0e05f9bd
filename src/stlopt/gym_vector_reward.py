"""`STLVectorReward`: `STLReward` for Gymnasium's vector environments, one call a step.

An RL user with 64-1024 copies of an environment steps them as one vector environment;
wrapping each copy in `STLReward` would cost N Python calls and N evaluations a step.
This wrapper records every copy's channels into one array per channel (copies x
samples) and scores the copies that need it **together**: copies whose episodes have
the same length are one batch of the offline evaluator, so a step costs one
evaluation per distinct episode length (one, for copies that started together and
run the same time limit), not one per copy.

The rewards are `STLReward`'s, copy by copy (tests/test_gym_vector_reward.py checks
them against N wrapped copies): ``mode="terminal"`` pays each episode's robustness on
its last step; ``mode="step"`` the potential-based ``rho_t - rho_{t-1}``, ``rho_t`` the
robustness of the episode so far padded to the horizon by holding its last sample, and
nothing to evaluate once a copy's horizon is recorded (the value at the first sample is
then final, for every window-local metric). ``info["stl_robustness"]`` holds the values
(with its ``"_stl_robustness"`` mask, Gymnasium's vector-info convention).

Resets follow the environment's autoreset mode: ``NextStep`` (Gymnasium's default: the
step after an episode's end returns its new first observation, reward 0), ``SameStep``
(the end's step returns the new first observation and the last in
``info["final_obs"]``) and ``Disabled`` (``reset(options={"reset_mask": ...})``).
Channels are observation entries or ``"info:KEY"`` present at every step and reset.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .envs.gym import default_dt, gymnasium_module
from .gym_reward import (
    ObservationError,
    STLRewardError,
    padded_value,
    set_up,
)
from .stl import Formula

gymnasium = gymnasium_module("stlopt.gym_vector_reward (STLVectorReward)")

__all__ = ["STLVectorReward"]

KEY = "stl_robustness"


def _vector_dt(env: Any) -> float:
    """Seconds per step of the copies, as `STLReward` takes them (`envs.gym.default_dt`
    of a copy). Only a synchronous vector environment's copies can be asked: asking an
    asynchronous one's workers for an attribute they lack shuts them down."""
    base = getattr(env, "unwrapped", env)
    copies = getattr(base, "envs", None)
    if copies:
        return default_dt(copies[0])
    if isinstance(base, gymnasium.vector.AsyncVectorEnv):
        raise STLRewardError(
            f"give dt= (seconds per step): the copies of a {type(base).__name__} run in "
            "other processes and cannot be asked for theirs")
    return default_dt(base)  # a vectorised environment of its own (CartPoleVectorEnv)


class STLVectorReward(gymnasium.vector.VectorWrapper):
    """The robustness of ``spec`` as the reward of each copy of the vector environment
    ``env`` (see the module docstring); the arguments are `STLReward`'s::

        envs = STLVectorReward(gymnasium.make_vec("MountainCarContinuous-v0", 64),
                               "F[0, 10] x >= 0.45", channels={"x": 0}, mode="step")
    """

    def __init__(self, env: Any, spec: str | Formula, channels: Mapping[str, int | str],
                 metric: str = "space", mode: str = "terminal", dt: float | None = None, *,
                 keep_reward: bool = False,
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 **metric_params: Any) -> None:
        super().__init__(env)
        set_up(self, env.single_observation_space, spec, channels, metric, mode,
               _vector_dt(env) if dt is None else dt, keep_reward, bounds, metric_params)
        self._mode = str(getattr(env.metadata.get("autoreset_mode"), "value",
                                 env.metadata.get("autoreset_mode", "NextStep")))
        N = self.num_envs
        self._idx = [(c, s) for c, s in self.sources.items() if isinstance(s, int)]
        self._buf = {c: np.empty((N, 64)) for c in self.sources}
        self._n = np.zeros(N, dtype=np.int64)  # samples of each copy's episode
        self._rho = np.zeros(N)  # step mode: each copy's last prefix value
        self._restart = np.zeros(N, dtype=bool)  # NextStep: copies whose next obs is a reset's
        self._started = False

    # ------------------------------------------------------------ recording
    def _read(self, obs: Any, infos: Mapping[str, Any], where: str,
              which: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Each channel's value in every copy (N,), checked finite in the copies
        ``which`` (a mask; all by default): the others' entries are not read."""
        N = self.num_envs
        which = np.ones(N, dtype=bool) if which is None else which
        values: dict[str, np.ndarray] = {}
        if self._idx:  # (a Dict or other observation space holds only info channels)
            flat = np.asarray(obs, dtype=float).reshape(N, -1)
            values = {c: flat[:, s].copy() for c, s in self._idx}
        for c, key in self._info:
            mask = np.asarray(infos.get(f"_{key}", np.zeros(N, bool)), dtype=bool)
            lacking = np.flatnonzero(which & ~mask) if key in infos else np.flatnonzero(which)
            if lacking.size:
                raise ObservationError(
                    f"channel {c!r}: info key {key!r} is missing {where} in copy "
                    f"{int(lacking[0])} (STLVectorReward reads info channels at every step "
                    "and reset; map the channel to an observation entry, or wrap each "
                    "copy in STLReward, which waits for step 1)")
            try:
                raw = np.asarray(infos[key], dtype=float).reshape(N)
            except (TypeError, ValueError):
                raise ObservationError(f"channel {c!r}: info[{key!r}] {where} is "
                                       f"{infos[key]!r}, not one number per copy") from None
            values[c] = np.where(which, raw, 0.0)
        for c, v in values.items():
            bad = np.flatnonzero(which & ~np.isfinite(v))
            if bad.size:
                raise ObservationError(f"channel {c!r} is {v[bad[0]]} {where} in copy "
                                       f"{int(bad[0])}: the robustness of a trace needs "
                                       "finite values")
        return values

    def _append(self, values: Mapping[str, np.ndarray], which: np.ndarray) -> None:
        """One sample more in the episodes of the copies ``which`` (a mask)."""
        cap = next(iter(self._buf.values())).shape[1]
        if which.any() and int(self._n[which].max()) >= cap:
            self._buf = {c: np.concatenate([b, np.empty_like(b)], axis=1)
                         for c, b in self._buf.items()}
        rows = np.flatnonzero(which)
        cols = self._n[rows]
        for c, v in values.items():
            self._buf[c][rows, cols] = v[rows]
        self._n[rows] += 1

    def _values(self, which: np.ndarray) -> np.ndarray:
        """The padded prefix value of each copy in ``which`` (indices): one batched
        evaluation per distinct episode length."""
        out = np.empty(which.size)
        lengths = self._n[which]
        for n in np.unique(lengths):
            group = which[lengths == n]
            chans = {c: b[group, :n] for c, b in self._buf.items()}
            out[lengths == n] = padded_value(self, chans)
        return out

    def _final(self) -> np.ndarray:
        """Copies whose prefix value can no longer change (its horizon recorded)."""
        if not self._local:
            return np.zeros(self.num_envs, dtype=bool)
        return self._n > self.horizon + 1

    # ------------------------------------------------------------ the Gymnasium API
    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:  # (the vector env pops it from options)
            try:
                mask = np.asarray(options["reset_mask"], dtype=bool).reshape(self.num_envs)
            except ValueError:
                raise STLRewardError(f"reset_mask must be {self.num_envs} booleans, got "
                                     f"{options['reset_mask']!r}") from None
        obs, infos = self.env.reset(seed=seed, options=options)
        values = self._read(obs, infos, "at the reset", mask)
        self._n[mask] = 0
        self._restart[mask] = False
        self._append(values, mask)
        self._started = True
        if self.mode == "step":
            rows = np.flatnonzero(mask)
            self._rho[rows] = self._values(rows)
            infos = {**infos, KEY: self._rho.copy(), f"_{KEY}": mask}
        return obs, infos

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        if not self._started:
            raise STLRewardError("step() before reset(): call reset() to start the episodes")
        obs, reward, terminated, truncated, infos = self.env.step(actions)
        N = self.num_envs
        ended = np.asarray(terminated, bool) | np.asarray(truncated, bool)
        own = np.asarray(reward, dtype=float) if self.keep_reward else np.zeros(N)
        restart = self._restart.copy()  # NextStep: obs of these copies start anew
        if self._mode == "SameStep" and ended.any():  # the ended copies' last samples
            final = obs
            if self._idx:
                final = np.array(obs, dtype=float, copy=True).reshape(N, -1)
                for e in np.flatnonzero(ended):
                    final[e] = np.asarray(infos["final_obs"][e], dtype=float).reshape(-1)
            values = self._read(final, self._final_infos(infos, ended), "at the step")
        else:
            values = self._read(obs, infos, "at the step")
        self._n[restart] = 0
        self._append(values, np.ones(N, dtype=bool))
        paid = np.zeros(N)
        rho = self._rho.copy()
        if self.mode == "terminal":
            rows = np.flatnonzero(ended & ~restart)
            paid[rows] = self._values(rows)
            mask = ended & ~restart
            rho[rows] = paid[rows]
        else:
            rows = np.flatnonzero(~self._final() | restart)
            rho[rows] = self._values(rows)
            with np.errstate(invalid="ignore"):  # inf - inf: no change, no reward
                paid = np.where(restart | (rho == self._rho), 0.0, rho - self._rho)
            mask = np.ones(N, dtype=bool)
        self._rho = rho.copy()  # (the info below holds ``rho``: not the state)
        if self._mode == "SameStep" and ended.any():  # the new episodes' first samples
            fresh = self._read(obs, infos, "at the reset")
            self._n[ended] = 0
            self._append(fresh, ended)
            if self.mode == "step":
                rows = np.flatnonzero(ended)
                self._rho[rows] = self._values(rows)
        self._restart = ended if self._mode == "NextStep" else np.zeros(N, dtype=bool)
        infos = {**infos, KEY: rho, f"_{KEY}": mask}
        return obs, paid + own, terminated, truncated, infos

    def _final_infos(self, infos: Mapping[str, Any], ended: np.ndarray) -> dict[str, Any]:
        """SameStep: the infos of the ended copies' last steps in the vector layout."""
        out = dict(infos)
        final = infos.get("final_info")
        if final is None:
            return out
        for _, key in self._info:
            if key in final:
                merged = np.array(infos.get(key, np.zeros(self.num_envs)), dtype=float)
                merged[ended] = np.asarray(final[key], dtype=float)[ended]
                out[key] = merged
        return out
