"""stlopt's default optimiser beside the strongest peers, every packaged task, one run.

    python bench/peers.py [--tasks paper,obstacle] [--optimizers auto,cbo,ngopt]
                          [--seeds 20 | 7000-7019 | 1,5,9] [--budget 60]
                          [--metric space] [--jobs 2]

Every (task, optimiser, seed) is one run of ``--budget`` evaluations; success = the
task's specification satisfied (Boolean semantics) by an evaluation's trace. Per
task, one table: SR (mean over runs of the % of satisfying evaluations), median TS
(the first satisfying evaluation, a run without one counted as budget + 1; "none"
when that median is past the budget), runs that never succeed, seconds per run (wall,
mean); then a summary of SR, optimiser x task.

- stlopt's optimisers and the registered peers run through stlopt's own run loop
  (same budget, seeds, nominal start where the peer allows one, the metric
  maximised): ``auto`` (the default, tbo here), ``cbo``, ``bo``, ``cma-tuned``
  (sigma0 0.05, popsize 4), Optuna's TPE and GP (``optuna-tpe``, ``optuna-gp``),
  Nevergrad's NGOpt (``ngopt``), HEBO (``hebo``), SMAC3's BlackBoxFacade
  (``smac``) and Ax (``ax``); ``tbo``, ``random`` and plain ``cma`` on request. NGOpt
  and SMAC are told the budget. A peer that is not installed is left out, with a note.
- PSY-TaLiRo (``taliro-da``: dual annealing; ``taliro-ur``: uniform random) runs as
  its users run it, on the paper task only (its RTAMT specification is written by
  hand below; the suite's formulas are not translated): `staliro.staliro` with a
  `model` that simulates the planar environment for the sampled parameters and the
  RTAMT discrete-time specification of the NEGATED formula, so that minimising its
  robustness (falsifying ``not phi``) maximises the robustness of ``phi``, budget and
  seed set. It samples the box from its own start (not the nominal parameters), and
  dual annealing may ask a few more than ``budget`` points: only the first ``budget``
  count. It optimises RTAMT's space robustness whatever ``--metric`` says.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import stlopt
from stlopt.optim.peers import MODULES, installed
from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import packaged_task, packaged_tasks, paper_task

# label -> (registered optimiser, options); the budget is added for those that take it
OURS: dict[str, tuple[str, dict]] = {
    "auto": ("auto", {}), "cbo": ("cbo", {}), "tbo": ("tbo", {}), "bo": ("bo", {}),
    "random": ("random", {}), "cma": ("cma", {}),
    "cma-tuned": ("cma", {"sigma0": 0.05, "popsize": 4}),
    "optuna-tpe": ("optuna-tpe", {}), "optuna-gp": ("optuna-gp", {}),
    "ngopt": ("ngopt", {}), "hebo": ("hebo", {}), "smac": ("smac", {}), "ax": ("ax", {}),
}
TAKES_BUDGET = {"ngopt", "smac"}
TALIRO = {"taliro-da": "dual-annealing", "taliro-ur": "uniform-random"}
DEFAULT = ["auto", "cbo", "bo", "cma-tuned", "optuna-tpe", "optuna-gp", "ngopt", "hebo",
           "smac", "ax", "taliro-da", "taliro-ur"]
LABELS = {"auto": "auto (stlopt default)", "cma-tuned": "cma sigma0=0.05 popsize=4",
          "optuna-tpe": "peer: Optuna TPE", "optuna-gp": "peer: Optuna GP",
          "ngopt": "peer: Nevergrad NGOpt", "hebo": "peer: HEBO", "smac": "peer: SMAC3 BB",
          "ax": "peer: Ax", "taliro-da": "peer: PSY-TaLiRo dual ann.",
          "taliro-ur": "peer: PSY-TaLiRo uniform"}


def rtamt_negated() -> str:
    """The paper spec, negated, in RTAMT's syntax (sample indices at 100 Hz)."""
    def region(xl: float, xh: float, yl: float, yh: float) -> str:
        return f"((x > {xl}) and (x < {xh}) and (y > {yl}) and (y < {yh}))"

    phi = (f"(eventually[300:400] {region(0.60, 0.70, 0.15, 0.25)}) and "
           f"(eventually[800:1000] {region(0.35, 0.45, -0.05, 0.05)}) and "
           f"(eventually[1300:1500] {region(0.55, 0.65, -0.25, -0.15)})")
    return f"not ({phi})"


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


def _ours(job: tuple[str, str, str, int, int]) -> tuple[list[bool], float]:
    task_name, label, metric, seed, budget = job
    name, options = OURS[label]
    if name in TAKES_BUDGET:
        options = {**options, "budget": budget}
    t0 = time.perf_counter()
    r = run_optimization(RunConfig(packaged_task(task_name), metric, name, seed=seed,
                                   budget=budget, options=options))
    return [e.satisfied for e in r.evaluations], time.perf_counter() - t0


def _job(job: tuple[str, str, str, int, int]) -> tuple[list[bool], float]:
    _task, label, _metric, seed, budget = job
    if label in TALIRO:
        t0 = time.perf_counter()
        sat = _taliro((TALIRO[label], seed, budget))
        return sat, time.perf_counter() - t0
    return _ours(job)


