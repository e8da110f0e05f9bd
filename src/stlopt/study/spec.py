"""Study files (TOML): the grid of metric x optimiser x seed runs on one task.

    [study]
    name = "paper-planar"
    task = "paper"            # the packaged paper task, or a task file (relative path)
    environment = "planar"    # optional: the task's by default
    budget = 60
    seeds = 20                # 0..19, or an explicit list [0, 5, 7]
    metrics = ["space", "time", "lse", "smooth", "agm", "avg", "new"]
    optimizers = ["bo", "cma", "random"]

    [metric.lse]              # metric parameters (override the task's)
    k = 10

    [optimizer.cma]           # optimiser options
    sigma0 = 0.2

Checked like task files: a broken study file names the file, the key and what was
expected.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import Error
from ..optim import OPTIMIZERS
from ..semantics import METRICS
from ..tasks import ENVIRONMENTS, Task, load_task, paper_task
from ..tasks.task import TaskError, _hint
from .run import RunError, RunSpec, check_seed

__all__ = ["Study", "StudyError", "load_study", "study_from_toml", "run_key", "MAX_RUNS",
           "check_seed"]

_KEYS = ("name", "task", "environment", "budget", "seeds", "metrics", "optimizers")
MAX_RUNS = 100_000  # a grid larger than this is a typo (seeds = 100000000), not a study


def run_key(spec: RunSpec) -> str:
    """A run's name within its study (its identity is its configuration's hash)."""
    return f"{spec.metric}/{spec.optimizer}/seed={spec.seed}"


class StudyError(Error, ValueError):
    """A study file that cannot be used."""


@dataclass(frozen=True)
class Study:
    name: str
    task: Task
    task_toml: str
    environment: str
    budget: int
    seeds: tuple[int, ...]
    metrics: tuple[str, ...]
    optimizers: tuple[str, ...]
    metric_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    source_text: str = ""

    def runs(self) -> list[tuple[str, RunSpec]]:
        """(key, spec) for every run of the grid, seed-major: runs start in this order,
        so a long study stopped early holds the first seeds of every cell (a balanced
        partial Table II), not all seeds of the first metrics."""
        out = []
        for s in self.seeds:
            for m in self.metrics:
                for o in self.optimizers:
                    spec = RunSpec(self.task, m, o, seed=s, budget=self.budget,
                                   env=self.environment,
                                   metric_params=dict(self.metric_params.get(m, {})),
                                   options=dict(self.options.get(o, {})))
                    out.append((run_key(spec), spec))
        return out

    def renamed(self, name: str) -> Study:
        """The same study under another name (``stlopt study --name``)."""
        import dataclasses

        if not name:
            raise StudyError("a study name must be a non-empty string")
        return dataclasses.replace(self, name=name)


def load_study(path: str | Path) -> Study:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise StudyError(f"cannot read study file {str(path)!r}: {exc.strerror}") from None
    return study_from_toml(text, source=str(path), base=path.parent)


def study_from_toml(text: str, *, source: str = "<study>", base: Path | None = None) -> Study:
    def fail(key: str, msg: str) -> StudyError:
        return StudyError(f"{source}: {key}: {msg}")

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{source}: invalid TOML: {exc}") from None
    for key in data:
        if key not in ("study", "metric", "optimizer"):
            raise fail(key, f"unknown table{_hint(key, ('study', 'metric', 'optimizer'))}; "
                            "expected study, metric, optimizer")
    head = data.get("study")
    if not isinstance(head, Mapping):
        raise fail("study", "missing table [study]")
    for key in head:
        if key not in _KEYS:
            raise fail(f"study.{key}", f"unknown key{_hint(key, _KEYS)}; expected one of "
                                       f"{', '.join(_KEYS)}")
    name = head.get("name")
    if not isinstance(name, str) or not name:
        raise fail("study.name", "expected a non-empty string")
    task_ref = head.get("task", "paper")
    if not isinstance(task_ref, str):
        raise fail("study.task", "expected 'paper' or a task file path")
    try:
        if task_ref == "paper":
            task = paper_task()
            from importlib import resources

            task_toml = resources.files("stlopt.tasks").joinpath("paper.toml").read_text()
        else:
            task_path = Path(task_ref) if base is None else base / task_ref
            task = load_task(task_path)
            task_toml = task_path.read_text()
    except TaskError as exc:
        raise fail("study.task", str(exc)) from None
    env = head.get("environment", task.environment)
    if not isinstance(env, str) or env not in ENVIRONMENTS:
        hint = _hint(str(env), ENVIRONMENTS)
        raise fail("study.environment", f"unknown environment {env!r}{hint}; environments: "
                                        f"{', '.join(ENVIRONMENTS)}")
    try:
        env_info = task.env_info(env)
    except TaskError as exc:
        raise fail("study.environment", str(exc)) from None
    budget = head.get("budget", 60)
    if not isinstance(budget, int) or isinstance(budget, bool) or budget < 1:
        raise fail("study.budget", f"expected an integer >= 1, got {budget!r}")
    seeds_raw = head.get("seeds", 1)
    if isinstance(seeds_raw, int) and not isinstance(seeds_raw, bool) and seeds_raw >= 1:
        if seeds_raw > MAX_RUNS:
            raise fail("study.seeds", f"{seeds_raw} seeds: at most {MAX_RUNS} runs in a study")
        seeds = tuple(range(seeds_raw))
    elif (isinstance(seeds_raw, list) and seeds_raw
          and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds_raw)):
        seeds = tuple(seeds_raw)
        if len(set(seeds)) != len(seeds):
            raise fail("study.seeds", f"duplicate seeds in {seeds_raw!r}")
        for s in seeds:
            try:
                check_seed(s)
            except RunError as exc:
                raise fail("study.seeds", str(exc)) from None
    else:
        raise fail("study.seeds", f"expected a count >= 1 or a list of integers, got {seeds_raw!r}")

    def names(key: str, registry: Any, default: list[str]) -> tuple[str, ...]:
        value = head.get(key, default)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise fail(f"study.{key}", f"expected a non-empty list of names, got {value!r}")
        for v in value:
            if v not in registry:
                raise fail(f"study.{key}", f"unknown {registry.kind} {v!r}{_hint(v, registry)}; "
                                           f"available: {', '.join(registry)}")
        twice = sorted({v for v in value if value.count(v) > 1})
        if twice:
            raise fail(f"study.{key}", f"listed twice: {', '.join(twice)}")
        return tuple(value)

    metrics = names("metrics", METRICS, list(METRICS))
    optimizers = names("optimizers", OPTIMIZERS, ["bo", "cma", "random"])
    n_runs = len(seeds) * len(metrics) * len(optimizers)
    if n_runs > MAX_RUNS:
        raise fail("study", f"{n_runs} runs ({len(seeds)} seeds x {len(metrics)} metrics x "
                            f"{len(optimizers)} optimizers): at most {MAX_RUNS} in a study")
    metric_params: dict[str, dict[str, Any]] = {}
    for m, table in data.get("metric", {}).items():
        if m not in METRICS or not isinstance(table, Mapping):
            raise fail(f"metric.{m}", f"expected a table of parameters of a known metric"
                                      f"{_hint(m, METRICS)}")
        try:
            METRICS[m].resolve_params({**task.metric_params.get(m, {}), **table})
        except Error as exc:
            raise fail(f"metric.{m}", str(exc)) from None
        metric_params[m] = dict(table)
    options: dict[str, dict[str, Any]] = {}
    for o, table in data.get("optimizer", {}).items():
        if o not in OPTIMIZERS or not isinstance(table, Mapping):
            raise fail(f"optimizer.{o}", f"expected a table of options of a known optimizer"
                                         f"{_hint(o, OPTIMIZERS)}")
        try:
            OPTIMIZERS[o].resolve_options(table)
        except Error as exc:
            raise fail(f"optimizer.{o}", str(exc)) from None
        options[o] = dict(table)
    if "gradient" in optimizers:
        from ..optim.gradient import GRADIENT_METRICS

        bad = [m for m in metrics if m not in GRADIENT_METRICS]
        if bad or not env_info.differentiable:
            what = ", ".join(bad) or env
            raise fail("study.optimizers", "the gradient optimiser needs a differentiable "
                                           f"environment and metrics with gradients; not {what}")
    return Study(name=name, task=task, task_toml=task_toml, environment=env, budget=budget,
                 seeds=seeds, metrics=metrics, optimizers=optimizers, metric_params=metric_params,
                 options=options, source_text=text)
