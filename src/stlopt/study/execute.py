"""Running a study: every run of the grid, in parallel, resumable, one experiment per name.

The main process takes the database's lock (one writing study per file), registers
the study and its runs, refusing a study whose stored configuration differs from the
file's (`identity.compare_studies`, per task for a study of several tasks;
``extend=True`` admits added seeds, cells or tasks), then
hands the unfinished runs to an executor: a local process pool (default) or Ray.
Each worker opens the store itself, replays the run's stored evaluations (a resumed
run continues exactly where it stopped), and commits every new evaluation in its own
transaction. A run that raises is marked ``failed`` with its error; a worker that
dies (killed, out of memory) costs its run one retry, then the run is marked failed,
and the study goes on. Workers run with one BLAS/torch thread each (set before they
import numpy): parallelism is across runs.

Stopping: on Ctrl-C (SIGINT) the study process kills its workers at once
(they ignore SIGINT themselves, so a terminal's Ctrl-C, which reaches the whole process
group, cannot print their tracebacks or mark runs errored), waits until they are gone,
and raises `StudyInterrupted` saying how far the study got: nothing is written after it.
Workers die with a study process killed outright (SIGKILL) by the kernel's parent-death
signal on Linux, elsewhere within a second by polling. A store that fails (a full disk)
stops the study once, with one message, instead of failing each run in turn.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import Error
from .config import Study, study_from_toml
from .errors import StoreError
from .identity import StudyChangedError, compare_studies, removed_added, study_identity
from .loop import RunConfig, RunResult, run_optimization
from .store import Store, StoreLock, hold_worker_lock

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from .loop import Evaluation

__all__ = ["run_study", "EXECUTORS", "register_study", "execute_run", "single_thread",
           "worker_threads", "stored_identity", "compare_identities",
           "StudyInterrupted", "describe_error"]


class StudyInterrupted(KeyboardInterrupt):
    """A study stopped by Ctrl-C: its message says how far it got and how to resume."""

EXECUTORS = ("local", "ray", "inline")  # inline: serial, in this process (plug-ins
# registered from code, debugging)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_RETRIES = 2  # a run whose worker dies is tried twice more, then marked failed


def single_thread() -> None:
    """One BLAS and torch thread in this process: parallelism is across runs. The
    environment variables reach processes started from here (before they import
    numpy); threadpoolctl limits the BLAS this process has already loaded."""
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - a core dependency
        pass
    torch = sys.modules.get("torch")  # imported later, it reads OMP_NUM_THREADS (set above);
    if torch is not None:  # importing it here cost every command line run ~5 s of start-up
        torch.set_num_threads(1)


def _die_with_parent(parent: int) -> None:
    """The kernel kills this process when its parent dies (Linux's parent-death signal:
    at once, where the poll below left 2-3 s of orphaned writes after a SIGKILL)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)