def _seeds(text: str) -> list[int]:
    """``20`` (seeds 0-19), ``7000-7019`` or ``1,5,9``."""
    if "," in text:
        return [int(s) for s in text.split(",")]
    if "-" in text:
        lo, hi = (int(s) for s in text.split("-"))
        return list(range(lo, hi + 1))
    return list(range(int(text)))


def _stats(runs: list[tuple[list[bool], float]], budget: int) -> dict[str, float | int]:
    tss = [next((i + 1 for i, s in enumerate(r) if s), None) for r, _ in runs]
    med = statistics.median(t if t is not None else budget + 1 for t in tss)
    return {"sr": 100 * float(np.mean([sum(r) / budget for r, _ in runs])), "ts": med,
            "never": sum(t is None for t in tss), "runs": len(runs),
            "secs": float(np.mean([s for _, s in runs]))}


def _table(task: str, rows: dict[str, dict], budget: int) -> str:
    out = [f"| {task}: optimiser | SR % | median TS | runs never succeeding | s / run |",
           "|---|---:|---:|---:|---:|"]
    for label, st in rows.items():
        ts = f"{st['ts']:g}" if st["ts"] <= budget else "none"
        out.append(f"| {LABELS.get(label, label)} | {st['sr']:.1f} | {ts} | "
                   f"{st['never']} of {st['runs']} | {st['secs']:.1f} |")
    return "\n".join(out)


def _summary(table: dict[str, dict[str, dict]], labels: list[str]) -> str:
    tasks = list(table)
    out = ["| SR % | " + " | ".join(tasks) + " |", "|---|" + "---:|" * len(tasks)]
    for label in labels:
        cells = [f"{table[t][label]['sr']:.1f}" if label in table[t] else "-" for t in tasks]
        out.append(f"| {LABELS.get(label, label)} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(packaged_tasks()),
                    help="comma-separated packaged tasks (default: all)")
    ap.add_argument("--optimizers", default=",".join(DEFAULT),
                    help=f"comma-separated, of {', '.join([*OURS, *TALIRO])}")
    ap.add_argument("--seeds", default="20", help="N (0..N-1), LO-HI or a,b,c")
    ap.add_argument("--budget", type=int, default=60)
    ap.add_argument("--metric", default="space")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    for t in tasks:
        packaged_task(t)  # an unknown task fails here, naming the packaged ones
    labels = [o.strip() for o in args.optimizers.split(",") if o.strip()]
    unknown = [o for o in labels if o not in OURS and o not in TALIRO]
    if unknown:
        ap.error(f"unknown optimizers {', '.join(unknown)}; choose from "
                 f"{', '.join([*OURS, *TALIRO])}")
    missing = [o for o in labels if OURS.get(o, ("",))[0] in MODULES
               and not installed(OURS[o][0])]
    for o in missing:
        print(f"note: {o} left out: {MODULES[OURS[o][0]]} is not installed", file=sys.stderr)
    if any(o in TALIRO for o in labels) and not _has("staliro"):
        missing += [o for o in labels if o in TALIRO]
        print("note: PSY-TaLiRo left out: staliro is not installed", file=sys.stderr)
    labels = [o for o in labels if o not in missing]
    seeds = _seeds(args.seeds)
    jobs = [(t, o, args.metric, s, args.budget) for t in tasks for o in labels
            if o not in TALIRO or t == "paper" for s in seeds]
    t0 = time.perf_counter()
    print(f"{args.budget} evaluations per run, seeds {args.seeds} ({len(seeds)} per cell), "
          f"{args.metric} robustness, {args.jobs} jobs; load average before: {_load0}\n",
          flush=True)
    left = {t: sum(j[0] == t for j in jobs) for t in tasks}
    grouped: dict[str, dict[str, list]] = {}
    stats: dict[str, dict[str, dict]] = {}
    with ProcessPoolExecutor(args.jobs, initializer=_warm, initargs=(tasks, args.metric)) as ex:
        for (t, o, *_), res in zip(jobs, ex.map(_job, jobs), strict=True):
            grouped.setdefault(t, {}).setdefault(o, []).append(res)
            left[t] -= 1
            if not left[t]:  # a task's table as soon as its runs are done (a long bench
                stats[t] = {o: _stats(runs, args.budget) for o, runs in grouped[t].items()}
                print(_table(t, stats[t], args.budget) + "\n", flush=True)  # keeps them)
    wall = time.perf_counter() - t0
    print(f"{wall:.0f} s wall; load average after: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print(_summary(stats, labels))


def _warm(tasks: list[str], metric: str) -> None:
    """One evaluation per task in each worker first, so that no run's seconds include
    the numba compilation and imports a worker pays once."""
    for t in tasks:
        run_optimization(RunConfig(packaged_task(t), metric, "random", seed=0, budget=1))


def _has(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


_load0 = " ".join(f"{x:.2f}" for x in os.getloadavg())

if __name__ == "__main__":
    main()
