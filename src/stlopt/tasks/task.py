"""`Task`: a specification, its parameter space, environments and channel bounds.

Loaded from TOML (`load_task`), every key checked: a broken task file is a
`TaskError` that names the file, the key and what was expected, and an unknown key
gets a "did you mean". The task owns the map between an optimiser's unit box and the
physical parameters, and builds the environments it names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..checked_toml import TomlReader, read_text
from ..envs import ENVIRONMENTS
from ..errors import Error, SpecError, did_you_mean
from ..stl import Formula, parse
from ..stl.transforms import channels as formula_channels

__all__ = ["Task", "TaskError", "load_task", "paper_task", "ENVIRONMENTS"]

_TOP_KEYS = ("task", "parameter", "channels", "environments", "metrics")
_TASK_KEYS = ("name", "description", "environment", "spec")
_PARAM_KEYS = ("name", "lower", "upper", "nominal")


class TaskError(Error, ValueError):
    """A task file that cannot be used: names the file, the key and what was expected."""


@dataclass(frozen=True)
class Task:
    name: str
    spec: str
    formula: Formula
    param_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    nominal: np.ndarray
    environment: str = "planar"
    env_settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    channel_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    metric_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    description: str = ""
    source: str = "<task>"
    text: str | None = None  # the task file's text: part of every run's identity

    @property
    def dim(self) -> int:
        return len(self.param_names)

    def from_unit(self, u: Any) -> np.ndarray:
        """Unit-box points (``... x P``) to physical parameters."""
        return self.lower + np.asarray(u, dtype=float) * (self.upper - self.lower)

    def to_unit(self, params: Any) -> np.ndarray:
        return (np.asarray(params, dtype=float) - self.lower) / (self.upper - self.lower)

    def params_from(self, values: Mapping[str, float]) -> np.ndarray:
        """A parameter vector: the nominal with the named entries replaced (checked)."""
        out = self.nominal.copy()
        for key, value in values.items():
            if key not in self.param_names:
                hint = did_you_mean(key, self.param_names)
                raise TaskError(f"{self.source}: unknown parameter {key!r}{hint}"
                                f"; parameters: {', '.join(self.param_names)}")
            i = self.param_names.index(key)
            v = float(value)
            if not self.lower[i] <= v <= self.upper[i]:
                raise TaskError(f"{self.source}: parameter {key} = {v:g} is outside its bounds "
                                f"[{self.lower[i]:g}, {self.upper[i]:g}]")
            out[i] = v
        return out

    def make_env(self, name: str | None = None) -> Any:
        """The environment ``name`` (default: the task's) with the task's settings."""
        name = name or self.environment
        info = self.env_info(name)
        try:
            return info.make(self.env_settings.get(name, {}), bounds=self.channel_bounds)
        except Error as exc:
            if isinstance(exc, TaskError) or type(exc).__name__ == "MissingExtraError":
                raise
            raise TaskError(f"{self.source}: environments.{name}: {exc}") from None

    def env_info(self, name: str | None = None) -> Any:
        """The registry entry of environment ``name`` (default: the task's), checked
        against the task: it must take the task's parameters and produce its channels."""
        name = name or self.environment
        if name not in ENVIRONMENTS:
            raise TaskError(f"unknown environment {name!r}{did_you_mean(name, ENVIRONMENTS)}; "
                            f"environments: {', '.join(ENVIRONMENTS)}")
        info = ENVIRONMENTS[name]
        problem = _mismatch(info, self.formula, self.dim)
        if problem:
            raise TaskError(f"{self.source}: {problem}")
        return info


def _mismatch(info: Any, formula: Formula, dim: int) -> str | None:
    """Why a task of ``dim`` parameters and this formula cannot run on ``info``."""
    if info.n_params is not None and dim != info.n_params:
        return (f"environment {info.name!r} takes {info.n_params} parameters, the task "
                f"declares {dim}")
    missing = sorted(formula_channels(formula) - set(info.channels))
    if missing:
        return (f"the specification reads channel(s) {', '.join(missing)}, which environment "
                f"{info.name!r} does not produce ({', '.join(info.channels)})")
    return None


def load_task(path: str | Path) -> Task:
    """Read and check a task file (see ``src/stlopt/tasks/paper.toml`` for the format)."""
    text = read_text(path, TaskError, "task file")
    return task_from_toml(text, source=str(path))


def task_from_toml(text: str, *, source: str = "<task>") -> Task:
    r = TomlReader(source, TaskError)
    data = r.load(text)
    r.keys(data, _TOP_KEYS, "")
    head = r.table(data, "task")
    if not head:
        raise r.fail("task", "missing table [task] (name, spec, environment)")
    r.keys(head, _TASK_KEYS, "task")
    name = r.string(head, "name", "task")
    spec = r.string(head, "spec", "task")
    env = r.string(head, "environment", "task", default="planar")
    if env not in ENVIRONMENTS:
        hint = did_you_mean(env, ENVIRONMENTS)
        raise r.fail("task.environment", f"unknown environment {env!r}{hint}; expected one of "
                                         f"{', '.join(ENVIRONMENTS)}")
    try:
        formula = parse(spec, source=f"{source}: task.spec")
    except SpecError as exc:
        raise TaskError(str(exc)) from None

    params = data.get("parameter")
    if not isinstance(params, list) or not params:
        raise r.fail("parameter", "expected one or more [[parameter]] tables "
                                  "(name, lower, upper, nominal)")
    names, lower, upper, nominal = [], [], [], []
    for i, p in enumerate(params):
        where = f"parameter[{i}]"
        if not isinstance(p, Mapping):
            raise r.fail(where, "expected a table")
        r.keys(p, _PARAM_KEYS, where)
        n = r.string(p, "name", where)
        if n in names:
            raise r.fail(f"{where}.name", f"duplicate parameter name {n!r}")
        lo, hi = r.number(p, "lower", where), r.number(p, "upper", where)
        if not lo < hi:
            raise r.fail(where, f"lower ({lo:g}) must be below upper ({hi:g})")
        nom = r.number(p, "nominal", where)
        if not lo <= nom <= hi:
            raise r.fail(f"{where}.nominal", f"{nom:g} is outside [{lo:g}, {hi:g}]")
        names.append(n)
        lower.append(lo)
        upper.append(hi)
        nominal.append(nom)

    bounds = {}
    for ch, rng in r.table(data, "channels").items():
        if (not isinstance(rng, list) or len(rng) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in rng)):
            raise r.fail(f"channels.{ch}", f"expected [lo, hi] of finite numbers, got {rng!r}")
        if not rng[0] < rng[1]:
            raise r.fail(f"channels.{ch}", f"expected lo < hi, got {rng!r}")
        bounds[ch] = (float(rng[0]), float(rng[1]))

    envs = r.table(data, "environments")
    r.keys(envs, tuple(ENVIRONMENTS), "environments")
    settings = {k: dict(r.table(envs, k, "environments.")) for k in envs}
    for k, table in settings.items():
        try:
            ENVIRONMENTS[k].resolve_settings(table)
        except Error as exc:
            raise r.fail(f"environments.{k}", str(exc)) from None

    from ..semantics.registry import METRICS

    metric_params: dict[str, dict[str, Any]] = {}
    for m, table in r.table(data, "metrics").items():
        if m not in METRICS:
            raise r.fail(f"metrics.{m}", f"unknown metric{did_you_mean(m, METRICS)}; metrics: "
                                         f"{', '.join(METRICS)}")
        if not isinstance(table, Mapping):
            raise r.fail(f"metrics.{m}", "expected a table of parameters")
        try:
            METRICS[m].resolve_params(table)
        except Error as exc:
            raise r.fail(f"metrics.{m}", str(exc)) from None
        metric_params[m] = dict(table)

    problem = _mismatch(ENVIRONMENTS[env], formula, len(names))
    if problem:
        raise r.fail("task.spec" if "channel" in problem else "parameter", problem)
    return Task(name=name, spec=spec, formula=formula, param_names=tuple(names),
                lower=np.array(lower), upper=np.array(upper), nominal=np.array(nominal),
                environment=env, env_settings=settings, channel_bounds=bounds,
                metric_params=metric_params, description=r.string(head, "description", "task",
                                                                   default=""),
                source=source, text=text)


def paper_task() -> Task:
    """The seed paper's task, shipped with the package."""
    ref = resources.files("stlopt.tasks").joinpath("paper.toml")
    return task_from_toml(ref.read_text(), source="paper.toml")
