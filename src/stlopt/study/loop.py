"""A run: one optimiser on one task, environment and metric, with a seed and a budget.

The optimiser maximises the chosen metric; satisfaction is judged by the Boolean
semantics, never by the metric's sign. Every evaluation records the unit-box point,
the physical parameters, the optimised value, the value under every metric, whether
the specification holds, the trace (compressed) and its wall time. The same seed
gives the same evaluations: the optimiser is seeded, and execution noise for
evaluation i is drawn from a seed derived from (run seed, i).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import Error
from ..optim import OPTIMIZERS, make_optimizer
from ..optim.auto import Choice
from ..scoring import score
from ..semantics import METRICS, robustness
from ..tasks import Task
from ..trace import Trace
from .codec import decode_trace, encode_trace
from .outcome import first_success, success_rate

if TYPE_CHECKING:
    from ..optim.base import Optimizer
    from ..semantics.backend import Array
    from ..tasks.task import TaskEnv

__all__ = ["RunConfig", "RunSpec", "Evaluation", "RunResult", "run_optimization", "encode_trace",
           "decode_trace", "success_rate", "first_success", "RunError", "check_seed",
           "resolve_optimizer", "check_config"]


class RunError(Error, ValueError):
    """A run that cannot be carried out as specified (say, gradients on the Panda)."""


@dataclass(frozen=True)
class RunConfig:
    """What one run is: task, metric, optimiser, seed, budget (and the environment,
    metric parameters and optimiser options); `identity.run_config` makes it canonical."""

    task: Task
    metric: str
    optimizer: str
    seed: int
    budget: int
    env: str | None = None
    metric_params: Mapping[str, object] = field(default_factory=dict)
    options: Mapping[str, object] = field(default_factory=dict)

    @property
    def env_name(self) -> str:
        return self.env or self.task.environment

    def params_for(self, metric: str) -> dict[str, object]:
        """Task defaults overlaid with the run's own (for the optimised metric)."""
        info = METRICS[metric]
        out = info.current_names(self.task.metric_params.get(metric, {}))
        if metric == self.metric:
            out.update(info.current_names(self.metric_params))
        return out


@dataclass(frozen=True)
class Evaluation:
    index: int  # 0-based
    x: np.ndarray  # unit box
    params: np.ndarray  # physical
    value: float  # the optimised metric
    values: dict[str, float | None]  # every metric (None where it cannot score), and
    # "agm_clipped": predicate values AGM clipped to [-1, 1] (when any)
    satisfied: bool
    wall_time: float
    trace: bytes  # encode_trace


@dataclass
class RunResult:
    config: RunConfig
    evaluations: list[Evaluation]
    wall_time: float = 0.0
    stop: dict[str, object] = field(default_factory=dict)

    @property
    def spec(self) -> RunConfig:
        """The old name of `config` (a "spec" is a specification everywhere else)."""
        import warnings

        warnings.warn("RunResult.spec is now RunResult.config", DeprecationWarning,
                      stacklevel=2)
        return self.config

    @property
    def best(self) -> Evaluation:
        return max(self.evaluations, key=lambda e: e.value)

    @property
    def best_params(self) -> dict[str, float]:
        """The best evaluation's parameters, by name."""
        return dict(zip(self.config.task.param_names, map(float, self.best.params),
                        strict=True))

    @property
    def success_rate(self) -> float:
        return success_rate([e.satisfied for e in self.evaluations])

    @property
    def first_success(self) -> int | None:
        return first_success([e.satisfied for e in self.evaluations])


MAX_SEED = 2**31 - 1


def check_seed(seed: object) -> int:
    """Seeds are integers in [0, 2^31 - 1] for every optimiser alike (pycma accepted
    negative seeds that BO and random search refused)."""
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) \
            or not 0 <= int(seed) <= MAX_SEED:
        raise RunError(f"a seed must be an integer from 0 to {MAX_SEED}, got {seed!r}")
    return int(seed)