def _worker_init(parent: int, db: str) -> None:
    """Pool initializer: one thread, the workers' lock, and an end with the parent.

    Killed by a signal that only reaches it (``kill PID``, a scheduler's SIGTERM), the
    study process leaves its pool's workers running: they went on writing their runs
    into the store, even under a study resumed on the same database (seen). The kernel's
    parent-death signal ends them on Linux; elsewhere a daemon thread polls the parent
    once a second. SIGINT is the study process's to handle: it stops the workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    single_thread()
    hold_worker_lock(db)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="stlopt-exit-with-parent", daemon=True).start()


def worker_threads() -> dict[str, int]:
    """The thread counts a process runs with (BLAS pools and torch): what a study's
    worker reports, so a test can check that the limit holds where the work is done."""
    import numpy as np
    from threadpoolctl import threadpool_info

    np.ones(2) @ np.ones(2)  # load the BLAS
    out = {f"{i['internal_api']}": int(i["num_threads"]) for i in threadpool_info()}
    try:
        import torch

        out["torch"] = torch.get_num_threads()
    except ImportError:
        pass
    return out


def describe_error(exc: BaseException) -> str:
    """One line for an error: an stlopt error's message; for another exception, its
    type, message and where it was raised, blamed on the user's code (a simulator, a
    plug-in) when it was raised outside stlopt, else reported as an internal error."""
    if isinstance(exc, Error):
        return str(exc)
    frame = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" at {Path(frame[0].filename).name}:{frame[0].lineno}" if frame else ""
    ours = Path(__file__).resolve().parents[1]  # src/stlopt
    if frame and ours not in Path(frame[0].filename).resolve().parents:
        # raised by the user's code (a simulator, a plug-in), not by stlopt; a note
        # (``in environment 'NAME'``) says whose
        whose = "".join(f"{n}: " for n in getattr(exc, "__notes__", ())
                        if isinstance(n, str) and n.startswith("in "))
        return f"{whose}{type(exc).__name__} raised outside stlopt: {exc}{where}"
    return f"internal error {type(exc).__name__}: {exc}{where} (please report it)"


def execute_run(store: Store, run_id: int, spec: RunConfig,
                on_evaluation: Callable[[Evaluation], None] | None = None,
                threads: int = 1) -> RunResult:
    """Carry out (or resume) one registered run into the store: the one function the
    study workers and ``stlopt optimize --db`` share. An error marks the run failed
    with its message; an interrupt leaves it resumable."""
    done = store.evaluations(run_id)

    def seen(ev: Evaluation) -> None:
        store.add(run_id, ev)
        if on_evaluation is not None:
            on_evaluation(ev)

    try:
        result = run_optimization(spec, on_evaluation=seen, done=done, threads=threads)
    except (KeyboardInterrupt, SystemExit, StoreError):
        raise  # the run stays resumable: a failed store (a full disk) is not its fault
    except BaseException as exc:
        with contextlib.suppress(Error):
            store.finish(run_id, error=describe_error(exc))
        raise
    store.finish(run_id, stop=result.stop)
    return result


_DONE, _FAILED, _STORE = "done", "failed", "store"  # how a worker's run ended


def _execute(db: str, study_text: str, source: str, base: str | None, name: str,
             key: str) -> tuple[str, str]:
    """One run in a worker: ``(_DONE, "")``, ``(_FAILED, error text)`` (also stored),
    or ``(_STORE, message)`` when the store failed (the study stops)."""
    study = study_from_toml(study_text, source=source, base=None if base is None else Path(base))
    study = study if study.name == name else study.renamed(name)
    spec = dict(study.runs())[key]
    try:
        store = Store(db)
    except StoreError as exc:
        return _STORE, str(exc)
    try:
        sid = store.study_id(study.name)
        execute_run(store, store.register_run(sid, key, spec), spec)
        return _DONE, ""
    except StoreError as exc:
        return _STORE, str(exc)
    except Exception as exc:  # recorded in the store by execute_run where it could be
        return _FAILED, f"{key}: {describe_error(exc)}"
    finally:
        store.close()


def stored_identity(study: Study) -> dict[str, object]:
    """The identity a study is stored with: `identity.study_identity` for a study of one
    task (unchanged since before studies could list tasks); for one that lists tasks,
    each task's by name, ``{"tasks": {name: study_identity of the study on it}}``."""
    if not study.multi:
        return study_identity(study)
    return {"tasks": {s.task.name: study_identity(s) for s in study.per_task()}}


def compare_identities(old: dict[str, object], new: dict[str, object]
                       ) -> tuple[list[str], list[str]]:
    """(changes, additions) of ``new`` against the stored ``old``, as
    `identity.compare_studies`; for studies that list tasks, an added task is an
    addition and a removed one a change, and what changed alike for every task is
    said once."""
    if ("tasks" in old) != ("tasks" in new):
        was, now = (("lists tasks (`tasks = [...]`)", "has one (`task = ...`)") if "tasks" in old
                    else ("has one task (`task = ...`)", "lists tasks (`tasks = [...]`)"))
        return [f"tasks: the stored study {was}, this one {now}; their runs are named "
                "differently (TASK/metric/optimizer/seed=N when a study lists tasks)"], []
    if "tasks" not in new:
        return compare_studies(old, new)
    before, after = old["tasks"], new["tasks"]
    common = [n for n in after if n in before]
    per = {n: compare_studies(before[n], after[n]) for n in common}
    changes: list[str] = []
    first = per[common[0]][0] if common else []
    if all(per[n][0] == first for n in common):
        changes += first
    else:
        for n in common:
            if per[n][0]:
                changes += [f"task {n}:", *(f"  {c}" for c in per[n][0])]
    additions = list(dict.fromkeys(a for n in common for a in per[n][1]))
    removed, added = removed_added(before, after, "tasks")
    return changes + removed, additions + added


