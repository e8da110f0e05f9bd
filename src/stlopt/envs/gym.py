"""Every Gymnasium environment as an stlopt environment: policy parameters in, a trace out.

One job: run a Gymnasium id for one episode under a parameterised policy (open-loop
piecewise-constant actions, or linear state feedback) and record chosen observation
entries or ``info`` keys as trace channels, so that any Gymnasium task can be written
in STL and optimised like the paper's (the task's parameters are the policy's, in the
task's order: the identity parameterisation).

Settings (``[environments.gymnasium]`` in a task file), all checked when the task
loads, against the environment itself (it is made once to read its spaces):

- ``id``: the Gymnasium id (``"MountainCarContinuous-v0"``); ``"package:Id-v0"``
  imports ``package`` first (ids of other packages register on import).
- ``policy``: ``"open-loop"`` holds action ``u_k`` over the k-th of ``knots`` equal
  time pieces of the episode (parameters ``u1..uK`` for a 1-D action, ``u1_1, u1_2, ..
  uK_A`` knot by knot for an A-D one); ``"linear"`` applies ``a = clip(K obs + b)`` on
  the flattened observation (parameters ``k{i}_{j}`` row by row, then ``b1..bA``).
- ``knots``: the open-loop policy's pieces (ignored by ``"linear"``).
- ``steps``: the episode length in steps (default: the id's ``max_episode_steps``). The
  trace has ``steps + 1`` samples, the reset observation and one per step. **An episode
  that ends early** (terminated, or truncated by a shorter time limit) **holds its last
  sample** to the end, so every trace of a task has one length and a goal reached stays
  reached (the car stays at the flag), which is what a specification over the whole
  episode means for a terminated episode.
- ``dt``: seconds per step. Default: the environment's own ``unwrapped.dt`` when it has
  one (MuJoCo and Pendulum do: their simulation time per step), else
  ``1 / metadata["render_fps"]`` (classic control's display rate, e.g. 1/30 s for
  MountainCar, which has no physical time step), else 1.0.
- ``channels``: trace channel name -> observation index (an integer into the flattened
  observation) or ``"info:KEY"``; default ``obs0 .. obsN-1``, one per entry. An info
  key missing from the reset's ``info`` takes the first step's value at sample 0 (many
  environments fill ``info`` only in ``step``); missing from a step's, it is an error.
- ``kwargs``: a table passed to ``gymnasium.make``; ``reset_options``: a table passed to
  every ``env.reset(options=...)`` (classic control's ``low`` / ``high`` pin the start
  state: a deterministic task whatever the seed).

``run(params, seed)`` resets with ``seed`` (0 when None, so that a run is reproducible;
a study passes each evaluation's execution-noise seed). Actions are clipped to the
action space, which must be a Box; so must the observation space. Channels bounded in
the observation space take those bounds unless the task's ``[channels]`` gives them.
``run_batch`` runs the episodes one by one.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from ..errors import Error, did_you_mean
from ..options import Param
from ..trace import Trace, hold_last, stack_traces
from .registry import MAX_SAMPLES

if TYPE_CHECKING:
    import gymnasium
    from numpy.typing import ArrayLike

__all__ = ["GymEnv", "GymEpisodeError", "SETTINGS", "check_settings", "channels_for",
           "param_names_for", "parse_channels", "default_dt", "read_sample", "gymnasium_module",
           "POLICIES"]

POLICIES = ("open-loop", "linear")
INFO = "info:"
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class GymEpisodeError(Error, RuntimeError):
    """An episode that cannot be recorded: a missing info key, a non-scalar value."""


def gymnasium_module(what: str = "environment 'gymnasium'") -> ModuleType:
    """``gymnasium``, imported now, or an error naming the extra that installs it."""
    try:
        import gymnasium
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] != "gymnasium":
            raise
        from ..extras import MissingExtraError

        raise MissingExtraError(f"{what} needs gymnasium, which is not installed: "
                                "pip install 'stlopt[gym]'") from None
    return gymnasium


# ---------------------------------------------------------------- settings
def _text(v: object) -> str:
    if not isinstance(v, str) or not v:
        raise TypeError(v)
    return v


def _table(v: object) -> dict[str, object] | None:
    if v is None:
        return None
    if not isinstance(v, Mapping) or not all(isinstance(k, str) for k in v):
        raise TypeError(v)
    return dict(v)


def _count(v: object) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not float(v).is_integer():
        raise TypeError(v)
    return int(v)


def _seconds(v: object) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise TypeError(v)
    return float(v)


SETTINGS: tuple[Param, ...] = (
    Param("id", None, lambda v: True, "a Gymnasium id such as 'MountainCarContinuous-v0'",
          "the Gymnasium environment id", _text),
    Param("policy", "open-loop", lambda v: v in POLICIES, "one of " + ", ".join(POLICIES),
          "open-loop: piecewise-constant actions; linear: a = clip(K obs + b)", str),
    Param("knots", 4, lambda v: 1 <= v <= MAX_SAMPLES, "an integer >= 1",
          "open-loop pieces of equal time", _count),
    Param("steps", None, lambda v: v is None or 1 <= v <= MAX_SAMPLES,
          f"an integer from 1 to {MAX_SAMPLES}",
          "episode length in steps (default: the id's max_episode_steps)", _count),
    Param("dt", None, lambda v: v is None or (math.isfinite(v) and v > 0),
          "a finite number of seconds > 0",
          "seconds per step (default: unwrapped.dt, else 1 / render_fps, else 1)", _seconds),
    Param("channels", None, lambda v: True,
          'a table of channel name = observation index or "info:KEY"',
          "trace channels (default obs0 .. obsN-1)", _table),
    Param("kwargs", None, lambda v: True, "a table of keyword arguments",
          "passed to gymnasium.make", _table),
    Param("reset_options", None, lambda v: True, "a table of reset options",
          "passed to env.reset(options=...)", _table),
)


def parse_channels(table: Mapping[str, object], n_obs: int | None, where: str = "channels"
                   ) -> dict[str, int | str]:
    """``name -> index | "info:KEY"`` checked: names are channel names, indices lie in
    ``0 .. n_obs - 1`` (``n_obs`` None: not checked), info keys are not empty. Raises
    ValueError naming the entry."""
    if not isinstance(table, Mapping) or not table:
        raise ValueError(f"{where}: expected a non-empty table of channel name = observation "
                         f'index or "info:KEY", got {table!r}')
    out: dict[str, int | str] = {}
    for name, src in table.items():
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise ValueError(f"{where}: {name!r} is not a channel name (letters, digits, _)")
        at = f"{where}.{name}"
        if isinstance(src, str):
            if not src.startswith(INFO) or not src[len(INFO):]:
                raise ValueError(f'{at} = {src!r}: expected an observation index or "info:KEY"')
            out[name] = src
        elif isinstance(src, int | np.integer) and not isinstance(src, bool):
            if src < 0 or (n_obs is not None and src >= n_obs):
                span = f"0..{n_obs - 1}" if n_obs else "none"
                raise ValueError(f"{at} = {src}: observation index out of range (the "
                                 f"observations have {n_obs} entries, indices {span})")
            out[name] = int(src)
        else:
            raise ValueError(f'{at} = {src!r}: expected an observation index or "info:KEY"')
    return out


def default_dt(env: gymnasium.Env) -> float:
    """Seconds per step: ``unwrapped.dt``, else ``1 / metadata["render_fps"]``, else 1."""
    return step_seconds(getattr(env.unwrapped, "dt", None), getattr(env, "metadata", None))


def step_seconds(dt: object, metadata: Mapping[str, object] | None) -> float:
    """``dt`` if it is a number of seconds > 0, else ``1 / metadata["render_fps"]``,
    else 1 (an environment's own step, as Gymnasium environments state it)."""
    if isinstance(dt, int | float) and not isinstance(dt, bool) and math.isfinite(dt) \
            and dt > 0:
        return float(dt)
    fps = (metadata or {}).get("render_fps")
    if isinstance(fps, int | float) and not isinstance(fps, bool) and math.isfinite(fps) \
            and fps > 0:
        return 1.0 / float(fps)
    return 1.0


@dataclass(frozen=True)
class _Probe:
    """What the settings' checks need of an environment: made once per (id, kwargs)."""

    n_obs: int
    n_act: int
    act_shape: tuple[int, ...]
    obs_low: np.ndarray
    obs_high: np.ndarray
    dt: float
    max_episode_steps: int | None


_PROBES: dict[tuple[str, str, str], _Probe] = {}
_RENDER_MODES = (None, "rgb_array")  # what runs without a display


def _resolve_id(gym: ModuleType, env_id: str) -> None:
    """``env_id`` registered (importing ``package:`` first), or ValueError naming it."""
    import importlib

    module, _, name = env_id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ValueError(f"id {env_id!r}: cannot import module {module!r} ({exc}); an id "
                             "'package:Id-v0' imports package first") from None
    if name in gym.registry:
        return
    raise ValueError(f"id {name!r} is not a registered Gymnasium environment"
                     f"{did_you_mean(name, gym.registry)} ({len(gym.registry)} ids are "
                     "registered; ids of other packages register when the package is "
                     "imported: write 'package:Id-v0')")


def _probe(settings: Mapping[str, object]) -> _Probe:
    gym = gymnasium_module()
    env_id, kwargs = settings["id"], settings["kwargs"] or {}
    options = settings.get("reset_options")
    key = (env_id, repr(sorted(kwargs.items())), repr(options))
    if key in _PROBES:
        return _PROBES[key]
    _resolve_id(gym, env_id)
    try:
        env = gym.make(env_id, **kwargs)
    except Exception as exc:  # the environment's own constructor: any error it raises
        shown = f", **{kwargs!r}" if kwargs else ""
        raise ValueError(f"gymnasium.make({env_id!r}{shown}) failed: {type(exc).__name__}: "
                         f"{exc}" + (" (check kwargs)" if kwargs else "")) from None
    try:
        obs, act = env.observation_space, env.action_space
        if not isinstance(act, gym.spaces.Box):
            raise ValueError(f"{env_id}'s action space is {act}: the policies need a Box "
                             "(continuous) action space")
        if not isinstance(obs, gym.spaces.Box):
            raise ValueError(f"{env_id}'s observation space is {obs}: channels index a Box "
                             "observation")
        try:  # the options every episode resets with: refused here, not mid-study
            env.reset(seed=0, options=dict(options) if options else None)
        except Exception as exc:  # the environment's own check: any error it raises
            raise ValueError(f"reset_options = {options!r}: {env_id}'s reset refused them: "
                             f"{type(exc).__name__}: {exc}") from None
        spec = env.spec
        probe = _Probe(int(np.prod(obs.shape)), int(np.prod(act.shape)), tuple(act.shape),
                       np.asarray(obs.low, dtype=float).reshape(-1),
                       np.asarray(obs.high, dtype=float).reshape(-1), default_dt(env),
                       getattr(spec, "max_episode_steps", None))
    finally:
        env.close()
    _PROBES[key] = probe
    return probe


def check_settings(s: Mapping[str, object]) -> None:
    """The settings taken together, against the environment (ValueError naming the key)."""
    if s["id"] is None:
        raise ValueError("setting id is required: a Gymnasium id such as "
                         "'MountainCarContinuous-v0'")
    mode = (s["kwargs"] or {}).get("render_mode")
    if mode not in _RENDER_MODES:
        raise ValueError(f"kwargs: render_mode = {mode!r}: episodes run without a display "
                         "(a study would open a window per evaluation); leave it out, or "
                         "give 'rgb_array'")
    probe = _probe(s)
    if s["channels"] is not None:
        parse_channels(s["channels"], probe.n_obs)
    steps = _steps(s, probe)
    if s["policy"] == "open-loop" and s["knots"] > steps:
        raise ValueError(f"knots = {s['knots']} is more than steps = {steps}: each open-loop "
                         "piece needs a step")


def _steps(s: Mapping[str, object], probe: _Probe) -> int:
    if s["steps"] is not None:
        return int(s["steps"])
    if probe.max_episode_steps is None:
        raise ValueError(f"steps: {s['id']} has no max_episode_steps; set steps (the "
                         "episode length)")
    return int(probe.max_episode_steps)


def channels_for(s: Mapping[str, object]) -> tuple[str, ...]:
    """The trace channels these settings produce."""
    if s["channels"] is not None:
        return tuple(s["channels"])
    return tuple(f"obs{i}" for i in range(_probe(s).n_obs))


def param_names_for(s: Mapping[str, object]) -> tuple[str, ...]:
    """The policy's parameters, in the order `GymEnv.run` reads them."""
    probe = _probe(s)
    A = probe.n_act
    if s["policy"] == "open-loop":
        K = s["knots"]
        if A == 1:
            return tuple(f"u{k}" for k in range(1, K + 1))
        return tuple(f"u{k}_{j}" for k in range(1, K + 1) for j in range(1, A + 1))
    n = probe.n_obs
    gains = tuple(f"k{i}_{j}" for i in range(1, A + 1) for j in range(1, n + 1))
    return gains + tuple(f"b{i}" for i in range(1, A + 1))


def read_sample(obs: ArrayLike, info: Mapping[str, object], sources: Mapping[str, int | str],
                step: int) -> dict[str, float | None]:
    """One sample of every channel from an observation and its ``info``; an info key
    missing at the reset (``step`` 0) is None (the caller fills it from step 1)."""
    flat = np.asarray(obs, dtype=float).reshape(-1)
    out: dict[str, float | None] = {}
    for name, src in sources.items():
        if isinstance(src, int):
            out[name] = float(flat[src])
            continue
        key = src[len(INFO):]
        if key not in info:
            if step == 0:
                out[name] = None
                continue
            present = ", ".join(map(repr, info)) or "none"
            raise GymEpisodeError(f"channel {name!r}: info key {key!r} is missing from the "
                                  f"info of step {step} (its keys: {present})")
        value = np.asarray(info[key], dtype=float) if _numeric(info[key]) else None
        if value is None or value.size != 1:
            raise GymEpisodeError(f"channel {name!r}: info[{key!r}] at step {step} is "
                                  f"{info[key]!r}, not one number")
        out[name] = float(value.reshape(()))
    return out


def _numeric(v: object) -> bool:
    try:
        np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return False
    return not isinstance(v, str | bytes)


# ---------------------------------------------------------------- the environment
class GymEnv:
    """One Gymnasium environment run under a parameterised policy (see the module)."""

    name = "gymnasium"
    inputs = "parameters"

    def __init__(self, *, id: str, policy: str = "open-loop", knots: int = 4,
                 steps: int | None = None, dt: float | None = None,
                 channels: Mapping[str, object] | None = None,
                 kwargs: Mapping[str, object] | None = None,
                 reset_options: Mapping[str, object] | None = None,
                 bounds: Mapping[str, tuple[float, float]] | None = None) -> None:
        gym = gymnasium_module()
        settings = {"id": id, "policy": policy, "knots": knots, "steps": steps, "dt": dt,
                    "channels": channels, "kwargs": dict(kwargs or {}),
                    "reset_options": reset_options}
        try:
            check_settings(settings)
        except ValueError as exc:
            if isinstance(exc, Error):
                raise
            from .registry import EnvSettingsError

            raise EnvSettingsError(f"environment 'gymnasium': {exc}") from None
        probe = _probe(settings)
        self.id, self.policy, self.knots = id, policy, int(knots)
        self.steps = _steps(settings, probe)
        self.sources = (parse_channels(channels, probe.n_obs) if channels is not None
                        else {f"obs{i}": i for i in range(probe.n_obs)})
        self.channels = tuple(self.sources)
        self.param_names = param_names_for(settings)
        self.reset_options = dict(reset_options) if reset_options else None
        # the episode's own time limit: steps (a longer one than the id's is asked for)
        make_args = {"max_episode_steps": self.steps, **(kwargs or {})}
        self.env = gym.make(id, **make_args)
        self.dt = float(dt) if dt is not None else default_dt(self.env)
        space = self.env.action_space
        self._low = np.asarray(space.low, dtype=float).reshape(-1)
        self._high = np.asarray(space.high, dtype=float).reshape(-1)
        self._act_shape, self._act_dtype = probe.act_shape, space.dtype
        self._n_obs, self._n_act = probe.n_obs, probe.n_act
        own = dict(bounds or {})
        for name, src in self.sources.items():  # the observation space's finite bounds
            if name not in own and isinstance(src, int):
                lo, hi = probe.obs_low[src], probe.obs_high[src]
                if math.isfinite(lo) and math.isfinite(hi) and lo < hi:
                    own[name] = (float(lo), float(hi))
        self.bounds = own

    def __repr__(self) -> str:
        return (f"GymEnv({self.id!r}, policy={self.policy!r}, steps={self.steps}, "
                f"dt={self.dt:g})")

    def close(self) -> None:
        self.env.close()

    def action(self, params: np.ndarray, step: int, obs: ArrayLike) -> np.ndarray:
        """The policy's action at ``step`` (0-based) given the observation, clipped."""
        A = self._n_act
        if self.policy == "open-loop":
            k = step * self.knots // self.steps
            a = params[k * A:(k + 1) * A]
        else:
            n = self._n_obs
            gains = params[:A * n].reshape(A, n)
            a = gains @ np.asarray(obs, dtype=float).reshape(-1) + params[A * n:]
        a = np.clip(a, self._low, self._high)
        return a.astype(self._act_dtype).reshape(self._act_shape)

    def run(self, params: ArrayLike, seed: int | None = None) -> Trace:
        p = np.asarray(params, dtype=float).reshape(-1)
        if p.shape[0] != len(self.param_names):
            shown = ", ".join(self.param_names[:12]) + (", .." if len(self.param_names) > 12
                                                        else "")
            raise GymEpisodeError(f"environment 'gymnasium' ({self.id}, {self.policy}) takes "
                                  f"{len(self.param_names)} parameters ({shown}), got "
                                  f"{p.shape[0]}")
        obs, info = self.env.reset(seed=0 if seed is None else int(seed),
                                   options=self.reset_options)
        rows: list[dict[str, float | None]] = [read_sample(obs, info, self.sources, 0)]
        for i in range(self.steps):
            obs, _, terminated, truncated, info = self.env.step(self.action(p, i, obs))
            rows.append(read_sample(obs, info, self.sources, i + 1))
            if terminated or truncated:
                break
        if len(rows) > 1:  # info keys absent at the reset: the first step's values
            rows[0] = {k: rows[1][k] if v is None else v for k, v in rows[0].items()}
        elif any(v is None for v in rows[0].values()):
            missing = [k for k, v in rows[0].items() if v is None]
            raise GymEpisodeError(f"channel(s) {', '.join(missing)}: info key missing at the "
                                  "reset and the episode ended before a step")
        data = {k: np.array([r[k] for r in rows], dtype=float) for k in self.channels}
        T = self.steps + 1
        # an episode that ended early holds its last sample
        return Trace(hold_last(data, T), dt=self.dt, bounds=self.bounds)

    def run_batch(self, params: ArrayLike, seed: int | None = None) -> Trace:
        """Episodes one by one (a Gymnasium environment steps one state), stacked."""
        P = np.asarray(params, dtype=float)
        return stack_traces([self.run(p, seed=seed) for p in P.reshape(-1, P.shape[-1])])
