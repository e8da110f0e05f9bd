"""`check_env`: the contracts every environment is held to (Gymnasium's ``check_env``).

An environment is checked through a task that runs on it (its parameters, its
parameterisation, its settings): the one given, or the first packaged task that
names it. The parameter sets are the task's nominal and three seeded points of its box.

- ``settings``: the factory takes every declared setting (the task's, defaults filled
  in), each declared default meets its own requirement, and a setting the entry does
  not declare is refused (unless the entry takes open settings).
- ``channels``: the trace has exactly the channels the entry declares for these
  settings (`EnvInfo.channels_with`), each one finite sample per time step.
- ``determinism``: one parameter set and one seed give the same trace twice, bit for
  bit; with ``noisy=True`` (settings that add noise), two seeds give different traces.
- ``batch``: the entry says ``batched`` exactly when the environment has ``run_batch``,
  and ``run_batch`` of N parameter sets gives each set's ``run`` (within 1e-9 relative).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from functools import cache
from typing import Any

import numpy as np

from ..envs import ENVIRONMENTS, EnvInfo
from ..errors import Error
from ..extras import MissingExtraError
from ..trace import Trace
from ._contract import NotApplicable, Report, exceeds, fail, registered, run_suite

__all__ = ["check_env", "ENV_CHECKS", "task_for"]


@cache
def _packaged() -> tuple[Any, ...]:
    from ..tasks import packaged_task, packaged_tasks

    return tuple(packaged_task(n) for n in packaged_tasks())


def task_for(env: str) -> Any:
    """The first packaged task that runs on ``env`` (its own environment), or None."""
    return next((t for t in _packaged() if t.environment == env), None)


class _Env:
    def __init__(self, info: EnvInfo, task: Any, seed: int, noisy: bool) -> None:
        from ..tasks.task import TaskEnv

        self.info, self.name, self.task, self.seed, self.noisy = info, info.name, task, seed, noisy
        self.settings = dict(task.env_settings.get(info.name, {}))
        self._env: Any = None
        self.TaskEnv = TaskEnv
        rng = np.random.default_rng(seed)
        self.P = np.vstack([task.nominal, task.from_unit(rng.uniform(size=(3, task.dim)))])

    @property
    def env(self) -> Any:
        """The environment through the task (made on first use, so that a factory that
        refuses its declared settings fails the settings check, which runs first)."""
        if self._env is None:
            try:
                self._env = self.task.make_env(self.info.name)
            except MissingExtraError as exc:
                raise NotApplicable(str(exc)) from None
            except (Error, TypeError) as exc:
                raise fail(f"the environment cannot be made with the task's settings "
                           f"{self.settings} (declared defaults filled in): "
                           f"{type(exc).__name__}: {exc}") from None
        return self._env

    def run(self, p: np.ndarray, seed: int | None = None, env: Any = None) -> Trace:
        try:
            return (env or self.env).run(p, seed=seed)
        except Error as exc:
            raise fail(f"run() at parameters {p.round(4).tolist()} failed: {exc}") from None
        except Exception as exc:  # the plug-in's own error (kept as the cause)
            raise fail(f"run() at parameters {p.round(4).tolist()} raised "
                       f"{type(exc).__name__}: {exc}") from exc


def _same(a: Trace, b: Trace, what: str, rtol: float = 0.0) -> None:
    if set(a.channels) != set(b.channels):
        raise fail(f"{what}: channels {sorted(a.channels)} vs {sorted(b.channels)}")
    if a.dt != b.dt or float(a.t0) != float(b.t0):
        raise fail(f"{what}: dt / t0 {a.dt!r}, {a.t0!r} vs {b.dt!r}, {b.t0!r}")
    for c in a.channels:
        x, y = np.asarray(a[c], dtype=float), np.asarray(b[c], dtype=float)
        if x.shape != y.shape:
            raise fail(f"{what}: channel {c} has {x.shape} samples vs {y.shape}")
        off = exceeds(x, y, rtol)
        if off is not None:
            d, i, tol = off
            raise fail(f"{what}: channel {c} differs by {d:.3g} at sample {i} "
                       f"({float(x.ravel()[i])!r} vs {float(y.ravel()[i])!r}; tolerance "
                       f"{tol:.3g})")


def _determinism(e: _Env) -> None:
    for k, p in enumerate(e.P):
        _same(e.run(p, seed=e.seed + k), e.run(p, seed=e.seed + k),
              f"two runs of parameter set {k} with seed {e.seed + k}")
    if e.noisy:
        a, b = e.run(e.P[0], seed=e.seed), e.run(e.P[0], seed=e.seed + 1)
        if all(np.array_equal(np.asarray(a[c]), np.asarray(b[c])) for c in a.channels):
            raise fail(f"with noisy settings {e.settings}, seeds {e.seed} and {e.seed + 1} "
                       "give the same trace: the seed does not reach the noise")


def _batch(e: _Env) -> None:
    has = getattr(e.env.env, "run_batch", None) is not None
    if not e.info.batched:
        if has:  # what reads the entry would run it one episode at a time
            raise fail("the environment has run_batch, but its entry does not declare "
                       "batched=True")
        raise NotApplicable("the entry does not declare batched (and it has no run_batch)")
    if e.noisy:  # a batch draws its noise as one stream: rows differ from runs by design
        raise NotApplicable("batch = loop holds for noise-free settings (a batch draws its "
                            "noise as one stream)")
    if not has:
        raise fail("the entry declares batched, but the environment has no run_batch")
    try:
        both = e.env.run_batch(e.P, seed=e.seed)
    except Exception as exc:
        raise fail(f"run_batch of {len(e.P)} parameter sets raised {type(exc).__name__}: "
                   f"{exc}") from exc
    for k, p in enumerate(e.P):
        row = Trace.from_arrays(dt=both.dt, t0=both.t0,
                                **{c: np.asarray(v)[k] for c, v in both.channels.items()})
        _same(row, e.run(p, seed=e.seed), f"row {k} of run_batch against run", rtol=1e-9)


def _channels(e: _Env) -> None:
    declared = tuple(e.info.channels_with(e.settings))
    for k, p in enumerate(e.P[:2]):
        tr = e.run(p, seed=e.seed)
        got = set(tr.channels)
        if got != set(declared):
            raise fail(f"parameter set {k}: the trace has channels {sorted(got)}, the entry "
                       f"declares {list(declared)} (missing: {sorted(set(declared) - got)}, "
                       f"undeclared: {sorted(got - set(declared))})")
        if not (isinstance(tr.dt, float | int) and tr.dt > 0):
            raise fail(f"the trace's dt is {tr.dt!r}")
        for c in declared:
            v = np.asarray(tr[c], dtype=float)
            if v.shape != (tr.T,):
                raise fail(f"channel {c} has shape {v.shape}, not ({tr.T},) (one sample per "
                           "time step, no batch axis from run)")
            if not np.all(np.isfinite(v)):
                raise fail(f"channel {c} has non-finite samples at parameter set {k}")


def _settings(e: _Env) -> None:
    from ..options import ParameterError

    info = e.info
    for s in info.settings:
        if s.default is None:  # "derived when not given": nothing to check
            continue
        try:
            info.resolve_settings({**e.settings, s.name: s.default})
        except Error as exc:
            raise fail(f"setting {s.name!r}: its declared default {s.default!r} is refused: "
                       f"{exc}") from None
    e.env  # noqa: B018 - the factory takes the declared settings (or the check fails)
    if not info.open_settings:
        try:
            info.resolve_settings({**e.settings, "no_such_setting_": 1.0})
        except (ParameterError, Error):
            pass
        else:
            raise fail("an undeclared setting 'no_such_setting_' is accepted silently")


ENV_CHECKS = {"settings": _settings, "channels": _channels, "determinism": _determinism,
              "batch": _batch}


def check_env(env: str | EnvInfo, *, checks: Iterable[str] | None = None, task: Any = None,
              settings: Mapping[str, Any] | None = None, noisy: bool = False,
              seed: int = 0) -> Report:
    """Run the environment contracts (module docstring) on ``env``, a registered name
    or an `EnvInfo` (registered for the duration of the check if it is not), through
    ``task`` (a `Task`, a task file's path or a packaged task's name; default: the first
    packaged task that runs on it). ``settings`` replace the task's settings for this
    environment; ``noisy``: they add noise (two seeds must differ). An environment
    whose extra is not installed gets "n/a" with the reason. Returns check -> "ok" /
    "n/a: why"; raises `ContractError` (an AssertionError) saying what failed."""
    info, added = _entry(env)
    try:
        the_task = _task(info.name, task, settings)
        e = _Env(info, the_task, seed, noisy)
        try:
            e.env  # noqa: B018 - an extra that is not installed: every check n/a
        except NotApplicable as exc:
            return {c: f"n/a: {exc}" for c in (ENV_CHECKS if checks is None else checks)}
        except AssertionError:
            pass  # the settings check reports it
        return run_suite("environment", info.name, ENV_CHECKS, checks, e)
    finally:
        if added:
            ENVIRONMENTS.unregister(info.name)


def _task(name: str, task: Any, settings: Mapping[str, Any] | None) -> Any:
    from ..tasks import Task
    from ..tasks.files import task_from_ref

    if task is None:
        task = task_for(name)
        if task is None:
            raise ValueError(f"no packaged task runs on environment {name!r}: pass task=")
    elif not isinstance(task, Task):
        task = task_from_ref(str(task))
    if settings is not None:  # a copy: packaged tasks are shared
        import copy

        task = copy.copy(task)
        object.__setattr__(task, "env_settings", {**task.env_settings, name: dict(settings)})
    return task


def _entry(env: str | EnvInfo) -> tuple[EnvInfo, bool]:
    return registered(ENVIRONMENTS, EnvInfo, env, "environment")
