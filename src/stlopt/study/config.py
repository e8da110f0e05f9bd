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

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..checked_toml import TomlReader, read_text
from ..errors import Error, did_you_mean
from ..optim import OPTIMIZERS
from ..semantics import METRICS
from ..tasks import ENVIRONMENTS, Task, load_task, paper_task
from ..tasks.task import TaskError
from .run import RunConfig, RunError, check_seed

__all__ = ["Study", "StudyError", "load_study", "study_from_toml", "run_key", "MAX_RUNS",
           "check_seed"]

_KEYS = ("name", "task", "environment", "budget", "seeds", "metrics", "optimizers")
MAX_RUNS = 100_000  # a grid larger than this is a typo (seeds = 100000000), not a study
MAX_BUDGET = 1_000_000  # evaluations per run: likewise


def run_key(spec: RunConfig) -> str:
    """A run's name within its study (its identity is its configuration's hash)."""
    return f"{spec.metric}/{spec.optimizer}/seed={spec.seed}"


class StudyError(Error, ValueError):
    """A study file that cannot be used."""


@dataclass(frozen=True)
class Study:
    name: str
    task: Task
    environment: str
    budget: int
    seeds: tuple[int, ...]
    metrics: tuple[str, ...]
    optimizers: tuple[str, ...]
    metric_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    source_text: str = ""

    def runs(self) -> list[tuple[str, RunConfig]]:
        """(key, spec) for every run of the grid, seed-major: runs start in this order,
        so a long study stopped early holds the first seeds of every cell (a balanced
        partial Table II), not all seeds of the first metrics."""
        out = []
        for s in self.seeds:
            for m in self.metrics:
                for o in self.optimizers:
                    spec = RunConfig(self.task, m, o, seed=s, budget=self.budget,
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
    text = read_text(path, StudyError, "study file")
    return study_from_toml(text, source=str(path), base=path.parent)


def study_from_toml(text: str, *, source: str = "<study>", base: Path | None = None) -> Study:
    r = TomlReader(source, StudyError)
    data = r.load(text)
    r.keys(data, ("study", "metric", "optimizer"), "", what="table")
    head = r.table(data, "study", required=True)
    r.keys(head, _KEYS, "study")
    name = r.string(head, "name", "study")
    task_ref = head.get("task", "paper")
    if not isinstance(task_ref, str) or not task_ref:
        raise r.fail("study.task", f"expected 'paper' or a task file path, got {task_ref!r}")
    try:
        if task_ref == "paper":
            task = paper_task()
        else:
            task = load_task(Path(task_ref) if base is None else base / task_ref)
    except TaskError as exc:
        raise r.fail("study.task", str(exc)) from None
    env = head.get("environment", task.environment)
    if not isinstance(env, str) or env not in ENVIRONMENTS:
        raise r.fail("study.environment", f"unknown environment {env!r}"
                                          f"{did_you_mean(env, ENVIRONMENTS)}; environments: "
                                          f"{', '.join(ENVIRONMENTS)}")
    try:
        env_info = task.env_info(env)
    except TaskError as exc:
        raise r.fail("study.environment", str(exc)) from None
    budget = r.integer(head, "budget", "study", default=60, minimum=1)
    if budget > MAX_BUDGET:
        raise r.fail("study.budget", f"{budget} evaluations per run: at most {MAX_BUDGET}")
    seeds = _seeds(r, head.get("seeds", 1))
    metrics = r.names(head, "metrics", "study", METRICS, list(METRICS))
    optimizers = r.names(head, "optimizers", "study", OPTIMIZERS, ["bo", "cma", "random"])
    n_runs = len(seeds) * len(metrics) * len(optimizers)
    if n_runs > MAX_RUNS:
        raise r.fail("study", f"{n_runs} runs ({len(seeds)} seeds x {len(metrics)} metrics x "
                              f"{len(optimizers)} optimizers): at most {MAX_RUNS} in a study")
    metric_params = _option_tables(
        r, r.table(data, "metric"), "metric", METRICS,
        lambda m, t: (METRICS[m].resolve_params(t),  # an alias beside its name: refused
                      METRICS[m].resolve_params({
                          **METRICS[m].current_names(task.metric_params.get(m, {})),
                          **METRICS[m].current_names(t)})))
    options = _option_tables(r, r.table(data, "optimizer"), "optimizer", OPTIMIZERS,
                             lambda o, t: OPTIMIZERS[o].resolve_options(t))
    for o in (o for o in optimizers if OPTIMIZERS[o].needs_gradient):
        bad = [m for m in metrics if not METRICS[m].differentiable]
        if bad or not env_info.differentiable:
            what = ", ".join(bad) or env
            raise r.fail("study.optimizers", f"optimizer {o!r} needs a differentiable "
                                             f"environment and metrics with gradients; not {what}")
    return Study(name=name, task=task, environment=env, budget=budget,
                 seeds=seeds, metrics=metrics, optimizers=optimizers, metric_params=metric_params,
                 options=options, source_text=text)


def _seeds(r: TomlReader, raw: Any) -> tuple[int, ...]:
    """``seeds = N`` (0..N-1) or an explicit list of distinct valid seeds."""
    if isinstance(raw, int) and not isinstance(raw, bool) and raw >= 1:
        if raw > MAX_RUNS:
            raise r.fail("study.seeds", f"{raw} seeds: at most {MAX_RUNS} runs in a study")
        return tuple(range(raw))
    if not (isinstance(raw, list) and raw
            and all(isinstance(s, int) and not isinstance(s, bool) for s in raw)):
        raise r.fail("study.seeds", f"expected a count >= 1 or a list of integers, got {raw!r}")
    if len(set(raw)) != len(raw):
        raise r.fail("study.seeds", f"duplicate seeds in {raw!r}")
    for s in raw:
        try:
            check_seed(s)
        except RunError as exc:
            raise r.fail("study.seeds", str(exc)) from None
    return tuple(raw)


def _option_tables(r: TomlReader, tables: Mapping[str, Any], kind: str, registry: Any,
                   check: Callable[[str, Mapping[str, Any]], Any]) -> dict[str, dict[str, Any]]:
    """``[metric.NAME]`` / ``[optimizer.NAME]`` tables: a known name, its options checked."""
    out: dict[str, dict[str, Any]] = {}
    for name, table in tables.items():
        if name not in registry or not isinstance(table, Mapping):
            raise r.fail(f"{kind}.{name}", f"expected a table of options of a known {kind}"
                                           f"{did_you_mean(name, registry)}")
        try:
            check(name, table)
        except Error as exc:
            raise r.fail(f"{kind}.{name}", str(exc)) from None
        out[name] = dict(table)
    return out
