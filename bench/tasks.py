"""Optimisers on every packaged task, through stlopt's own run loop; prints a table.

    python bench/tasks.py [--tasks paper,patrol] [--optimizers tbo,cbo] \\
        [--seeds 7000,7001,7002] [--metric space] [--budget 60]

One row per task and optimiser: SR (the mean over seeds of the share of a run's
evaluations whose trace satisfies the specification, Boolean semantics), TS (the
1-based index of each seed's first satisfying evaluation, "-" for none), the runs
without a success and the wall seconds per run (CPU seconds beside it: the machine
may be shared). Deterministic apart from the times: a seeded run gives the same
evaluations on the same machine (one BLAS thread, `stlopt.study.run.one_thread`).
"""

from __future__ import annotations

import argparse
import statistics
import time

from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import packaged_task, packaged_tasks

SUITE = ("paper", "obstacle", "until", "reach-stay", "patrol", "mountain-car", "panda-3d",
         "either-or", "key-door", "narrow")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(SUITE))
    ap.add_argument("--optimizers", default="auto")
    ap.add_argument("--seeds", default="7000,7001,7002")
    ap.add_argument("--metric", default="space")
    ap.add_argument("--budget", type=int, default=60)
    args = ap.parse_args()
    known = set(packaged_tasks())
    tasks = [t for t in args.tasks.split(",") if t]
    for t in tasks:
        if t not in known:
            raise SystemExit(f"unknown task {t!r}; packaged: {', '.join(sorted(known))}")
    seeds = [int(s) for s in args.seeds.split(",")]
    print("| task | optimiser | SR | TS per seed | never | s/run (wall) | s/run (CPU) |")
    print("|---|---|---:|---|---:|---:|---:|")
    for name in tasks:
        task = packaged_task(name)
        for opt in args.optimizers.split(","):
            srs, tss, wall, cpu = [], [], [], []
            for seed in seeds:
                w0, c0 = time.perf_counter(), time.process_time()
                r = run_optimization(RunConfig(task, args.metric, opt, seed=seed,
                                               budget=args.budget))
                wall.append(time.perf_counter() - w0)
                cpu.append(time.process_time() - c0)
                srs.append(r.success_rate)
                tss.append(r.first_success)
            ts = ", ".join("-" if t is None else str(t) for t in tss)
            print(f"| {name} | {opt} | {100 * statistics.mean(srs):.1f}% | {ts} | "
                  f"{sum(t is None for t in tss)} | {statistics.mean(wall):.1f} | "
                  f"{statistics.mean(cpu):.1f} |", flush=True)


if __name__ == "__main__":
    main()
