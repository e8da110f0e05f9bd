"""stlpy's STL control scenarios: stlopt's optimisers beside stlpy's own solvers, in one run.

    python bench/stlpy_scenarios.py [--scenarios reach-avoid,either-or,..] [--starts 20]
        [--optimizers gradient,cbo,bo,cma] [--metrics space,lse,smooth,agm,new]
        [--stlpy scipy,drake-smooth] [--json out.json]

Needs the ``stlpy`` extra (``pip install -e '.[stlpy]'``: stlpy 0.3.0 and drake, whose
wheels include SNOPT); without drake the ``drake-smooth`` rows are skipped with the
reason. stlpy's mixed-integer solvers need Gurobi or a Mosek licence and are not run.

Every scenario is the packaged task pair ``stlpy-NAME`` (one bounded control per input
per step, stlpy's own problem) and ``stlpy-NAME-waypoints`` (a few waypoints tracked under
the same input bound). For each of ``--starts`` random initial guesses (start ``i`` is
``rng(i).uniform`` on the controls' box, the same controls for every solver):

- ``gradient/METRIC``: stlopt's ``gradient`` optimiser (Adam, torch) on the controls task,
  maximising METRIC, from the start's controls;
- ``cbo``, ``bo``, ``cma`` (and any other name given, from `stlopt.optim.OPTIMIZERS`) on
  the waypoint task, maximising ``--bb-metric``, from a random plan (start ``i``);
- ``stlpy-scipy``: stlpy's ``ScipyGradientSolver`` (SLSQP on finite differences of
  minus stlpy's space robustness; stlpy's solver takes no input bounds, so its result
  counts only if it also keeps them), from the start's controls;
- ``stlpy-drake-smooth``: stlpy's ``DrakeSmoothSolver`` (Gilpin's smooth robustness, k = 2,
  SNOPT) with the input bounds added (``AddControlBounds``), its initial guess stlpy's own
  (``normal``) with the controls, states and outputs set to the start's.

No solver gets stlpy's quadratic running cost or its state bounds: all solve the same
problem, the specification under the input bounds. Every result is judged the same way:
its controls rolled out by stlopt's environment, stlopt's space robustness (equal to
stlpy's, tested) > 0 and the input bounds kept. stlopt's optimisers stop at their first
satisfying evaluation (``--no-early-stop``: run the budget); stlpy's solvers run to their
own convergence, so their robustness is an optimum's and stlopt's a first success's.
Time is wall time per solve (stlpy's program set-up, once per scenario, is reported
apart).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import os
import statistics
import sys
import time
import types
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import stlopt
from stlopt.optim import OPTIMIZERS
from stlopt.optim.multistart import multistart_adam, start_point
from stlopt.tasks import packaged_task, packaged_tasks
from stlopt.tasks.stlpy import SCENARIOS

DEFAULT_METRICS = ("space", "lse", "smooth", "agm", "new")


@dataclass
class Row:
    solver: str
    starts: int = 0
    satisfied: int = 0
    outside: int = 0  # results that leave the input bounds (counted as failures)
    rho: list[float] = field(default_factory=list)  # space robustness of each result
    secs: list[float] = field(default_factory=list)  # wall time of each solve
    note: str = ""

    def add(self, rho: float, ok: bool, secs: float) -> None:
        self.starts += 1
        self.outside += int(rho > 0 and not ok)
        self.satisfied += int(ok)
        self.rho.append(float(rho))
        self.secs.append(float(secs))

    def summary(self) -> dict[str, Any]:
        return {"solver": self.solver, "starts": self.starts, "satisfied": self.satisfied,
                "rate": self.satisfied / self.starts if self.starts else None,
                "rho_median": statistics.median(self.rho) if self.rho else None,
                "secs_median": statistics.median(self.secs) if self.secs else None,
                "secs_total": sum(self.secs), "outside_bounds": self.outside,
                "note": self.note}


class _Satisfied(Exception):
    """Raised by the run's callback at the first satisfying evaluation (early stop)."""


def start_unit(i: int, dim: int) -> np.ndarray:
    """Start ``i``: a point of the unit box, the same for every solver of a task (the
    library's multi-start Adam starts there too)."""
    return start_point(i, dim)


def task_from(task: Any, x_unit: np.ndarray) -> Any:
    """``task`` with its nominal parameters at ``x_unit``: the run loop starts every
    optimiser there (Adam's iterate, CMA-ES's mean, bo's first point)."""
    t = copy.copy(task)
    object.__setattr__(t, "nominal", task.from_unit(x_unit))
    return t


