"""`optimize`: one run of an optimiser on a task, from Python, with or without a database.

The library form of ``stlopt optimize``: the same checks, the same run loop and, with
``db=``, the same store handling (run identity, resume, the lock), so a run made
from a notebook is one a study or the CLI would recognise and continue.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .study.loop import Evaluation, RunConfig, RunResult, run_optimization
from .tasks import Task

__all__ = ["optimize", "run_stored"]


def optimize(
    task: Task | str | Path,
    *,
    metric: str = "space",
    optimizer: str = "auto",
    budget: int = 60,
    seed: int = 0,
    environment: str | None = None,
    metric_params: Mapping[str, Any] | None = None,
    options: Mapping[str, Any] | None = None,
    db: str | Path | None = None,
    study: str | None = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    threads: int = 1,
) -> RunResult:
    """Maximise ``metric`` (space robustness by default, as on the command line) over
    ``task``'s parameters with ``optimizer``. ``task`` is a `Task`, a packaged task's
    name (``"paper"``, ``"patrol"``, ...) or a task file's path, as the CLI takes them.

    ``optimizer="auto"`` (the default) chooses the algorithm from the task's number of
    parameters, the budget and the metric (`stlopt.optim.auto.choose`); the choice and
    its reason are in ``result.stop["auto"]``.

    Returns the run: ``.evaluations`` (each with its parameters, value, the value
    under every metric and whether the specification holds), ``.best``,
    ``.best_params``, ``.success_rate`` (SR) and ``.first_success`` (TS, 1-based).
    With ``db=`` the run is stored as ``stlopt optimize --db`` stores it (in study
    ``study``, default ``optimize-TASK-ENV``) and a stopped run resumes where it
    stopped; a run of the same name with another configuration is refused.
    ``threads`` > 1 simulates the points of one batch concurrently (``options=
    {"batch": q}`` for bo / cbo; a CMA-ES generation): worth it for a simulator that
    spends its time outside Python (on the Panda, whose inverse kinematics holds the
    GIL, q = 4 saves only 6-8%). The results do not depend on it.
    """
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        from .study.loop import RunError

        raise RunError(f"threads must be an integer >= 1, got {threads!r}")
    if isinstance(task, (str, Path)):
        from .tasks.files import task_from_ref

        task = task_from_ref(str(task))  # a packaged name or a task file, as the CLI takes
    if not isinstance(task, Task):
        raise TypeError("optimize takes a stlopt.Task, a packaged task's name or a task "
                        f"file's path, got {type(task).__name__}")
    spec = RunConfig(task=task, metric=metric, optimizer=optimizer, seed=seed, budget=budget,
                     env=environment, metric_params=dict(metric_params or {}),
                     options=dict(options or {}))
    task.env_info(spec.env_name)  # an unknown or unsuitable environment, before any work
    if db is None:
        if study is not None:
            from .study.loop import RunError

            raise RunError("study= names where db= stores the run: give db= too")
        return run_optimization(spec, on_evaluation=on_evaluation, threads=threads)
    return run_stored(spec, db, study=study, on_evaluation=on_evaluation, threads=threads)


def run_stored(spec: RunConfig, db: str | Path, *, study: str | None = None,
               on_evaluation: Callable[[Evaluation], None] | None = None,
               before: Callable[[list[Evaluation]], None] | None = None,
               threads: int = 1) -> RunResult:
    """Register ``spec`` in ``db`` (checked against what is stored), then carry it out
    or resume it; ``before`` sees the evaluations already stored."""
    from .study.config import run_key
    from .study.execute import execute_run
    from .study.store import Store, StoreLock

    store = Store(db)
    lock = StoreLock(db)
    try:
        lock.acquire()
        name = study or f"optimize-{spec.task.name}-{spec.env_name}"
        found = store.find_study(name)
        sid = found[0] if found else store.create_study(name, {"command": "optimize"})
        run_id = store.register_run(sid, run_key(spec), spec)
        if before is not None:
            before(store.evaluations(run_id))
        return execute_run(store, run_id, spec, on_evaluation=on_evaluation, threads=threads)
    finally:
        store.close()
        lock.release()
