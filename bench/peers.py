"""stlopt's optimisers beside their peers on the paper task (planar), in one run.

    python bench/peers.py [--seeds 20] [--budget 60] [--jobs 2]

Every row: 60 evaluations per run, seeds 0..N-1, the planar paper task, success =
the specification satisfied (Boolean semantics) by an evaluation's trace.

- stlopt's optimisers and Optuna's samplers (``optuna-tpe``, ``optuna-gp``) run
  through stlopt's own run loop, maximising space robustness (as the peers do);
- PSY-TaLiRo (``psy-taliro``, the ``peers`` extra) runs as its users run it:
  `staliro.staliro` with a `model` that simulates the planar environment for the
  sampled parameters and its RTAMT discrete-time specification of the NEGATED
  formula, so that minimising its robustness (falsifying ``not phi``) maximises the
  robustness of ``phi``; with its two optimisers, uniform random and dual annealing
  (SciPy's, no local search), each with budget and seed set. PSY-TaLiRo samples
  the box from its own start (not the task's nominal parameters), and dual
  annealing may ask a few more than ``budget`` points: only the first ``budget``
  count.
"""

from __future__ import annotations

import argparse
import os
import statistics
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import stlopt
from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import paper_task

OURS = [("random", {}), ("cma", {}), ("cma", {"sigma0": 0.05, "popsize": 4}), ("bo", {}),
        ("cbo", {}), ("optuna-tpe", {}), ("optuna-gp", {})]
TALIRO = ["uniform-random", "dual-annealing"]


def rtamt_negated() -> str:
    """The paper spec, negated, in RTAMT's syntax (sample indices at 100 Hz)."""
    def region(xl: float, xh: float, yl: float, yh: float) -> str:
        return f"((x > {xl}) and (x < {xh}) and (y > {yl}) and (y < {yh}))"

    phi = (f"(eventually[300:400] {region(0.60, 0.70, 0.15, 0.25)}) and "
           f"(eventually[800:1000] {region(0.35, 0.45, -0.05, 0.05)}) and "
           f"(eventually[1300:1500] {region(0.55, 0.65, -0.25, -0.15)})")
    return f"not ({phi})"


def _ours(job: tuple[str, dict, int, int]) -> list[bool]:
    name, options, seed, budget = job
    r = run_optimization(RunConfig(paper_task(), "space", name, seed=seed, budget=budget,
                                   options=options))
    return [e.satisfied for e in r.evaluations]


def _taliro(job: tuple[str, int, int]) -> list[bool]:
    from staliro import TestOptions, model, staliro
    from staliro.models import Trace as TaliroTrace
    from staliro.optimizers import DualAnnealing, UniformRandom
    from staliro.specifications.rtamt import DiscreteNamed

    which, seed, budget = job
    task = paper_task()
    env = task.make_env("planar")
    names = list(task.param_names)
    satisfied: list[bool] = []

    @model
    def planar(inputs):  # type: ignore[no-untyped-def]
        params = np.array([inputs.static[n] for n in names])
        trace = env.run(params)
        if len(satisfied) < budget:
            satisfied.append(bool(stlopt.satisfied(task.formula, trace)))
        x, y = np.asarray(trace["x"]), np.asarray(trace["y"])
        return TaliroTrace(times=list(range(x.size)),
                           states=[{"x": float(a), "y": float(b)} for a, b in zip(x, y,
                                                                                   strict=True)])

    options = TestOptions(
        runs=1, iterations=budget, seed=seed + 1, tspan=(0, 16),  # its seeds start at 1
        static_inputs={n: (float(lo), float(hi)) for n, lo, hi in
                       zip(names, task.lower, task.upper, strict=True)})
    optimizer = UniformRandom() if which == "uniform-random" else DualAnnealing()
    staliro(planar, DiscreteNamed(rtamt_negated()), optimizer, options)
    return satisfied[:budget]


def _row(label: str, runs: list[list[bool]], budget: int) -> str:
    srs = [sum(r) / budget for r in runs]
    tss = [next((i + 1 for i, s in enumerate(r) if s), None) for r in runs]
    never = sum(t is None for t in tss)
    med = statistics.median(t if t is not None else budget + 1 for t in tss)
    ts = f"{med:g}" if med <= budget else "none"
    return (f"{label:<44}{100 * np.mean(srs):>8.1f}%{ts:>11}{never:>12}"
            f"{len(runs):>7}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=int, default=60)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    seeds = range(args.seeds)
    with ProcessPoolExecutor(args.jobs) as ex:
        ours = list(ex.map(_ours, [(n, o, s, args.budget) for n, o in OURS for s in seeds]))
        theirs = list(ex.map(_taliro, [(w, s, args.budget) for w in TALIRO for s in seeds]))
    print(f"planar paper task, {args.budget} evaluations per run, seeds 0-{args.seeds - 1}, "
          "space robustness")
    print(f"{'optimizer':<44}{'SR mean':>9}{'TS median':>11}{'no success':>12}{'runs':>7}")
    k = len(seeds)
    for i, (name, options) in enumerate(OURS):
        label = name + ("" if not options else " " + ", ".join(f"{a}={b}" for a, b in
                                                                 options.items()))
        if name.startswith("optuna"):
            label = f"peer: Optuna {name[7:].upper()} (stlopt loop)"
        print(_row(label, ours[i * k:(i + 1) * k], args.budget))
    for i, which in enumerate(TALIRO):
        print(_row(f"peer: PSY-TaLiRo {which} (not phi)", theirs[i * k:(i + 1) * k],
                   args.budget))


if __name__ == "__main__":
    main()