def judge(task: Any, params: np.ndarray) -> tuple[float, bool]:
    """Space robustness of ``params`` on the task's environment, and whether it holds
    with the task's bounds kept (1e-6 slack: SNOPT's feasibility tolerance)."""
    inside = bool(np.all(params >= task.lower - 1e-6) and np.all(params <= task.upper + 1e-6))
    tr = task.make_env().run(np.asarray(params, dtype=float))
    rho = float(stlopt.robustness(task.formula, tr, "space"))
    return rho, rho > 0 and inside


def run_stlopt(task: Any, optimizer: str, metric: str, budget: int, i: int,
               early: bool, options: dict[str, Any]) -> tuple[float, bool, float]:
    """One start of an stlopt optimiser: (best space robustness, satisfied, seconds)."""
    t = task_from(task, start_unit(i, task.dim))
    seen: list[Any] = []

    def on_eval(ev: Any) -> None:
        seen.append(ev)
        if early and ev.satisfied:
            raise _Satisfied

    st = time.perf_counter()
    with contextlib.suppress(_Satisfied):
        stlopt.optimize(t, metric=metric, optimizer=optimizer, budget=budget, seed=i,
                        on_evaluation=on_eval, options=options)
    secs = time.perf_counter() - st
    best = max(seen, key=lambda e: (e.satisfied, e.values["space"]))
    rho, ok = judge(task, best.params)
    return rho, ok, secs


def batched_adam(task: Any, metric: str, starts: int, steps: int, lr: float, early: bool
                 ) -> tuple[list[tuple[float, bool]], float]:
    """Every start in one torch batch (`stlopt.optim.multistart.multistart_adam`): each
    start's (space robustness, satisfied) and the batch's wall time."""
    r = multistart_adam(task, metric, starts=starts, steps=steps, lr=lr,
                        stop_at_success=early)
    return [judge(task, p) for p in r.params], r.wall_time


# ---------------------------------------------------------------- stlpy's side
def stlpy_modules() -> tuple[Any, Any]:
    """stlpy's benchmarks and solvers modules. stlpy 0.3.0 imports two pydrake modules
    that the drake releases on PyPI for Python 3.11 (1.51) no longer have:
    ``pydrake.solvers.all`` (its smooth solver's, now plain ``pydrake.solvers``) and
    ``pydrake.solvers.branch_and_bound`` (its MICP solver's, imported by
    ``stlpy.solvers`` whatever is used). The first is aliased, the second stubbed (the
    MICP solver is not run here), so that the smooth solver imports."""
    try:
        import pydrake.solvers
    except ImportError:
        return _import_stlpy()  # stlpy disables its Drake solvers itself
    sys.modules.setdefault("pydrake.solvers.all", pydrake.solvers)
    try:
        import pydrake.solvers.branch_and_bound
    except ImportError:
        stub = types.ModuleType("pydrake.solvers.branch_and_bound")
        stub.MixedIntegerBranchAndBound = None  # type: ignore[attr-defined]
        sys.modules["pydrake.solvers.branch_and_bound"] = stub
    return _import_stlpy()


def _import_stlpy() -> tuple[Any, Any]:
    with contextlib.redirect_stdout(io.StringIO()):  # its import warns about Gurobi
        import stlpy.benchmarks as benchmarks
        import stlpy.solvers as solvers
    return benchmarks, solvers


def stlpy_problem(name: str, benchmarks: Any) -> tuple[Any, Any, np.ndarray, int]:
    s = SCENARIOS[name]
    sc = getattr(benchmarks, s.stlpy_class)(**s.stlpy_args)
    spec = sc.GetSpecification()
    if s.stlpy_class not in ("RandomMultitarget", "NonlinearReachAvoid"):
        spec.simplify()  # as its examples do
    x0 = np.array([*s.start, *([0.0, 0.0] if s.system != "unicycle" else [])])
    return spec, sc.GetSystem(), x0, s.steps


def to_stlpy_u(params: np.ndarray) -> np.ndarray:
    """stlopt's ``ux0, uy0, ux1, ..`` to stlpy's ``m x (T+1)`` controls."""
    return np.asarray(params, dtype=float).reshape(-1, 2).T


