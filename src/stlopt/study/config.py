"""Study files (TOML): the grid of task x metric x optimiser x seed runs.

    [study]
    name = "paper-planar"
    task = "paper"            # a packaged task (paper, obstacle, ...) or a task file
    # tasks = ["paper", "obstacle", "my-task.toml"]   # or several (instead of `task`)
    environment = "planar"    # optional: each task's own by default
    budget = 60
    seeds = 20                # 0..19, or an explicit list [0, 5, 7]
    metrics = ["space", "time", "lse", "smooth", "agm", "avg", "new"]
    optimizers = ["auto", "cma", "random"]   # the default; auto chooses per run

    [metric.lse]              # metric parameters (override the task's)
    k = 10

    [optimizer.cma]           # optimiser options
    sigma0 = 0.2

Checked like task files: a broken study file names the file, the key and what was
expected. A study of one task (``task = ...``) names its runs ``metric/optimizer/seed=N``;
a study that lists ``tasks`` names them ``TASK/metric/optimizer/seed=N`` (even a list of
one, so that tasks can be added to it later with ``--extend``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..checked_toml import TomlReader, read_text
from ..errors import Error, did_you_mean
from ..optim import OPTIMIZERS
from ..semantics import METRICS
from ..tasks import ENVIRONMENTS, Task, task_from_ref
from ..tasks.task import TaskError
from .loop import RunConfig, RunError, check_seed

if TYPE_CHECKING:
    from ..optim.base import OptimizerInfo
    from ..registry import Registry
    from ..semantics.registry import MetricInfo

__all__ = ["Study", "StudyError", "load_study", "study_from_toml", "run_key", "MAX_RUNS",
           "check_seed"]

_KEYS = ("name", "task", "tasks", "environment", "budget", "seeds", "metrics", "optimizers")
MAX_RUNS = 100_000  # a grid larger than this is a typo (seeds = 100000000), not a study
MAX_BUDGET = 1_000_000  # evaluations per run: likewise


def run_key(spec: RunConfig, *, with_task: bool = False) -> str:
    """A run's name within its study (its identity is its configuration's hash);
    ``with_task``: prefixed by the task's name (the runs of a study of several tasks)."""
    key = f"{spec.metric}/{spec.optimizer}/seed={spec.seed}"
    return f"{spec.task.name}/{key}" if with_task else key


class StudyError(Error, ValueError):
    """A study file that cannot be used."""


@dataclass(frozen=True)
class Study:
    name: str
    task: Task  # the first task (the only one of a study of one task)
    environment: str  # the first task's environment
    budget: int
    seeds: tuple[int, ...]
    metrics: tuple[str, ...]
    optimizers: tuple[str, ...]
    metric_params: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    options: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    source_text: str = ""
    tasks: tuple[Task, ...] = ()  # every task in the file's order (default: the one task)
    environments: tuple[str, ...] = ()  # each task's environment (default: the one)
    multi: bool = False  # the file lists `tasks`: runs are keyed TASK/metric/optimizer/seed=N

    def __post_init__(self) -> None:
        if not self.tasks:
            object.__setattr__(self, "tasks", (self.task,))
        if not self.environments:
            object.__setattr__(self, "environments", (
                self.environment, *(t.environment for t in self.tasks[1:])))
        if len(self.environments) != len(self.tasks):
            raise StudyError(f"study {self.name!r}: {len(self.tasks)} tasks, "
                             f"{len(self.environments)} environments")

    def runs(self) -> list[tuple[str, RunConfig]]:
        """(key, spec) for every run of the grid, seed-major: runs start in this order,
        so a long study stopped early holds the first seeds of every cell (a balanced
        partial Table II), not all seeds of the first metrics (or tasks)."""
        out = []
        skip = set(self.skipped())
        for s in self.seeds:
            for task, env in zip(self.tasks, self.environments, strict=True):
                for m in self.metrics:
                    if (task.name, m) in skip:
                        continue
                    for o in self.optimizers:
                        spec = RunConfig(task, m, o, seed=s, budget=self.budget, env=env,
                                         metric_params=dict(self.metric_params.get(m, {})),
                                         options=dict(self.options.get(o, {})))
                        out.append((run_key(spec, with_task=self.multi), spec))
        return out

    def skipped(self) -> list[tuple[str, str]]:
        """(task, metric) cells of the grid that the metric cannot evaluate (the task's
        specification is outside its fragment, e.g. avg and an until): they are not run,
        rather than registered to fail at their first evaluation."""
        return [(task.name, m) for task in self.tasks for m in self.metrics
                if not METRICS[m].accepts(task.formula)]

    def per_task(self) -> list[Study]:
        """The study restricted to each of its tasks in turn (a study of one task: itself):
        what `identity.study_identity` describes."""
        import dataclasses

        return [dataclasses.replace(self, task=t, environment=e, tasks=(t,), environments=(e,),
                                    multi=False)
                for t, e in zip(self.tasks, self.environments, strict=True)]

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
    multi = "tasks" in head
    tasks = _tasks(r, head, base)
    given_env = head.get("environment")
    envs = []
    for task in tasks:
        env = task.environment if given_env is None else given_env
        if not isinstance(env, str) or env not in ENVIRONMENTS:
            raise r.fail("study.environment", f"unknown environment {env!r}"
                                              f"{did_you_mean(env, ENVIRONMENTS)}; environments: "
                                              f"{', '.join(ENVIRONMENTS)}")
        try:
            task.env_info(env)
        except TaskError as exc:
            raise r.fail("study.environment" if given_env is not None or not multi
                         else "study.tasks", str(exc)) from None
        envs.append(env)
    budget = r.integer(head, "budget", "study", default=60, minimum=1)
    if budget > MAX_BUDGET:
        raise r.fail("study.budget", f"{budget} evaluations per run: at most {MAX_BUDGET}")
    seeds = _seeds(r, head.get("seeds", 1))
    metrics = r.names(head, "metrics", "study", METRICS, list(METRICS))
    optimizers = r.names(head, "optimizers", "study", OPTIMIZERS, ["auto", "cma", "random"])
    n_runs = len(tasks) * len(seeds) * len(metrics) * len(optimizers)
    if n_runs > MAX_RUNS:
        grid = (f"{len(tasks)} tasks x " if multi else "") + (
            f"{len(seeds)} seeds x {len(metrics)} metrics x {len(optimizers)} optimizers")
        raise r.fail("study", f"{n_runs} runs ({grid}): at most {MAX_RUNS} in a study")
    metric_params = _option_tables(
        r, r.table(data, "metric"), "metric", METRICS,
        lambda m, t: (METRICS[m].resolve_params(t),  # an alias beside its name: refused
                      [METRICS[m].resolve_params({
                          **METRICS[m].current_names(task.metric_params.get(m, {})),
                          **METRICS[m].current_names(t)}) for task in tasks]))
    options = _option_tables(r, r.table(data, "optimizer"), "optimizer", OPTIMIZERS,
                             lambda o, t: OPTIMIZERS[o].resolve_options(t))
    for o in (o for o in optimizers if OPTIMIZERS[o].needs_gradient):
        bad = ([m for m in metrics if not METRICS[m].differentiable]
               or sorted({e for e in envs if not ENVIRONMENTS[e].differentiable}))
        if bad:
            raise r.fail("study.optimizers", f"optimizer {o!r} needs a differentiable "
                                             f"environment and metrics with gradients; not "
                                             f"{', '.join(bad)}")
    return Study(name=name, task=tasks[0], environment=envs[0], budget=budget,
                 seeds=seeds, metrics=metrics, optimizers=optimizers, metric_params=metric_params,
                 options=options, source_text=text, tasks=tuple(tasks),
                 environments=tuple(envs), multi=multi)


