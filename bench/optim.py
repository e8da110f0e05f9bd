"""Optimiser speed and quality on the paper task (planar), run by hand.

    python bench/optim.py [--seeds 5] [--budget 60] [--metric smooth]

1. Seconds per BO suggestion (GP fit + acquisition optimisation) with 10, 30 and 60
   observations in 9 dimensions.
2. Wall time of one 60-evaluation planar run per optimiser.
3. Best value and TS (first satisfying evaluation) per optimiser over the seeds.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from stlopt.optim import make_optimizer
from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import paper_task


def bo_suggestion_seconds(n_obs: int, repeat: int = 3) -> float:
    rng = np.random.default_rng(n_obs)
    times = []
    for r in range(repeat):
        opt = make_optimizer("bo", 9, seed=r, n_init=1)
        for x in rng.uniform(size=(n_obs, 9)):
            opt.tell(x, -float(np.sum((x - 0.6) ** 2)))
        start = time.perf_counter()
        opt.ask()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=60)
    ap.add_argument("--metric", default="smooth")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    print("BO seconds per suggestion (9 dimensions)")
    for n in (10, 30, 60):
        print(f"  {n:>3} observations: {bo_suggestion_seconds(n):.3f} s")
    task = paper_task()
    print(f"\n{args.budget}-evaluation runs on the planar paper task, metric {args.metric}, "
          f"{args.seeds} seeds")
    print(f"{'optimizer':<10}{'wall s (seed 0)':>16}{'best (median)':>15}{'best (min..max)':>20}"
          f"{'SR mean':>9}{'TS per seed':>28}")
    for name in ("random", "cma", "bo", "gradient"):
        bests, srs, tss, walls = [], [], [], []
        for seed in range(args.seeds):
            r = run_optimization(RunConfig(task, args.metric, name, seed=seed, budget=args.budget))
            bests.append(r.best.value)
            srs.append(r.success_rate)
            tss.append(r.first_success)
            walls.append(r.wall_time)
        ts = ",".join("fail" if t is None else str(t) for t in tss)
        print(f"{name:<10}{walls[0]:>16.2f}{statistics.median(bests):>15.4f}"
              f"{f'{min(bests):.4f}..{max(bests):.4f}':>20}{100 * np.mean(srs):>8.1f}%{ts:>28}")


if __name__ == "__main__":
    main()
