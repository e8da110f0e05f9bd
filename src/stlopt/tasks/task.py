"""`Task`: a specification, its parameter space, its parameterisation and simulator.

Made in Python (``stlopt.Task(spec=..., parameters=[...], simulate=fn)``) or loaded
from TOML (`stlopt.tasks.files.load_task`); both go through one constructor that checks
everything, so a broken task file is a `TaskError` that names the file, the key and what
was expected (an unknown key gets a "did you mean"). The task owns the map between an
optimiser's unit box and the physical parameters, and binds environments to its
parameterisation (`TaskEnv`), so that every caller passes parameter vectors.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..envs import ENVIRONMENTS
from ..errors import Error, SpecError, TaskError, did_you_mean
from ..stl import Formula, parse
from ..stl import ast as _ast
from ..stl.transforms import channels as formula_channels
from ..trace import Trace
from .function_env import PYTHON_ENV, function_env_info, python_task_text
from .parameterization import (
    PARAMETERIZATIONS,
    Identity,
    Parameterization,
    ParameterizationError,
    default_parameterization,
    parameterization_from_table,
)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..envs.base import Environment
    from ..envs.registry import EnvInfo
    from ..semantics.backend import Array
    from .parameterization import EnvInputs

__all__ = ["Task", "Parameter", "TaskEnv", "TaskError", "ENVIRONMENTS"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_FORMULA_TYPES = (_ast.Predicate, _ast.Not, _ast.And, _ast.Or, _ast.Always, _ast.Eventually,
                  _ast.Until, _ast.Release)
_PARAM_KEYS = ("name", "lower", "upper", "nominal")
# a simulator function's name that says what it does, not which task it is: a task
# made from ``def simulate(p)`` is called "task", not "simulate"
_GENERIC_NAMES = frozenset({"simulate", "simulator", "sim", "run", "rollout", "episode",
                            "step", "env", "model", "f", "fn", "func", "function", "main"})


@dataclass(frozen=True)
class Parameter:
    """One searched parameter: its name, bounds and nominal value (default: the middle)."""

    name: str
    lower: float
    upper: float
    nominal: float | None = None


@dataclass(frozen=True, init=False)
class Task:
    """A specification, the parameters searched and the simulator that turns them into
    a trace. Built from a task file (`load_task`) or in Python::

        task = stlopt.Task(spec="F[2, 4] x > 1", parameters=[("gain", 0.0, 2.0)],
                           simulate=my_function, dt=0.1)

    where ``my_function(params: dict[str, float])`` returns a `Trace` or a dict of
    equal-length arrays (with a ``"t"`` entry, or the step ``dt``). Every argument is
    checked here, so a wrong task fails when it is made, not in the middle of a study.

    A stored run continues only with the simulator that made it: its code and the
    values it closes over (globals, closure cells, defaults, a partial's arguments, an
    instance's attributes) are its identity (`stlopt.study.fingerprint`). Where one of
    them cannot be read (an open file, a lock), ``version="..."``, a name changed with
    every change of the results, stands for it.
    """

    name: str
    spec: str
    formula: Formula
    param_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    nominal: np.ndarray
    environment: str
    env_settings: Mapping[str, Mapping[str, object]]
    channel_bounds: Mapping[str, tuple[float, float]]
    metric_params: Mapping[str, Mapping[str, object]]
    description: str
    source: str
    text: str | None  # the task file's text: part of every run's identity
    parameterization: Parameterization
    satisfying: Mapping[str, float] | None  # a parameter set known to satisfy the spec
    simulator: EnvInfo | None  # the EnvInfo of a Python task's own simulator (None: the registry's)

    def __init__(
        self,
        spec: str | Formula,
        parameters: Sequence[Parameter | Sequence[object] | Mapping[str, object]],
        simulate: Callable[..., object] | None = None,
        *,
        simulate_batch: Callable[..., object] | None = None,
        dt: float | None = None,
        channels: Sequence[str] | None = None,
        name: str | None = None,
        environment: str | None = None,
        parameterization: Parameterization | Mapping[str, object] | None = None,
        channel_bounds: Mapping[str, Sequence[float]] | None = None,
        env_settings: Mapping[str, Mapping[str, object]] | None = None,
        metric_params: Mapping[str, Mapping[str, object]] | None = None,
        satisfying: Mapping[str, float] | None = None,
        description: str = "",
        source: str = "<python>",
        text: str | None = None,
        version: str | None = None,
    ) -> None:
        def fail(key: str, message: str) -> TaskError:
            return TaskError(f"{source}: {key}: {message}")

        put = partial(object.__setattr__, self)
        put("source", source)
        if name is None:
            name = getattr(simulate, "__name__", None) if simulate is not None else None
            name = (name if isinstance(name, str) and _NAME.fullmatch(name)
                    and name.lower() not in _GENERIC_NAMES else "task")
        put("name", _text(name, "name", fail))
        put("description", description)
        spec_text, formula = _formula(spec, source, fail)
        put("spec", spec_text)
        put("formula", formula)
        names, lower, upper, nominal = _parameters(parameters, fail)
        put("param_names", names)
        put("lower", lower)
        put("upper", upper)
        put("nominal", nominal)
        put("channel_bounds", _channel_bounds(channel_bounds or {}, fail))

        if simulate is not None:
            if environment is not None:
                raise fail("environment", "give simulate= or environment=, not both")
            info = function_env_info(simulate, simulate_batch, dt=dt, names=names,
                                     channels=tuple(channels) if channels else
                                     tuple(sorted(formula_channels(formula))))
            environment = info.name
            if parameterization is None:
                parameterization = Identity(names)
        else:
            if (simulate_batch is not None or dt is not None or channels is not None
                    or version is not None):
                raise fail("simulate", "simulate_batch=, dt=, channels= and version= "
                                       "describe a simulate= function; give it too")
            info = None
            environment = "planar" if environment is None else environment
        put("simulator", info)
        put("environment", _text(environment, "environment", fail))
        env_info = info if info is not None else _registered_env(environment, fail)
        put("env_settings", _env_settings(env_settings or {}, environment, info, fail))
        put("parameterization", _resolve_parameterization(parameterization, env_info,
                                                          names, fail))
        put("metric_params", _metric_params(metric_params or {}, fail))
        put("text", text if text is not None else
            (python_task_text(self, simulate, simulate_batch, dt, version) if info is not None
             else None))
        if env_info is not None:
            problem = _mismatch(env_info, self)
            if problem:
                key, message = problem
                raise fail(key, message)
        if satisfying is not None:
            try:
                self.params_from(satisfying)
            except TaskError as exc:
                raise fail("satisfying", str(exc).removeprefix(f"{source}: ")) from None
            satisfying = {str(k): float(v) for k, v in satisfying.items()}
        put("satisfying", satisfying)

    def __repr__(self) -> str:
        """One line (the dataclass's repr was 3 kB: every array, the file's text)."""
        names = ", ".join(self.param_names) if self.dim <= 6 else \
            f"{', '.join(self.param_names[:5])}, ... ({self.dim})"
        spec = " ".join(self.spec.split())
        spec = spec if len(spec) <= 60 else spec[:57] + "..."
        return (f"Task({self.name!r}, spec={spec!r}, parameters=[{names}], "
                f"environment={self.environment!r})")

    @property
    def dim(self) -> int:
        return len(self.param_names)

    @property
    def environments(self) -> tuple[str, ...]:
        """The environments the task is made for: its own and those it has settings for."""
        return tuple(dict.fromkeys((self.environment, *self.env_settings)))

    def from_unit(self, u: ArrayLike) -> np.ndarray:
        """Unit-box points (``... x P``) to physical parameters."""
        return self.lower + np.asarray(u, dtype=float) * (self.upper - self.lower)

    def to_unit(self, params: ArrayLike) -> np.ndarray:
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
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise TaskError(f"{self.source}: parameter {key} = {value!r} is not a "
                                "number") from None
            if not self.lower[i] <= v <= self.upper[i]:
                raise TaskError(f"{self.source}: parameter {key} = {v:g} is outside its bounds "
                                f"[{self.lower[i]:g}, {self.upper[i]:g}]")
            out[i] = v
        return out

    def make_env(self, name: str | None = None) -> TaskEnv:
        """The environment ``name`` (default: the task's) with the task's settings,
        taking the task's parameter vectors (its parameterisation applied)."""
        name = name or self.environment
        info = self.env_info(name)
        try:
            env = info.make(self.env_settings.get(name, {}), bounds=self.channel_bounds)
        except Error as exc:
            if isinstance(exc, TaskError) or type(exc).__name__ == "MissingExtraError":
                raise
            raise TaskError(f"{self.source}: environments.{name}: {exc}") from None
        return TaskEnv(env, self, info)

    def env_info(self, name: str | None = None) -> EnvInfo:
        """The registry entry of environment ``name`` (default: the task's), checked
        against the task: it must take the task's inputs and produce its channels."""
        name = name or self.environment
        if self.simulator is not None and name == self.simulator.name:
            return self.simulator
        if name.startswith(PYTHON_ENV) and name not in ENVIRONMENTS:
            raise TaskError(f"{self.source}: this task's simulator is the Python function "
                            f"{name.removeprefix(PYTHON_ENV)}; make the task with "
                            "stlopt.Task(..., simulate=...) to run it")
        if name not in ENVIRONMENTS:
            raise TaskError(f"unknown environment {name!r}{did_you_mean(name, ENVIRONMENTS)}; "
                            f"environments: {', '.join(ENVIRONMENTS)}")
        info = ENVIRONMENTS[name]
        problem = _mismatch(info, self)
        if problem:
            raise TaskError(f"{self.source}: {problem[1]}")
        return info

    def describe(self) -> dict[str, object]:
        """Parameters and parameterisation, by name (for summaries and exports)."""
        return {"name": self.name, "spec": self.spec, "environment": self.environment,
                "parameters": [{"name": n, "lower": float(lo), "upper": float(hi),
                                "nominal": float(v)} for n, lo, hi, v in
                               zip(self.param_names, self.lower, self.upper, self.nominal,
                                   strict=True)],
                "parameterization": self.parameterization.describe()}


class TaskEnv:
    """An environment bound to a task: ``run`` takes the task's parameter vector, the
    parameterisation turns it into the environment's input. Other attributes are the
    environment's."""

    def __init__(self, env: Environment, task: Task, info: EnvInfo) -> None:
        self.env, self.task, self.info = env, task, info
        self.name = info.name  # the registry's name: a plug-in need not carry one
        self.channels = info.channels_with(task.env_settings.get(info.name, {}))

    def __getattr__(self, name: str) -> Any:  # whatever the environment has
        return getattr(self.env, name)

    def __repr__(self) -> str:
        return f"TaskEnv({self.env!r}, task={self.task.name!r})"

    def inputs(self, params: Array) -> EnvInputs:
        return self.task.parameterization(params, self.task.param_names)

    def run(self, params: Array, seed: int | None = None) -> Trace:
        try:
            out = self.env.run(self.inputs(params), seed=seed)
        except Exception as exc:  # the plug-in's own error: say whose (the CLI's message)
            if not isinstance(exc, Error):
                exc.add_note(f"in environment {self.info.name!r}")
            raise
        return self._bounded(_as_trace(out, self.info))

    def _bounded(self, trace: Trace) -> Trace:
        """The task's ``[channels]`` bounds on the trace where the environment left
        them out (a factory without ``bounds=``): dropped, AGM would be n/a."""
        missing = {k: v for k, v in self.task.channel_bounds.items()
                   if k in trace.channels and k not in trace.bounds}
        if missing:
            trace.bounds = {**trace.bounds, **missing}
        return trace

    def run_batch(self, params: Array, seed: int | None = None) -> Trace:
        """Many episodes: by the environment's ``run_batch`` where its entry declares
        ``batched`` (the conformance suite checks the two agree), else one by one."""
        if not self.info.batched:
            from ..trace import stack_traces

            return stack_traces([self.run(p, seed=seed) for p in params])
        return self._bounded(_as_trace(self.env.run_batch(self.inputs(params), seed=seed),
                                       self.info))

    def render(self, params: Array, path: str | Path, **kwargs: object) -> object:
        return self.env.render(self.inputs(params), path, **kwargs)

    def tracking_error(self, params: Array) -> float:
        return self.env.tracking_error(self.inputs(params))


# The steps of `Task.__init__`, each checking one part of the task and raising through
# ``fail`` (the task's source and the key, so that a bad task file names where it is).
Fail = Callable[[str, str], TaskError]


def _formula(spec: object, source: str, fail: Fail) -> tuple[str, Formula]:
    """The specification's text and formula, from text (parsed, a syntax error naming
    the task's source) or from a formula already parsed."""
    if isinstance(spec, str):
        try:
            formula = parse(spec, source=f"{source}: task.spec")
        except SpecError as exc:
            raise TaskError(str(exc)) from None
        return spec, formula
    if isinstance(spec, _FORMULA_TYPES):
        return str(spec), spec
    raise fail("spec", f"expected specification text or a parsed formula, got "
                       f"{type(spec).__name__}")


def _registered_env(environment: str, fail: Fail) -> EnvInfo | None:
    """The registry entry of the task's environment; None for a Python task read back
    from a store (its simulator, a function, is not registered: the task is detached)."""
    if environment.startswith(PYTHON_ENV):
        return None
    if ":" not in environment and environment not in ENVIRONMENTS:
        hint = did_you_mean(environment, ENVIRONMENTS)
        raise fail("task.environment", f"unknown environment {environment!r}{hint}; "
                                       f"expected one of {', '.join(ENVIRONMENTS)}")
    try:
        return ENVIRONMENTS[environment]
    except Error as exc:
        raise fail("task.environment", str(exc)) from None


def _env_settings(env_settings: Mapping[str, Mapping[str, object]], environment: str,
                  info: EnvInfo | None, fail: Fail) -> dict[str, dict[str, object]]:
    """Each environment's settings table, checked now by its entry (a typo in a task
    file is an error at load, not at the first run on that environment)."""
    settings = {k: dict(v) for k, v in env_settings.items()}
    for k, table in settings.items():
        if k == environment and info is not None:
            raise fail(f"environments.{k}", "a simulate= function takes no settings")
        if k not in ENVIRONMENTS:
            raise fail("environments", f"{k}: unknown environment"
                                       f"{did_you_mean(k, ENVIRONMENTS)}; expected one of "
                                       f"{', '.join(ENVIRONMENTS)}")
        try:
            ENVIRONMENTS[k].resolve_settings(table)
        except Error as exc:
            raise fail(f"environments.{k}", str(exc)) from None
    return settings


def _resolve_parameterization(parameterization: Parameterization | Mapping[str, object] | None,
                              env_info: EnvInfo | None, names: tuple[str, ...],
                              fail: Fail) -> Parameterization:
    """The task's parameterisation: as given, read from its table, or the default of
    the environment's inputs; checked against the parameter names."""
    if parameterization is None and env_info is not None:
        try:
            parameterization = default_parameterization(env_info.inputs, names)
        except ParameterizationError as exc:
            raise fail("parameter", str(exc)) from None
    elif isinstance(parameterization, Mapping):
        try:
            parameterization = parameterization_from_table(parameterization, names)
        except ParameterizationError as exc:
            raise fail("parameterization", str(exc)) from None
    if parameterization is None:  # a detached Python task read back from a store
        parameterization = Identity(names)
    try:
        parameterization.check(names)
    except ParameterizationError as exc:
        raise fail("parameterization", str(exc)) from None
    return parameterization


def _metric_params(metric_params: Mapping[str, Mapping[str, object]], fail: Fail
                   ) -> dict[str, dict[str, object]]:
    """Each metric's parameter table, checked by the metric's entry at load."""
    from ..semantics.registry import METRICS

    params: dict[str, dict[str, object]] = {}
    for m, table in metric_params.items():
        if m not in METRICS:
            raise fail(f"metrics.{m}", f"unknown metric{did_you_mean(m, METRICS)}; "
                                       f"metrics: {', '.join(METRICS)}")
        if not isinstance(table, Mapping):
            raise fail(f"metrics.{m}", "expected a table of parameters")
        try:
            METRICS[m].resolve_params(table)
        except Error as exc:
            raise fail(f"metrics.{m}", str(exc)) from None
        params[m] = dict(table)
    return params


def _as_trace(out: object, info: EnvInfo) -> Trace:
    if isinstance(out, Trace):
        return out
    raise TaskError(f"environment {info.name!r} returned {type(out).__name__}, not a Trace")


def _text(value: object, key: str, fail: Fail) -> str:
    if not isinstance(value, str) or not value:
        raise fail(key, f"expected a non-empty string, got {value!r}")
    return value


def _parameters(parameters: Sequence[object], fail: Fail
                ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Parameters as `Parameter`, ``(name, lower, upper[, nominal])`` or a mapping."""
    if isinstance(parameters, str | Mapping) or not isinstance(parameters, Sequence) \
            or not parameters:
        raise fail("parameter", "expected a non-empty list of parameters (name, lower, "
                                "upper, nominal)")
    names: list[str] = []
    lower, upper, nominal = [], [], []
    for i, p in enumerate(parameters):
        where = f"parameter[{i}]"
        if isinstance(p, Parameter):
            n, lo, hi, nom = p.name, p.lower, p.upper, p.nominal
        elif isinstance(p, Mapping):
            unknown = [k for k in p if k not in _PARAM_KEYS]
            if unknown:
                raise fail(f"{where}.{unknown[0]}", f"unknown key"
                                                    f"{did_you_mean(unknown[0], _PARAM_KEYS)}")
            n, lo, hi, nom = p.get("name"), p.get("lower"), p.get("upper"), p.get("nominal")
        elif isinstance(p, tuple | list) and len(p) in (3, 4):
            n, lo, hi, nom = (*p, None) if len(p) == 3 else p
        else:
            raise fail(where, f"expected (name, lower, upper[, nominal]), got {p!r}")
        if not isinstance(n, str) or not _NAME.fullmatch(n):
            raise fail(f"{where}.name", f"expected a name (letters, digits, _), got {n!r}")
        if n in names:
            raise fail(f"{where}.name", f"duplicate parameter name {n!r}")
        for key, v in (("lower", lo), ("upper", hi), ("nominal", nom)):
            if key == "nominal" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int | float | np.number) \
                    or not math.isfinite(v):
                raise fail(f"{where}.{key}", f"expected a finite number, got {v!r}")
        lo, hi = float(lo), float(hi)
        if not lo < hi:
            raise fail(where, f"lower ({lo:g}) must be below upper ({hi:g})")
        if not math.isfinite(hi - lo):  # from_unit would make every point NaN
            raise fail(where, f"the range [{lo:g}, {hi:g}] is wider than a float holds "
                              "(upper - lower overflows): narrow it, or scale the "
                              "parameter inside the simulator")
        nom = (lo + hi) / 2 if nom is None else float(nom)
        if not lo <= nom <= hi:
            raise fail(f"{where}.nominal", f"{nom:g} is outside [{lo:g}, {hi:g}]")
        names.append(n)
        lower.append(lo)
        upper.append(hi)
        nominal.append(nom)
    return tuple(names), np.array(lower), np.array(upper), np.array(nominal)


def _channel_bounds(bounds: Mapping[str, object], fail: Fail
                    ) -> dict[str, tuple[float, float]]:
    out = {}
    for ch, rng in bounds.items():
        if (not isinstance(rng, list | tuple) or len(rng) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in rng)):
            raise fail(f"channels.{ch}", f"expected [lo, hi] of finite numbers, got {rng!r}")
        if not rng[0] < rng[1]:
            raise fail(f"channels.{ch}", f"expected lo < hi, got {list(rng)!r}")
        out[str(ch)] = (float(rng[0]), float(rng[1]))
    return out


def _mismatch(info: EnvInfo, task: Task) -> tuple[str, str] | None:
    """(key, why) a task cannot run on ``info``, or None."""
    p = task.parameterization
    if p.kind not in PARAMETERIZATIONS:
        return ("parameterization", f"kind {p.kind!r} is not a registered parameterization "
                                    f"({', '.join(PARAMETERIZATIONS)}): register a "
                                    "ParameterizationInfo for it")
    feeds = PARAMETERIZATIONS[p.kind].feeds
    if feeds != info.inputs:
        able = [k for k, e in PARAMETERIZATIONS.items() if e.feeds == info.inputs]
        what = "follows waypoints" if info.inputs == "waypoints" else \
            "takes the parameters themselves"
        return ("parameterization", f"environment {info.name!r} {what}; the task's "
                                    f"parameterization is {p.kind!r}, which feeds {feeds} "
                                    f"(use kind = {' or '.join(map(repr, able))})")
    if info.inputs == "waypoints":
        axes = tuple(getattr(p, "axes", ()))
        if axes != tuple(info.axes[: len(axes)]) or len(axes) < 2:
            return ("parameterization", f"environment {info.name!r} follows waypoints along "
                                        f"{', '.join(info.axes)}; the task's are along "
                                        f"{', '.join(axes)}")
    else:
        outputs = p.outputs(task.param_names)
        if info.n_params is not None and len(outputs) != info.n_params:
            return ("parameter", f"environment {info.name!r} takes {info.n_params} parameters, "
                                 f"the task declares {len(outputs)}")
        if info.param_names_for is not None:
            want = tuple(info.param_names_for(info.resolve_settings(
                task.env_settings.get(info.name, {}))))
            if tuple(outputs) != want:
                shown = ", ".join(want) if len(want) <= 12 else f"{', '.join(want[:10])}, .."
                return ("parameter", f"environment {info.name!r} with these settings takes "
                                     f"the parameters {shown} ({len(want)}, in this order); "
                                     f"the task declares {', '.join(outputs)}")
    produced = info.channels_with(task.env_settings.get(info.name, {}))
    missing = sorted(formula_channels(task.formula) - set(produced))
    if missing:
        return ("task.spec", f"the specification reads channel(s) {', '.join(missing)}, which "
                             f"environment {info.name!r} does not produce "
                             f"({', '.join(produced)})")
    return None
