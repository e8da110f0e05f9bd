"""A user's Python simulator as an environment: ``stlopt.Task(simulate=fn)``.

`FunctionEnv` wraps ``fn(params: dict) -> trace`` (and an optional batched form) so that
the run loop treats it like a registered environment; `python_task_text` writes the task
file that gives such a task an identity like a file's (the function's name, code and the
values it closes over), so that its runs resume only while the simulator is the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..errors import TaskError
from ..trace import Trace

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..envs.registry import EnvInfo
    from .task import Task

__all__ = ["PYTHON_ENV", "FunctionEnv", "function_env_info", "python_task_text"]

PYTHON_ENV = "python:"  # the environment name of a task made with simulate=


class FunctionEnv:
    """A user's ``simulate(params: dict[str, float])`` as an environment."""

    inputs = "parameters"

    def __init__(self, fn: Callable[..., object], fn_batch: Callable[..., object] | None, *,
                 name: str, names: tuple[str, ...], channels: tuple[str, ...],
                 dt: float | None, bounds: Mapping[str, tuple[float, float]] | None = None
                 ) -> None:
        self.fn, self.fn_batch, self.name, self.names = fn, fn_batch, name, names
        self.channels, self.dt, self.bounds = channels, dt, dict(bounds or {})
        self.where = f"simulate function {name.removeprefix(PYTHON_ENV)}"

    def run(self, params: ArrayLike, seed: int | None = None) -> Trace:
        values = {n: float(v) for n, v in zip(self.names, np.asarray(params, dtype=float),
                                               strict=True)}
        return self._trace(self.fn(values), batched=False)

    def run_batch(self, params: ArrayLike, seed: int | None = None) -> Trace:
        P = np.asarray(params, dtype=float)
        if self.fn_batch is None:
            from ..trace import stack_traces

            return stack_traces([self.run(p, seed) for p in P])
        values = {n: P[:, i] for i, n in enumerate(self.names)}
        tr = self._trace(self.fn_batch(values), batched=True)
        if tr.batch_shape != (P.shape[0],):
            raise TaskError(f"{self.where}: the batched form returned batch shape "
                            f"{tr.batch_shape} for {P.shape[0]} parameter sets")
        return tr

    def _trace(self, out: object, *, batched: bool) -> Trace:
        from ..errors import TraceError

        bounds = self.bounds
        try:
            if isinstance(out, Trace):
                tr = out
            elif isinstance(out, Mapping):
                if "t" in out:
                    tr = Trace.from_dict(out, bounds=bounds)
                elif self.dt is None:
                    raise TaskError(f"{self.where} returned channels without a time entry "
                                    "'t': return {'t': ..., 'x': ...}, a Trace, or give "
                                    "stlopt.Task(..., dt=STEP)")
                else:
                    tr = Trace(dict(out), dt=self.dt, bounds=bounds)
            else:
                raise TaskError(f"{self.where} returned {type(out).__name__}: expected a "
                                "Trace or a dict of channel arrays")
        except TraceError as exc:
            raise TaskError(f"{self.where} returned a bad trace: {exc}") from None
        if not batched and tr.batch_shape:
            raise TaskError(f"{self.where} returned a batch (shape {tr.batch_shape}) for one "
                            "parameter set")
        return tr


def function_env_info(fn: Callable[..., object], fn_batch: Callable[..., object] | None, *,
                      dt: float | None, names: tuple[str, ...], channels: tuple[str, ...]
                      ) -> EnvInfo:
    """The registry-shaped entry of a Python task's simulator (not registered: it
    belongs to its task)."""
    from ..envs.registry import EnvInfo

    if not callable(fn) or (fn_batch is not None and not callable(fn_batch)):
        raise TaskError("simulate= (and simulate_batch=) must be functions of a dict of "
                        "parameter values")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, int | float)
                           or not math.isfinite(dt) or dt <= 0):
        raise TaskError(f"dt must be a finite number of seconds > 0, got {dt!r}")
    name = PYTHON_ENV + _qualified(fn)

    def make(*, bounds: Mapping[str, tuple[float, float]]) -> FunctionEnv:
        return FunctionEnv(fn, fn_batch, name=name, names=names, channels=channels,
                           dt=None if dt is None else float(dt), bounds=bounds)

    return EnvInfo(name, make, f"the Python function {_qualified(fn)}", channels=channels,
                   batched=fn_batch is not None)


def _qualified(fn: Callable[..., object]) -> str:
    module = getattr(fn, "__module__", None) or "?"
    return f"{module}:{getattr(fn, '__qualname__', type(fn).__name__)}"


def python_task_text(task: Task, fn: Callable[..., object],
                 fn_batch: Callable[..., object] | None, dt: float | None,
                 version: str | None = None) -> str:
    """A task file for a Python task, so that its runs have an identity like a file's:
    it names the function and describes what decides its results, its code and the
    values it closes over (`stlopt.study.fingerprint`), one comment line each (a
    refusal to resume shows the line that changed), and reads back (detached from the
    function) for summaries and reports."""
    import json

    from ..study.fingerprint import identity_lines

    if version is not None and (not isinstance(version, str) or not version.strip()
                                or "\n" in version):
        raise TaskError(f"{task.source}: version: expected a one-line name of the "
                        f"simulator's version, got {version!r}")
    q = json.dumps
    lines = [f"# made in Python by stlopt.Task(simulate={_qualified(fn)})",
             *identity_lines(fn, fn_batch, dt, version),
             "[task]", f"name = {q(task.name)}",
             *([f"description = {q(task.description)}"] if task.description else []),
             f"environment = {q(PYTHON_ENV + _qualified(fn))}", f"spec = {q(task.spec)}", "",
             "[parameterization]", f"kind = {q(task.parameterization.kind)}"]
    for n, lo, hi, v in zip(task.param_names, task.lower, task.upper, task.nominal, strict=True):
        lines += ["", "[[parameter]]", f"name = {q(n)}", f"lower = {float(lo)!r}",
                  f"upper = {float(hi)!r}", f"nominal = {float(v)!r}"]
    lines += ["", "[channels]"]
    lines += [f"{q(k)} = [{float(lo)!r}, {float(hi)!r}]"
              for k, (lo, hi) in task.channel_bounds.items()]
    for m, table in task.metric_params.items():
        lines += ["", f"[metrics.{m}]"] + [f"{k} = {q(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"