def _simulate_ahead(env: TaskEnv, task: Task, X: np.ndarray, first: int, n_replay: int,
                    seed: int, threads: int, needs_gradient: bool) -> dict[int, Trace]:
    """The traces of the batch's points not replayed, simulated on ``threads`` threads
    (empty when there is nothing to run concurrently)."""
    fresh = [(first + k, x) for k, x in enumerate(X) if first + k >= n_replay]
    if threads <= 1 or len(fresh) <= 1 or needs_gradient:
        return {}
    from concurrent.futures import ThreadPoolExecutor

    def one(item: tuple[int, np.ndarray]) -> Trace:
        i, x = item
        return env.run(task.from_unit(x), seed=_noise_seed(seed, i))

    with ThreadPoolExecutor(min(threads, len(fresh))) as pool:
        return dict(zip((i for i, _ in fresh), pool.map(one, fresh), strict=True))


def _noise_seed(seed: int, index: int) -> int:
    return (seed * 1_000_003 + index) % (2**32)


def resolve_optimizer(spec: RunConfig) -> tuple[str, dict[str, object], Choice | None]:
    """The algorithm a run uses and its options: the named one, or what ``auto``
    chooses from the run (a pure function of its configuration, so a resumed run
    chooses the same) with the choice to store beside the run."""
    info = OPTIMIZERS[spec.optimizer]
    if not info.chooses:
        return spec.optimizer, dict(spec.options), None
    if spec.options:
        raise RunError(f"optimizer {spec.optimizer!r} takes no options (it chooses them); "
                       f"name the optimizer to set {', '.join(sorted(spec.options))}")
    from ..optim.auto import choose

    c = choose(dim=spec.task.dim, budget=spec.budget, metric=spec.metric,
               differentiable=spec.task.env_info(spec.env_name).differentiable)
    return c.optimizer, dict(c.options), c


def check_config(spec: RunConfig) -> None:
    """What a run would refuse, refused before any work (the CLI checks before its bar)."""
    check_seed(spec.seed)
    METRICS[spec.metric].resolve_params(spec.params_for(spec.metric))
    if not isinstance(spec.budget, int) or isinstance(spec.budget, bool):
        raise RunError(f"the budget must be an integer number of evaluations, got "
                       f"{spec.budget!r}")
    if spec.budget < 1:
        raise RunError(f"the budget must be at least 1 evaluation, got {spec.budget}")
    name, options, _ = resolve_optimizer(spec)
    info = OPTIMIZERS[name]
    info.resolve_options(options)
    if info.needs_gradient:
        able = METRICS.differentiable()
        if spec.metric not in able:
            raise RunError(f"optimizer {name!r} needs a metric with gradients "
                           f"({', '.join(able)}); {spec.metric!r} has none")
        from ..envs import ENVIRONMENTS

        if not spec.task.env_info(spec.env_name).differentiable:
            able = [n for n, e in ENVIRONMENTS.items() if e.differentiable]
            raise RunError(f"optimizer {name!r} needs a differentiable environment "
                           f"({', '.join(able)}); {spec.env_name!r} has no gradients")


def _score(spec: RunConfig, trace: Trace) -> tuple[float, dict[str, float | None], bool]:
    """The optimised value, the stored values under every metric, and satisfaction."""
    scores = score(spec.task.formula, trace, {m: spec.params_for(m) for m in METRICS})
    value = scores.values[spec.metric]
    if value is None:  # the optimised metric must score: raise its own error
        robustness(spec.task.formula, trace, spec.metric, **spec.params_for(spec.metric))
    return float(value), scores.record(), scores.satisfied


def run_optimization(
    spec: RunConfig,
    *,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    done: list[Evaluation] | None = None,
    threads: int = 1,
) -> RunResult:
    """Carry out ``spec``; ``on_evaluation`` sees each evaluation as it completes (the
    store commits it there). ``done`` replays evaluations already made (a resumed run):
    they are told to the optimiser again instead of being recomputed, so the run
    continues exactly where it stopped. ``threads`` > 1 simulates the points of one
    ``ask_batch`` concurrently (it pays for a simulator whose time is spent outside
    Python's GIL); each evaluation keeps its own noise seed, so the results do not
    depend on it."""
    check_config(spec)
    with one_thread():
        return _run(spec, on_evaluation, list(done or []), threads)


