"""Task files: reading and checking them (`load_task`, `task_from_toml`), a task by
reference (a packaged name or a path, as every command takes it), and the tasks shipped
with the package (`packaged_task`: the paper's and the suite's)."""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from ..checked_toml import TomlReader, read_text
from ..envs import ENVIRONMENTS
from ..errors import TaskError, did_you_mean
from .function_env import PYTHON_ENV
from .task import _PARAM_KEYS, Parameter, Task

__all__ = ["load_task", "task_from_ref", "task_from_toml", "paper_task", "packaged_task",
           "packaged_tasks"]

_TOP_KEYS = ("task", "parameter", "parameterization", "channels", "environments", "metrics",
             "satisfying")
_TASK_KEYS = ("name", "description", "environment", "spec")


def load_task(path: str | Path) -> Task:
    """Read and check a task file (see ``src/stlopt/tasks/paper.toml`` for the format)."""
    text = read_text(path, TaskError, "task file")
    return task_from_toml(text, source=str(path))


def task_from_ref(ref: str, base: Path | None = None) -> Task:
    """A packaged task by name (``paper``, ``mountain-car``, ...) or a task file
    (relative to ``base``), as every command and study file takes them: a packaged
    name wins; a bare name that is no file is read as a mistyped packaged name (so
    the error lists the packaged tasks instead of "cannot read the file")."""
    path = Path(ref) if base is None else base / ref
    if ref in packaged_tasks() or (not path.exists() and "/" not in ref
                                   and not ref.endswith(".toml")):
        return packaged_task(ref)
    return load_task(path)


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
    params = data.get("parameter")
    if not isinstance(params, list) or not params:
        raise r.fail("parameter", "expected one or more [[parameter]] tables "
                                  "(name, lower, upper, nominal)")
    checked = []
    for i, p in enumerate(params):
        where = f"parameter[{i}]"
        if not isinstance(p, Mapping):
            raise r.fail(where, "expected a table")
        r.keys(p, _PARAM_KEYS, where)
        n = r.string(p, "name", where)
        lo, hi = r.number(p, "lower", where), r.number(p, "upper", where)
        if not lo < hi:
            raise r.fail(where, f"lower ({lo:g}) must be below upper ({hi:g})")
        checked.append(Parameter(n, lo, hi, r.number(p, "nominal", where)))
    if ":" not in env and not env.startswith(PYTHON_ENV) and env not in ENVIRONMENTS:
        raise r.fail("task.environment", f"unknown environment {env!r}"
                                         f"{did_you_mean(env, ENVIRONMENTS)}; expected one of "
                                         f"{', '.join(ENVIRONMENTS)}")
    envs = r.table(data, "environments")
    r.keys(envs, (*ENVIRONMENTS, *([env] if ":" in env else [])), "environments")
    satisfying = data.get("satisfying")
    if satisfying is not None and not isinstance(satisfying, Mapping):
        raise r.fail("satisfying", "expected a table of parameter values")
    return Task(spec, checked, name=name, environment=env,
                parameterization=dict(r.table(data, "parameterization")) or None,
                channel_bounds=r.table(data, "channels"),
                env_settings={k: dict(r.table(envs, k, "environments.")) for k in envs},
                metric_params=r.table(data, "metrics"), satisfying=satisfying,
                description=r.string(head, "description", "task", default=""),
                source=source, text=text)




def paper_task() -> Task:
    """The seed paper's task, shipped with the package."""
    ref = resources.files("stlopt.tasks").joinpath("paper.toml")
    return task_from_toml(ref.read_text(), source="paper.toml")


def packaged_tasks() -> tuple[str, ...]:
    """Names of the tasks shipped with stlopt: ``paper`` and the suite's."""
    suite = resources.files("stlopt.tasks").joinpath("suite")
    names = sorted(p.name.removesuffix(".toml") for p in suite.iterdir()
                   if p.name.endswith(".toml"))
    return ("paper", *names)


def packaged_task(name: str) -> Task:
    """A shipped task by name (``paper``, ``obstacle``, ...; see `packaged_tasks`)."""
    if name == "paper":
        return paper_task()
    names = packaged_tasks()
    if name not in names:
        raise TaskError(f"no packaged task {name!r}{did_you_mean(name, names)}; packaged "
                        f"tasks: {', '.join(names)}")
    ref = resources.files("stlopt.tasks").joinpath("suite", f"{name}.toml")
    return task_from_toml(ref.read_text(), source=f"suite/{name}.toml")