def _tasks(r: TomlReader, head: Mapping[str, object], base: Path | None) -> list[Task]:
    """``task = REF`` (default "paper") or ``tasks = [REF, ...]``: distinct references to
    tasks of distinct names (the names key the runs)."""
    if "task" in head and "tasks" in head:
        raise r.fail("study.tasks", "give `task` (one task) or `tasks` (a list of tasks), "
                                    "not both")
    if "tasks" not in head:
        return [_task(r, "study.task", head.get("task", "paper"), base)]
    refs = head["tasks"]
    if not (isinstance(refs, list) and refs and all(isinstance(v, str) and v for v in refs)):
        raise r.fail("study.tasks", f"expected a non-empty list of packaged tasks ('paper', "
                                    f"...) or task file paths, got {refs!r}")
    twice = sorted({v for v in refs if refs.count(v) > 1})
    if twice:
        raise r.fail("study.tasks", f"listed twice: {', '.join(twice)}")
    tasks = [_task(r, "study.tasks", ref, base) for ref in refs]
    seen: dict[str, str] = {}
    for ref, task in zip(refs, tasks, strict=True):
        if task.name in seen:
            raise r.fail("study.tasks", f"{seen[task.name]!r} and {ref!r} are both tasks named "
                                        f"{task.name!r}; the runs of a study are keyed by task "
                                        "name: rename one ([task] name in its file)")
        seen[task.name] = ref
    return tasks


def _task(r: TomlReader, key: str, ref: object, base: Path | None) -> Task:
    """A packaged task by name (``paper``, ``obstacle``, ...) or a task file (relative
    to the study file); a bare name that is neither is an unknown packaged task."""
    if not isinstance(ref, str) or not ref:
        raise r.fail(key, f"expected a packaged task ('paper', ...) or a task file path, "
                          f"got {ref!r}")
    try:
        return task_from_ref(ref, base)
    except TaskError as exc:
        raise r.fail(key, str(exc)) from None


def _seeds(r: TomlReader, raw: object) -> tuple[int, ...]:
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


def _option_tables(r: TomlReader, tables: Mapping[str, object], kind: str,
                   registry: Registry[MetricInfo] | Registry[OptimizerInfo],
                   check: Callable[[str, Mapping[str, object]], object]
                   ) -> dict[str, dict[str, object]]:
    """``[metric.NAME]`` / ``[optimizer.NAME]`` tables: a known name, its options checked."""
    out: dict[str, dict[str, object]] = {}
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