def _run(spec: RunConfig, on_evaluation: Callable[[Evaluation], None] | None,
         replay: list[Evaluation], threads: int) -> RunResult:
    task = spec.task
    name, options, choice = resolve_optimizer(spec)
    info = OPTIMIZERS[name]
    env = task.make_env(spec.env_name)
    opt = make_optimizer(name, task.dim, seed=spec.seed, x0=task.to_unit(task.nominal),
                         **options)
    parts = _Parts(spec) if info.needs_parts else None
    if parts is not None:
        opt.compose(parts.combine)
    traces = _Traces(spec, opt) if info.needs_trace else None
    evaluations: list[Evaluation] = []
    start = time.perf_counter()
    while len(evaluations) < spec.budget:
        X = opt.ask_batch()[: spec.budget - len(evaluations)]
        first = len(evaluations)
        sims = _simulate_ahead(env, task, X, first, len(replay), spec.seed, threads,
                               info.needs_gradient)
        for x in X:
            i = len(evaluations)
            if i < len(replay):
                ev = replay[i]
                if ev.x.shape != np.shape(x) or ev.params.shape != np.shape(x):
                    raise RunError(f"resume: stored evaluation {i + 1} is damaged (it has "
                                   f"{ev.x.size} coordinates, the task {np.size(x)})")
                if not np.allclose(ev.x, x, rtol=0, atol=1e-12):
                    raise RunError(f"resume: evaluation {i + 1} of the stored run does not "
                                   "match what the optimiser asks now (different code or "
                                   "settings?); start a fresh run")
                if info.needs_gradient:
                    opt.tell(x, ev.value,
                             grad=_gradient(spec, env, x, _noise_seed(spec.seed, i))[1])
                elif parts is not None:
                    opt.tell(x, ev.value, parts=parts.stored(ev, i))
                elif traces is not None:
                    opt.tell(x, ev.value, trace=traces.stored(ev, i))
                else:
                    opt.tell(x, ev.value)
                evaluations.append(ev)
                continue
            t0 = time.perf_counter()
            params = task.from_unit(x)
            grad = None
            if info.needs_gradient:
                trace, grad = _gradient(spec, env, x, seed=_noise_seed(spec.seed, i))
            elif i in sims:
                trace = sims[i]
            else:
                trace = env.run(params, seed=_noise_seed(spec.seed, i))
            value, values, sat = _score(spec, trace)
            if not math.isfinite(value) or (grad is not None and not np.all(np.isfinite(grad))):
                what = f"value {value}" if not math.isfinite(value) else "gradient"
                at = dict(zip(task.param_names, params.round(6).tolist(), strict=True))
                raise RunError(f"evaluation {i + 1}: the {spec.metric} robustness gave a "
                               f"non-finite {what} at parameters {at}; an optimiser "
                               "cannot use it")
            told = parts(trace, value, i) if parts is not None else None
            if told is not None:  # the parts as scored (the stored trace keeps float64 too)
                values.update(parts.record(told))
            encoded = encode_trace(trace)
            ev = Evaluation(i, np.asarray(x, dtype=float), params, value, values, sat,
                            time.perf_counter() - t0, encoded)
            if told is not None:
                opt.tell(x, value, parts=told)
            elif traces is not None:  # told what is stored, so that a resume is exact
                opt.tell(x, value, trace=traces.stored(ev, i))
            else:
                opt.tell(x, value, grad=grad)
            evaluations.append(ev)
            if on_evaluation is not None:
                on_evaluation(ev)
    notes = opt.stop()
    if choice is not None:
        notes = {"auto": choice.record(), **notes}
    return RunResult(spec, evaluations, time.perf_counter() - start, notes)


@contextmanager
def one_thread() -> Iterator[None]:
    """One BLAS and torch thread for the run: a GP fit's floating-point sums depend on
    how BLAS splits them, so a seeded run gives the same evaluations from Python, the
    command line and a study worker only on one thread (and multi-threaded BLAS on
    60 x 60 matrices is slower anyway: two spinning OpenBLAS threads made a 30 x 30
    Cholesky solve 100 times slower on a loaded 2-core machine). threadpoolctl limits
    only the libraries already loaded, so SciPy's BLAS is loaded first. The caller's
    settings are restored after."""
    import scipy.linalg  # noqa: F401 - its own OpenBLAS: loaded now, or the limit misses it
    from threadpoolctl import threadpool_limits

    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else None
    if torch is not None:
        torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        if torch is not None and before is not None:
            torch.set_num_threads(before)


