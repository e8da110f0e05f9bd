"""Optimiser speed and quality on the paper task (planar), run by hand.

    python bench/optim.py speed [--repeat 3]
    python bench/optim.py sr [--seeds 10] [--seed-offset 100] [--metric space] [--jobs 2]
                             [--config NAME[:JSON]]...
    python bench/optim.py cma-sweep [--seeds 10] [--seed-offset 100] [--metric space]
    python bench/optim.py batch [--env panda] [--optimizer cbo] [--q 1 2 4] [--seeds 5]

``speed``: seconds per BO suggestion (GP fit + acquisition) at 10, 30 and 60
observations in 9 dimensions, ``bo`` beside ``bo-botorch`` (the BoTorch
implementation it replaced) and ``cbo`` (three parts), and the wall time of one
60-evaluation run of each.
``sr``: success rate (SR, the share of a run's evaluations that satisfy the
specification), first success (TS) and runs without a success, per configuration
(``NAME`` an optimiser, ``JSON`` its options), runs spread over ``--jobs`` processes.
``cma-sweep``: the same table for CMA-ES over sigma0 x population.
``batch``: one run at a time, ``q`` points per suggestion (``batch = q``) simulated on
``q`` threads: wall time per run and SR, at each q (seeds 0..N-1).

Tuning is done on seeds 100 and up (``--seed-offset``), so that the studies' seeds
0-19 measure settings chosen without them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from stlopt.optim import make_optimizer
from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import paper_task


def suggestion_seconds(name: str, n_obs: int, repeat: int) -> float:
    rng = np.random.default_rng(n_obs)
    times = []
    for r in range(repeat):
        opt = make_optimizer(name, 9, seed=r, n_init=1)
        if name == "cbo":
            opt.compose(lambda Z: Z.min(axis=-1))
        for x in rng.uniform(size=(n_obs, 9)):
            parts = [-float(np.sum((x[3 * k:3 * k + 3] - 0.6) ** 2)) for k in range(3)]
            if name == "cbo":
                opt.tell(x, min(parts), parts=parts)
            else:
                opt.tell(x, min(parts))
        start = time.perf_counter()
        opt.ask()
        times.append(time.perf_counter() - start)
    return min(times)


def _run(job: tuple[str, dict, str, int, int]) -> tuple[float, int | None, float]:
    import torch

    torch.set_num_threads(1)
    name, options, metric, seed, budget = job
    r = run_optimization(RunConfig(paper_task(), metric, name, seed=seed, budget=budget,
                                   options=options))
    return r.success_rate, r.first_success, r.wall_time


def sr_table(configs: list[tuple[str, dict]], metric: str, seeds: range, budget: int,
             jobs: int) -> None:
    print(f"{budget}-evaluation runs on the planar paper task, metric {metric}, seeds "
          f"{seeds.start}-{seeds.stop - 1}, {jobs} processes")
    print(f"{'optimizer':<48}{'SR mean':>9}{'TS median':>11}{'no success':>12}"
          f"{'s / run':>9}")
    work = [(n, o, metric, s, budget) for n, o in configs for s in seeds]
    with ProcessPoolExecutor(jobs) as ex:
        out = list(ex.map(_run, work))
    k = len(seeds)
    for i, (name, options) in enumerate(configs):
        rows = out[i * k:(i + 1) * k]
        srs = [r[0] for r in rows]
        tss = [r[1] for r in rows]
        never = sum(t is None for t in tss)
        # a run that never succeeds ranks last: its TS counts as budget + 1
        med = statistics.median(t if t is not None else budget + 1 for t in tss)
        label = name + (" " + json.dumps(options, separators=(",", ":")) if options else "")
        ts = f"{med:g}" if med <= budget else "none"
        print(f"{label:<48}{100 * np.mean(srs):>8.1f}%{ts:>11}{never:>12}"
              f"{np.mean([r[2] for r in rows]):>9.2f}", flush=True)


def batch_table(env: str, optimizer: str, qs: list[int], seeds: range, metric: str,
                budget: int) -> None:
    import torch

    torch.set_num_threads(1)
    print(f"{optimizer}, {budget} evaluations, {metric}, {env} environment, seeds "
          f"{seeds.start}-{seeds.stop - 1}, one run at a time, q threads")
    print(f"{'q':>3}{'wall s / run':>14}{'SR mean':>9}{'TS median':>11}{'no success':>12}")
    for q in qs:
        walls, srs, tss = [], [], []
        for seed in seeds:
            r = run_optimization(RunConfig(paper_task(), metric, optimizer, seed=seed,
                                           budget=budget, env=env, options={"batch": q}),
                                 threads=q)
            walls.append(r.wall_time)
            srs.append(r.success_rate)
            tss.append(r.first_success)
        med = statistics.median(t if t is not None else budget + 1 for t in tss)
        ts = f"{med:g}" if med <= budget else "none"
        print(f"{q:>3}{np.mean(walls):>14.2f}{100 * np.mean(srs):>8.1f}%{ts:>11}"
              f"{sum(t is None for t in tss):>12}", flush=True)


def _config(text: str) -> tuple[str, dict]:
    name, _, opts = text.partition(":")
    return name, json.loads(opts) if opts else {}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    sp = sub.add_parser("speed")
    sp.add_argument("--repeat", type=int, default=3)
    bp = sub.add_parser("batch")
    bp.add_argument("--env", default="panda")
    bp.add_argument("--optimizer", default="cbo")
    bp.add_argument("--q", type=int, nargs="+", default=[1, 2, 4])
    bp.add_argument("--seeds", type=int, default=5)
    bp.add_argument("--metric", default="space")
    bp.add_argument("--budget", type=int, default=60)
    for name in ("sr", "cma-sweep"):
        p = sub.add_parser(name)
        p.add_argument("--seeds", type=int, default=10)
        p.add_argument("--seed-offset", type=int, default=100)
        p.add_argument("--metric", default="space")
        p.add_argument("--budget", type=int, default=60)
        p.add_argument("--jobs", type=int, default=2)
        if name == "sr":
            p.add_argument("--config", action="append", type=_config,
                           help="NAME or NAME:JSON-options (repeatable)")
    args = ap.parse_args()
    if args.what == "speed":
        import torch

        torch.set_num_threads(1)
        print("seconds per BO suggestion (9 dimensions, one core)")
        print(f"{'observations':<14}{'bo-botorch':>12}{'bo':>10}{'cbo (3 parts)':>15}")
        for n in (10, 30, 60):
            row = [suggestion_seconds(name, n, args.repeat) for name in ("bo-botorch", "bo",
                                                                          "cbo")]
            print(f"{n:<14}{row[0]:>12.3f}{row[1]:>10.3f}{row[2]:>15.3f}")
        print("\nwall time of one 60-evaluation run (planar paper task, space, seed 0)")
        for name in ("bo-botorch", "bo", "cbo"):
            r = run_optimization(RunConfig(paper_task(), "space", name, seed=0, budget=60))
            print(f"  {name:<12}{r.wall_time:>8.2f} s")
        return
    if args.what == "batch":
        batch_table(args.env, args.optimizer, args.q, range(args.seeds), args.metric,
                    args.budget)
        return
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    if args.what == "cma-sweep":
        configs = [("cma", {"sigma0": s, "popsize": p}) for s in (0.03, 0.05, 0.1, 0.2, 0.3, 0.5)
                   for p in (3, 4, 6, 10)]
    else:
        configs = args.config or [("random", {}), ("cma", {}), ("bo", {}), ("cbo", {})]
    sr_table(configs, args.metric, seeds, args.budget, args.jobs)


if __name__ == "__main__":
    main()