def register_study(store: Store, study: Study, *, extend: bool = False) -> int:
    """The study's id, created if new; a stored study of that name must have the same
    configuration (``extend``: or the same plus seeds, metrics, optimizers or tasks)."""
    identity = stored_identity(study)
    config = {"identity": identity, "study_toml": study.source_text}
    found = store.find_study(study.name)
    if found is None:
        return store.create_study(study.name, config)
    sid, stored = found
    old = stored.get("identity") if isinstance(stored, dict) else None
    if not isinstance(old, dict):
        raise StudyChangedError(f"{store.path}: study {study.name!r} has no recorded "
                                "configuration; run it under another name or database")
    changes, additions = compare_identities(old, identity)
    if changes or (additions and not extend):
        lines = [*(f"  {c}" for c in changes), *(f"  {a}  (allowed with --extend)"
                                                 for a in additions)]
        advice = ("run the changed study under a new name (--name NEW, or [study] name in "
                  "the file) or into another --db")
        if not changes:
            advice = "re-run with --extend to add them to the study, or " + advice
        raise StudyChangedError(
            f"{store.path}: study {study.name!r} is stored with another configuration:\n"
            + "\n".join(lines) + f"\nits stored runs would be mixed with new ones: {advice}")
    if additions:
        store.set_study_config(sid, config)
    return sid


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
    extend: bool = False,
    on_progress: Callable[[int, int, int, int], None] | None = None,
) -> dict[str, object]:
    """Run (or resume) every run of ``study`` into the store at ``db``."""
    if executor not in EXECUTORS:
        raise Error(f"unknown executor {executor!r}; executors: {', '.join(EXECUTORS)}")
    db = str(db)
    grid = study.runs()
    if not grid:
        cells = ", ".join(f"{m} on {t}" for t, m in study.skipped())
        raise Error(f"study {study.name!r} has no run to do: every cell is one its metric cannot "
                    f"evaluate ({cells}; docs/semantics.md says which formulas each metric "
                    "takes)")
    lock = StoreLock(db)
    store = Store(db)  # checks the file before the lock file is made beside it
    try:
        lock.acquire()
        sid = register_study(store, study, extend=extend)
        for key, spec in grid:
            store.register_run(sid, key, spec)
        states = {r["key"]: r["state"] for r in store.runs(sid)}
        pending = [key for key, _ in grid if states.get(key) != "done"]
        total_evals = len(grid) * study.budget
        start = time.perf_counter()
        bar = _bar(total_evals, progress)
        args = (study.source_text, source, None if base is None else str(base), study.name)

        def poll() -> None:
            n_eval, n_done = store.progress(sid)
            bar.n = n_eval
            bar.set_postfix_str(f"runs {n_done}/{len(grid)}")
            bar.refresh()
            if on_progress is not None:
                on_progress(n_eval, total_evals, n_done, len(grid))

        try:
            if executor == "local":
                errors = _local(db, args, pending, workers, poll, store, sid)
            elif executor == "inline":
                errors = _inline(store, dict(grid), pending, sid, poll)
            else:
                errors = _ray(db, args, pending, address, poll)
            poll()
        except KeyboardInterrupt:
            bar.close()
            n_eval, n_done = store.progress(sid)
            raise StudyInterrupted(
                f"study {study.name!r} interrupted: {n_eval} of {total_evals} evaluations "
                f"stored, {n_done} of {len(grid)} runs finished, nothing runs or is "
                f"written any more; run the same study on {db} again to resume where it "
                "stopped") from None
        finally:
            bar.close()
    finally:
        store.close()
        lock.release()
    return {"study": study.name, "db": db, "runs": len(grid), "resumed_from": len(grid) -
            len(pending), "failed": errors, "wall_time": time.perf_counter() - start,
            "skipped": [{"task": t, "metric": m} for t, m in study.skipped()]}


def _bar(total: int, enabled: bool) -> tqdm:
    from tqdm import tqdm

    return tqdm(total=total, unit="eval", desc="study", file=sys.stderr, disable=not enabled,
                dynamic_ncols=True)