class _Parts:
    """The sub-formulas' values of each evaluation, for optimisers that model them
    (composite BO), and the metric's AND / OR that composes them again."""

    def __init__(self, spec: RunConfig) -> None:
        from ..semantics.evaluator import combine_parts, parts_of

        self.spec = spec
        self.params = spec.params_for(spec.metric)
        self.op = parts_of(spec.task.formula, spec.metric, **self.params)
        self.combine_parts = combine_parts

    def combine(self, Z: Array) -> Array:
        """The metric's composition over the last axis of ``Z`` (samples of the parts)."""
        if self.op is None:
            return Z[..., 0]
        parts = [Z[..., k] for k in range(Z.shape[-1])]
        return self.combine_parts(self.spec.metric, self.op, parts, **self.params)

    def record(self, parts: list[float]) -> dict[str, float]:
        """The stored form, beside the values: ``METRIC_part0``, ``METRIC_part1``, ..."""
        return {f"{self.spec.metric}_part{i}": v for i, v in enumerate(parts)}

    def stored(self, ev: Evaluation, index: int) -> list[float]:
        """The parts a stored evaluation was told (a resumed run replays them)."""
        prefix = f"{self.spec.metric}_part"
        keys = sorted((k for k in ev.values if k.startswith(prefix)),
                      key=lambda k: int(k[len(prefix):]))
        if not keys:
            raise RunError(f"resume: stored evaluation {index + 1} has no sub-formula values "
                           "(made by another optimiser?); start a fresh run")
        return [float(ev.values[k]) for k in keys]

    def __call__(self, trace: Trace, value: float, index: int) -> list[float]:
        from ..semantics.evaluator import robustness_parts

        op, values = robustness_parts(self.spec.task.formula, trace, self.spec.metric,
                                      **self.params)
        out = [float(v) for v in values]
        if not all(math.isfinite(v) for v in out):
            raise RunError(f"evaluation {index + 1}: a sub-formula's {self.spec.metric} value "
                           f"is not finite ({out}); composite BO cannot model it")
        back = float(self.combine_parts(self.spec.metric, op, [np.float64(v) for v in out],
                                        **self.params))
        if not math.isclose(back, value, rel_tol=1e-9, abs_tol=1e-12):
            raise RunError(f"evaluation {index + 1}: the {self.spec.metric} AND / OR of the "
                           f"parts ({back!r}) is not the formula's value ({value!r})")
        return out


class _Traces:
    """Each evaluation's trace for optimisers that model it (trace composite BO), and
    the known function of the trace they compose: the run's formula and metric."""

    def __init__(self, spec: RunConfig, opt: Optimizer) -> None:  # one with needs_trace
        self.spec, self.opt, self.composed = spec, opt, False

    def stored(self, ev: Evaluation, index: int) -> Trace:
        """The trace as the store keeps it (a resumed run is told the same)."""
        try:
            trace = decode_trace(ev.trace)
        except Exception as exc:
            raise RunError(f"resume: the stored trace of evaluation {index + 1} cannot be "
                           f"read ({exc}); start a fresh run") from None
        if not self.composed:
            from ..optim.trace_objective import TraceObjective

            self.opt.compose_trace(TraceObjective(
                self.spec.task.formula, self.spec.metric,
                self.spec.params_for(self.spec.metric), trace,
                bounds=self.spec.task.channel_bounds))
            self.composed = True
        return trace


def _gradient(spec: RunConfig, env: TaskEnv, x: np.ndarray, seed: int | None
              ) -> tuple[Trace, np.ndarray]:
    try:
        import torch
    except ModuleNotFoundError as exc:  # stlopt.optimize too, not only the CLI, names it
        from ..extras import missing_extra

        raise missing_extra(exc, f"optimizer {spec.optimizer!r}") from None

    task = spec.task
    xt = torch.tensor(x, dtype=torch.float64, requires_grad=True)
    lower = torch.tensor(task.lower)
    upper = torch.tensor(task.upper)
    trace = env.run(lower + xt * (upper - lower), seed=seed)
    value = robustness(task.formula, trace, spec.metric, **spec.params_for(spec.metric))
    value.backward()
    grad = xt.grad.detach().numpy().copy()
    detached = Trace.from_arrays(dt=trace.dt, bounds=trace.bounds,
                                 **{k: v.detach().numpy() for k, v in trace.channels.items()})
    return detached, grad


RunSpec = RunConfig  # the name before 0.2, kept as an alias