def run_scipy(task: Any, problem: tuple, i: int, solvers: Any, maxiter: int
              ) -> tuple[float, bool, float]:
    from scipy.optimize import minimize

    spec, sys_, x0, T = problem
    solver = solvers.ScipyGradientSolver(spec, sys_, x0, T, verbose=False)
    u0 = to_stlpy_u(task.from_unit(start_unit(i, task.dim)))
    st = time.perf_counter()
    # what solver.Solve() does, from this start instead of its fixed seed-0 guess
    res = minimize(solver.cost, u0.flatten(), method=solver.method,
                   options={"maxiter": maxiter})
    secs = time.perf_counter() - st
    u = res.x.reshape(solver.sys.m, solver.T)
    rho, ok = judge(task, u.T.reshape(-1))
    return rho, ok, secs


class DrakeSmooth:
    """stlpy's DrakeSmoothSolver, built once per scenario, solved from many guesses."""

    def __init__(self, task: Any, problem: tuple, solvers: Any) -> None:
        spec, sys_, x0, T = problem
        st = time.perf_counter()
        s = solvers.DrakeSmoothSolver(spec, sys_, x0, T, k=2.0, verbose=False)
        lo = np.array(task.lower[:2])
        hi = np.array(task.upper[:2])
        s.AddControlBounds(lo, hi)
        self.setup = time.perf_counter() - st
        self.s, self.task, self.sys = s, task, sys_

    def solve(self, i: int) -> tuple[float, bool, float]:
        s, task = self.s, self.task
        mp = s.mp
        u0 = to_stlpy_u(task.from_unit(start_unit(i, task.dim)))
        x, y = _rollout(self.sys, s.x0, u0)
        rng = np.random.default_rng(1000 + i)
        guess = rng.normal(size=mp.initial_guess().shape)  # stlpy's kind of guess
        for var, val in ((s.u, u0), (s.x, x), (s.y, y)):
            mp.SetDecisionVariableValueInVector(var, val, guess)
        st = time.perf_counter()
        res = s.solver.Solve(mp, initial_guess=guess)
        secs = time.perf_counter() - st
        u = res.GetSolution(s.u)
        rho, ok = judge(task, u.T.reshape(-1))
        return rho, ok, secs