def _local(db: str, args: tuple[object, ...], keys: list[str], workers: int,
           poll: Callable[[], None], store: Store, sid: int) -> list[str]:
    import concurrent.futures as cf
    import multiprocessing as mp
    from concurrent.futures.process import BrokenProcessPool

    errors: list[str] = []
    crashes: dict[str, int] = {}
    ctx = mp.get_context("spawn")  # no inherited torch / BLAS state
    single_thread()  # the variables reach the workers before they import numpy
    todo = list(keys)
    while todo:
        lost: list[str] = []
        started: set[str] = set()  # in a worker (or next in its queue) when the pool broke
        with cf.ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx,
                                    initializer=_worker_init,
                                    initargs=(os.getpid(), db)) as pool:
            try:
                with _sigint_ignored():  # inherited: a worker starting is not interrupted
                    futures = {pool.submit(_execute, db, *args, key): key for key in todo}
                remaining = set(futures)
                while remaining:
                    finished, remaining = cf.wait(remaining, timeout=0.5)
                    started |= {futures[f] for f in remaining if f.running()}
                    for fut in finished:
                        try:
                            status, text = fut.result()
                        except BrokenProcessPool:
                            lost.append(futures[fut])
                            continue
                        if status == _STORE:  # the disk is full, say: every run would fail
                            raise StoreError(text)
                        if status == _FAILED:
                            errors.append(text)
                    poll()
            except BaseException:
                _stop_pool(pool)
                raise
        todo = []
        for key in lost:
            crashes[key] = crashes.get(key, 0) + (key in started)
            if crashes[key] > _RETRIES:
                message = (f"the worker process died while running it (killed, or out of "
                           f"memory), {crashes[key]} times")
                _mark_failed(store, sid, key, message)
                errors.append(f"{key}: {message}")
            else:
                todo.append(key)
        if todo:
            print(f"stlopt study: a worker process died; {len(todo)} unfinished run(s) "
                  "restart from their stored evaluations", file=sys.stderr)
    return errors


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the pool starts its workers (the pool starts them when
    work is submitted): an ignored signal stays ignored across exec, so a Ctrl-C to the
    process group while a worker boots (before its initializer ignores SIGINT) cannot
    print a KeyboardInterrupt traceback from it. A Ctrl-C in these milliseconds is
    lost; the next one stops the study."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's workers now and wait until they are gone: a stopped study writes
    nothing more (its in-flight evaluations are lost; every committed one is kept).
    A second Ctrl-C meanwhile is ignored, so that the stop completes."""
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for proc in procs:
            with contextlib.suppress(OSError, ValueError):
                proc.kill()
        for proc in procs:
            with contextlib.suppress(OSError, ValueError, AssertionError):
                proc.join(5.0)
        pool.shutdown(wait=False, cancel_futures=True)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def _inline(store: Store, grid: dict[str, RunConfig], keys: list[str], sid: int,
            poll: Callable[[], None]) -> list[str]:
    """Every run in this process, one after the other: what sees metrics, optimisers
    and environments registered from code (spawned workers import only stlopt)."""
    errors = []
    for key in keys:
        try:
            execute_run(store, store.register_run(sid, key, grid[key]), grid[key],
                        on_evaluation=lambda ev: poll())
        except StoreError:
            raise  # every further run would fail alike: stop once
        except Exception as exc:  # recorded in the store by execute_run
            errors.append(f"{key}: {describe_error(exc)}")
    return errors


def _mark_failed(store: Store, sid: int, key: str, message: str) -> None:
    for run in store.runs(sid):
        if run["key"] == key and run["state"] == "running":
            store.finish(run["id"], error=message)


def _ray(db: str, args: tuple[object, ...], keys: list[str], address: str | None,
         poll: Callable[[], None]) -> list[str]:
    try:
        import ray
    except ImportError:
        raise Error("--executor ray needs Ray: install the 'dist' extra "
                    "(pip install 'stlopt[dist]')") from None
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1)(_ray_execute)
    refs = [task.remote(db, *args, key) for key in keys]
    errors = []
    try:
        while refs:
            ready, refs = ray.wait(refs, timeout=0.5)
            for status, text in ray.get(ready):
                if status == _STORE:
                    raise StoreError(text)
                if status == _FAILED:
                    errors.append(text)
            poll()
    except BaseException:
        for ref in refs:  # the runs still going: stopped, as the pool's workers are
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    return errors


def _ray_execute(db: str, study_text: str, source: str, base: str | None, name: str,
                 key: str) -> tuple[str, str]:
    single_thread()
    return _execute(db, study_text, source, base, name, key)
