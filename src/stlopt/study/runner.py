"""Running a study: every run of the grid, in parallel, resumable.

The main process registers the study and its runs in the store, then hands the
unfinished runs to an executor: a local process pool (default) or Ray. Each worker
opens the store itself, replays the run's stored evaluations (a resumed run continues
exactly where it stopped), and commits every new evaluation in its own transaction.
The main process only watches the store to draw the progress bar, so killing any
process at any moment loses at most the evaluations in flight.
Workers run with one BLAS/torch thread each: parallelism is across runs.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import Error
from .run import RunSpec
from .spec import Study, study_from_toml
from .store import Store

__all__ = ["run_study", "EXECUTORS"]

EXECUTORS = ("local", "ray")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_thread() -> None:
    """One BLAS and torch thread in this process: parallelism is across runs."""
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # torch is optional for studies without BO or gradients
        pass


def _exit_with_parent(parent: int) -> None:
    """Pool initializer: end this worker when the study's process is gone.

    Killed by a signal that only reaches it (``kill PID``, a scheduler's SIGTERM), the
    study process leaves its pool's workers running: they went on writing their runs
    into the store, even under a study resumed on the same database (seen). A daemon
    thread polls the parent once a second instead (portable, unlike prctl)."""
    import threading

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="stlopt-exit-with-parent", daemon=True).start()


def _execute(db: str, study_text: str, source: str, base: str | None, key: str) -> str:
    """One run in a worker: returns "done" or the error text (also stored)."""
    single_thread()
    from .run import run_optimization

    study = study_from_toml(study_text, source=source, base=None if base is None else Path(base))
    spec = dict(study.runs())[key]
    store = Store(db)
    try:
        run_id = _register(store, study, key, spec)
        done = store.evaluations(run_id)
        try:
            run_optimization(spec, on_evaluation=lambda ev: store.add(run_id, ev), done=done)
        except Error as exc:
            store.finish(run_id, error=str(exc))
            return f"{key}: {exc}"
        store.finish(run_id)
        return "done"
    finally:
        store.close()


def _register(store: Store, study: Study, key: str, spec: RunSpec) -> int:
    return store.run(store.study(study.name, study.config), key, spec, study.task_toml)


def run_study(
    study: Study,
    db: str | Path,
    *,
    workers: int = 2,
    executor: str = "local",
    address: str | None = None,
    source: str = "<study>",
    base: Path | None = None,
    progress: bool = True,
    on_progress: Callable[[int, int, int, int], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) every run of ``study`` into the store at ``db``."""
    if executor not in EXECUTORS:
        raise Error(f"unknown executor {executor!r}; executors: {', '.join(EXECUTORS)}")
    db = str(db)
    store = Store(db)
    sid = store.study(study.name, study.config)
    grid = study.runs()
    for key, spec in grid:
        _register(store, study, key, spec)
    states = {r["key"]: r["state"] for r in store.runs(sid)}
    pending = [key for key, _ in grid if states.get(key) != "done"]
    total_evals = len(grid) * study.budget
    start = time.perf_counter()
    bar = _bar(total_evals, progress)
    errors: list[str] = []
    args = (study.source_text, source, None if base is None else str(base))

    def poll() -> None:
        n_eval = store.db.execute(
            "SELECT COUNT(*) FROM evaluations e JOIN runs r ON e.run_id = r.id "
            "WHERE r.study_id=?", (sid,)).fetchone()[0]
        n_done = store.db.execute("SELECT COUNT(*) FROM runs WHERE study_id=? AND state!="
                                  "'running'", (sid,)).fetchone()[0]
        bar.n = n_eval
        bar.set_postfix_str(f"runs {n_done}/{len(grid)}")
        bar.refresh()
        if on_progress is not None:
            on_progress(n_eval, total_evals, n_done, len(grid))

    try:
        if executor == "local":
            errors = _local(db, args, pending, workers, poll)
        else:
            errors = _ray(db, args, pending, address, poll)
        poll()
    finally:
        bar.close()
        store.close()
    return {"study": study.name, "db": db, "runs": len(grid), "resumed_from": len(grid) -
            len(pending), "failed": errors, "wall_time": time.perf_counter() - start}


def _bar(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="eval", desc="study", file=sys.stderr, disable=not enabled,
                dynamic_ncols=True)


def _local(db: str, args: tuple[Any, ...], keys: list[str], workers: int,
           poll: Callable[[], None]) -> list[str]:
    import concurrent.futures as cf
    import multiprocessing as mp

    errors: list[str] = []
    if not keys:
        return errors
    ctx = mp.get_context("spawn")  # no inherited torch / BLAS state
    with cf.ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx,
                                initializer=_exit_with_parent,
                                initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(_execute, db, *args, key): key for key in keys}
        remaining = set(futures)
        while remaining:
            finished, remaining = cf.wait(remaining, timeout=0.5)
            for fut in finished:
                result = fut.result()
                if result != "done":
                    errors.append(result)
            poll()
    return errors


def _ray(db: str, args: tuple[Any, ...], keys: list[str], address: str | None,
         poll: Callable[[], None]) -> list[str]:
    try:
        import ray
    except ImportError:
        raise Error("--executor ray needs Ray: install the 'dist' extra "
                    "(pip install 'stlopt[dist]')") from None
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1)(_execute)
    refs = [task.remote(db, *args, key) for key in keys]
    errors = []
    while refs:
        ready, refs = ray.wait(refs, timeout=0.5)
        errors += [r for r in ray.get(ready) if r != "done"]
        poll()
    return errors