def _rollout(sys_: Any, x0: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States and outputs of stlpy's system under ``u`` (``m x (T+1)``)."""
    n = u.shape[1]
    x = np.zeros((len(x0), n))
    x[:, 0] = x0
    for t in range(n - 1):
        x[:, t + 1] = sys_.f(x[:, t], u[:, t])
    y = np.stack([sys_.g(x[:, t], u[:, t]) for t in range(n)], axis=1)
    return x, y


# ---------------------------------------------------------------- the run
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--starts", type=int, default=20)
    default_opts = ["gradient", "cbo", "bo", "cma"] + [n for n in ("tbo", "auto")
                                                       if n in OPTIMIZERS]
    ap.add_argument("--optimizers", default=",".join(default_opts))
    ap.add_argument("--metrics", default=",".join(DEFAULT_METRICS),
                    help="metrics of the gradient optimiser")
    ap.add_argument("--batched", default=",".join(DEFAULT_METRICS),
                    help="metrics of the batched multi-start Adam ('' for none)")
    ap.add_argument("--bb-metric", default="space", help="metric of the black-box optimisers")
    ap.add_argument("--gradient-budget", type=int, default=300, help="Adam steps")
    ap.add_argument("--lr", type=float, default=0.05, help="Adam's step on the unit box")
    ap.add_argument("--budget", type=int, default=60, help="black-box evaluations")
    ap.add_argument("--stlpy", default="scipy,drake-smooth")
    ap.add_argument("--scipy-maxiter", type=int, default=100)
    ap.add_argument("--no-early-stop", action="store_true")
    ap.add_argument("--json", default=None, help="write the rows here")
    args = ap.parse_args(argv)

    names = [n for n in args.scenarios.split(",") if n]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenario(s) {', '.join(unknown)}; scenarios: {', '.join(SCENARIOS)}")
    optimizers = [o for o in args.optimizers.split(",") if o]
    bad = [o for o in optimizers if o not in OPTIMIZERS]
    if bad:
        ap.error(f"unknown optimizer(s) {', '.join(bad)}; registered: {', '.join(OPTIMIZERS)}")
    wanted = [w for w in args.stlpy.split(",") if w]
    benchmarks = solvers = None
    why_not: dict[str, str] = {}
    if wanted:
        try:
            benchmarks, solvers = stlpy_modules()
        except ImportError as exc:
            why_not = {w: f"stlpy not importable ({exc}): pip install -e '.[stlpy]'"
                       for w in wanted}
        else:
            if "drake-smooth" in wanted and not hasattr(solvers, "DrakeSmoothSolver"):
                why_not["drake-smooth"] = "drake is not installed"
    early = not args.no_early_stop
    out: dict[str, Any] = {"command": " ".join(sys.argv), "starts": args.starts,
                           "load_before": os.getloadavg(), "scenarios": {}}
    print(f"# {out['command']}\n# load average before: "
          f"{', '.join(f'{v:.2f}' for v in out['load_before'])}; {os.cpu_count()} cores")
    for name in names:
        ctl = packaged_task(f"stlpy-{name}")
        # stepping stones and the door puzzle have no waypoint task (no plan of a few
        # waypoints was found that satisfies them): their black-box rows say so
        wp = (packaged_task(f"stlpy-{name}-waypoints")
              if f"stlpy-{name}-waypoints" in packaged_tasks() else None)
        rows: list[Row] = []
        for metric in (args.batched.split(",") if args.batched else []):
            row = Row(f"batched adam/{metric}")
            res, secs = batched_adam(ctl, metric, args.starts, args.gradient_budget, args.lr,
                                     early)
            for rho, ok in res:
                row.add(rho, ok, secs / args.starts)
            row.note = f"{args.starts} starts in one torch batch: time per start amortised"
            rows.append(row)
            _progress(name, row)
        for opt in optimizers:
            grad = OPTIMIZERS[opt].needs_gradient
            for metric in (args.metrics.split(",") if grad else [args.bb_metric]):
                row = Row(f"{opt}/{metric}" + ("" if grad else " (waypoints)"))
                task = ctl if grad else wp
                if task is None:
                    row.note = SCENARIOS[name].note
                    rows.append(row)
                    continue
                for i in range(args.starts):
                    opts = {"lr": args.lr} if opt == "gradient" else {}
                    row.add(*run_stlopt(task, opt, metric,
                                        args.gradient_budget if grad else args.budget, i,
                                        early, opts))
                rows.append(row)
                _progress(name, row)
        problem = stlpy_problem(name, benchmarks) if benchmarks is not None else None
        for w in wanted:
            row = Row(f"stlpy-{w}")
            if w in why_not:
                row.note = why_not[w]
            elif w == "scipy":
                for i in range(args.starts):
                    row.add(*run_scipy(ctl, problem, i, solvers, args.scipy_maxiter))
                row.note = f"SLSQP, maxiter {args.scipy_maxiter}, no input bounds"
            elif w == "drake-smooth":
                ds = DrakeSmooth(ctl, problem, solvers)
                for i in range(args.starts):
                    row.add(*ds.solve(i))
                row.note = f"{ds.s.solver.solver_id().name()}, set-up {ds.setup:.2f} s"
            else:
                row.note = "unknown stlpy solver (scipy, drake-smooth)"
            rows.append(row)
            _progress(name, row)
        out["scenarios"][name] = [r.summary() for r in rows]
        _table(name, ctl, rows)
    out["load_after"] = os.getloadavg()
    print(f"# load average after: {', '.join(f'{v:.2f}' for v in out['load_after'])}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


def _progress(name: str, row: Row) -> None:
    print(f"  .. {name}: {row.solver} {row.satisfied}/{row.starts}", file=sys.stderr,
          flush=True)


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _table(name: str, task: Any, rows: list[Row]) -> None:
    s = SCENARIOS[name]
    print(f"\n## {name} (stlpy {s.stlpy_class}, T = {s.steps}, {task.dim} controls)\n")
    print("| solver | satisfied | median space robustness | median s / solve | total s | "
          "note |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        d = r.summary()
        sat = f"{d['satisfied']}/{d['starts']}" if d["starts"] else "not run"
        note = r.note + (f"; {r.outside} more satisfy the specification outside the input "
                         "bounds" if r.outside else "")
        print(f"| {r.solver} | {sat} | {_fmt(d['rho_median'], '.3f')} | "
              f"{_fmt(d['secs_median'], '.3f')} | {_fmt(d['secs_total'], '.1f')} | "
              f"{note} |")


if __name__ == "__main__":
    sys.exit(main())
