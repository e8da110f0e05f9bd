"""`check_optimizer`: the contracts every optimiser is held to, through the run loop.

Each check runs the optimiser as a study does (`stlopt.study.loop.run_optimization`):
on a cheap packaged task (``reach-stay``: 6 parameters, the planar environment),
with a small budget, so that what the run loop gives an optimiser its registry entry
asks for (gradients, sub-formula values, traces; ``auto`` chooses) is what it gets.

- ``declared``: what the class says it needs (``needs_gradient``, ``needs_parts``,
  ``needs_trace`` attributes, where it has them) is what its entry declares: the run loop
  reads the entry only, so a capability declared on the class alone is never served.
- ``box``: every point it asks is a finite vector of ``[0, 1]^d`` (the shape of the
  task's parameters); `ask_batch` gives at least one.
- ``seeded``: two runs with one seed ask the same points and get the same values; a
  different seed asks different points (unless the entry declares it ``seeded=False``:
  deterministic from the start point, like Adam).
- ``resume``: a run killed after some evaluations (its stored evaluations replayed by
  ``run_optimization(done=...)``, as `stlopt study` resumes) asks the uninterrupted
  run's points and gets its values.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ..errors import Error
from ..extras import MissingExtraError
from ..optim import OPTIMIZERS, OptimizerInfo
from ._contract import NotApplicable, Report, fail, registered, run_suite

__all__ = ["check_optimizer", "OPTIMIZER_CHECKS", "TASK", "METRIC"]

TASK = "reach-stay"  # packaged: 6 parameters, planar (batched, differentiable)
METRIC = "space"  # differentiable, so gradient optimisers run too


class _Killed(BaseException):
    """Stops a run mid-way, as a kill would (not an Exception: nothing catches it)."""


class _Optimizer:
    def __init__(self, info: OptimizerInfo, task: Any, metric: str, budget: int, seed: int,
                 options: Mapping[str, Any]) -> None:
        self.info, self.name, self.budget, self.seed = info, info.name, budget, seed
        self.task, self.metric, self.options = task, metric, dict(options)
        self._runs: dict[tuple[int, int], Any] = {}

    def config(self, seed: int, budget: int | None = None) -> Any:
        from ..study.loop import RunConfig

        return RunConfig(self.task, self.metric, self.name, seed=seed,
                         budget=budget or self.budget, options=self.options)

    def run(self, seed: int, **kw: Any) -> Any:
        from ..study.loop import run_optimization

        try:
            return run_optimization(self.config(seed), **kw)
        except MissingExtraError as exc:
            raise NotApplicable(str(exc)) from None
        except Error as exc:
            raise fail(f"the run loop refused or stopped the run: {exc}") from None
        except Exception as exc:  # the plug-in's own error (kept as the cause)
            raise fail(f"the run raised {type(exc).__name__}: {exc}") from exc

    def cached(self, seed: int) -> Any:
        """One uninterrupted run per seed, shared by the checks."""
        if (seed, self.budget) not in self._runs:
            self._runs[seed, self.budget] = self.run(seed)
        return self._runs[seed, self.budget]


def _points(result: Any) -> np.ndarray:
    return np.array([e.x for e in result.evaluations])


CAPABILITIES = ("needs_gradient", "needs_parts", "needs_trace")


def _declared(o: _Optimizer) -> None:
    if o.info.chooses:
        raise NotApplicable("it names no algorithm (the run chooses one)")
    from ..registry import load

    cls = load(o.info.target)
    for cap in CAPABILITIES:
        if hasattr(cls, cap) and bool(getattr(cls, cap)) != bool(getattr(o.info, cap)):
            raise fail(f"the class sets {cap} = {getattr(cls, cap)!r}, its entry "
                       f"{getattr(o.info, cap)!r}: the run loop reads the entry only")


def _box(o: _Optimizer) -> None:
    d = o.task.dim
    for e in o.cached(o.seed).evaluations:
        x = np.asarray(e.x)
        if x.shape != (d,):
            raise fail(f"evaluation {e.index + 1}: asked a point of shape {x.shape}, the task "
                       f"has {d} parameters")
        if not np.all(np.isfinite(x)):
            raise fail(f"evaluation {e.index + 1}: asked a non-finite point {x.tolist()}")
        out = np.maximum(x - 1.0, 0.0) + np.maximum(-x, 0.0)
        if out.max() > 0:
            k = int(np.argmax(out))
            raise fail(f"evaluation {e.index + 1}: coordinate {k} of the asked point is "
                       f"{float(x[k])!r}, outside [0, 1] by {out[k]:.3g}")


def _first_difference(a: np.ndarray, b: np.ndarray) -> int:
    """The index of the first point two runs ask differently (the shorter run's length
    where one is a prefix of the other)."""
    n = min(len(a), len(b))
    return next((i for i in range(n) if not np.array_equal(a[i], b[i])), n)


def _seeded(o: _Optimizer) -> None:
    a = o.cached(o.seed)
    b = o.run(o.seed)
    xa, xb = _points(a), _points(b)
    if xa.shape != xb.shape or not np.array_equal(xa, xb):
        k = _first_difference(xa, xb)
        d = float(np.abs(xa[k] - xb[k]).max()) if k < min(len(xa), len(xb)) else float("nan")
        raise fail(f"two runs with seed {o.seed} ask different points from evaluation {k + 1} "
                   f"on (largest coordinate difference {d:.3g})")
    va, vb = [e.value for e in a.evaluations], [e.value for e in b.evaluations]
    if va != vb:
        raise fail(f"two runs with seed {o.seed} ask the same points but get different values "
                   f"({va} vs {vb}): the environment or metric is not deterministic")
    if not o.info.seeded:
        return
    c = o.cached(o.seed + 1)
    if np.array_equal(xa, _points(c)):
        raise fail(f"seeds {o.seed} and {o.seed + 1} ask the same {len(xa)} points: the seed "
                   "is ignored (an optimiser deterministic by design declares seeded=False "
                   "in its OptimizerInfo)")


def _resume(o: _Optimizer) -> None:
    full = o.cached(o.seed)
    kill_at = max(1, o.budget // 2)
    stored: list[Any] = []

    def keep(ev: Any) -> None:
        stored.append(ev)
        if len(stored) == kill_at:
            raise _Killed

    try:
        o.run(o.seed, on_evaluation=keep)
    except _Killed:
        pass
    else:
        raise fail(f"the run was not stopped after {kill_at} evaluations")
    resumed = o.run(o.seed, done=stored)
    xf, xr = _points(full), _points(resumed)
    if xf.shape != xr.shape or not np.array_equal(xf, xr):
        k = _first_difference(xf, xr)
        raise fail(f"killed after {kill_at} evaluations and resumed, the run asks a different "
                   f"point at evaluation {k + 1} than the uninterrupted run")
    vf, vr = [e.value for e in full.evaluations], [e.value for e in resumed.evaluations]
    if vf != vr:
        raise fail(f"resumed after {kill_at} evaluations, the run gets values {vr}, the "
                   f"uninterrupted one {vf}")


OPTIMIZER_CHECKS = {"declared": _declared, "box": _box, "seeded": _seeded, "resume": _resume}


def check_optimizer(optimizer: str | OptimizerInfo, *, checks: Iterable[str] | None = None,
                    task: Any = None, metric: str = METRIC, budget: int = 8, seed: int = 0,
                    options: Mapping[str, Any] | None = None) -> Report:
    """Run the optimiser contracts (module docstring) on ``optimizer``: a registered name
    or an `OptimizerInfo` (registered for the duration of the check if it is not).
    ``task`` (a `Task` or a packaged task's name; default ``reach-stay``), ``metric``,
    ``budget`` (evaluations per run; the resume check kills a run half-way), ``seed``
    and ``options`` (the optimiser's) make the runs. An optimiser whose extra is not
    installed gets every check "n/a" with the reason. Returns check -> "ok" / "n/a:
    why"; raises `ContractError` (an AssertionError) saying which contract failed."""
    from ..registry import load
    from ..tasks import Task, packaged_task

    info, added = _entry(optimizer)
    try:
        if not info.chooses:
            try:
                load(info.target)
            except MissingExtraError as exc:
                wanted = OPTIMIZER_CHECKS if checks is None else checks
                return {c: f"n/a: {exc}" for c in wanted}
        the_task = task if isinstance(task, Task) else packaged_task(task or TASK)
        o = _Optimizer(info, the_task, metric, budget, seed, options or {})
        return run_suite("optimizer", info.name, OPTIMIZER_CHECKS, checks, o)
    finally:
        if added:
            OPTIMIZERS.unregister(info.name)


def _entry(optimizer: str | OptimizerInfo) -> tuple[OptimizerInfo, bool]:
    return registered(OPTIMIZERS, OptimizerInfo, optimizer, "optimizer")
