"""Optimisers on every packaged task, through stlopt's own run loop; prints a table.

    python bench/tasks.py [--tasks paper,patrol] [--optimizers tbo,cbo] \\
        [--seeds 7000-7019] [--metric space] [--budget 60] [--jobs 2]

Seeds: tbo's and auto's options were chosen on seeds 100-102 (the tuning seeds); the
figures reported in the README and the issues are from seeds 7000-7019, which tuning
never saw.

One row per task and optimiser: SR (the mean over seeds of the share of a run's
evaluations whose trace satisfies the specification, Boolean semantics), TS (the
1-based index of each seed's first satisfying evaluation, "-" for none), the runs
without a success and the wall seconds per run (CPU seconds beside it: the machine
may be shared; with ``--jobs`` > 1 the runs share its cores, so read the CPU column).
With more than five seeds TS is summarised: median and worst, and the worst seed's SR.
Deterministic apart from the times: a seeded run gives the same
evaluations on the same machine (one BLAS thread, `stlopt.study.loop.one_thread`).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import packaged_task, packaged_tasks

SUITE = ("paper", "obstacle", "until", "reach-stay", "patrol", "mountain-car", "panda-3d",
         "either-or", "key-door", "narrow")


def _seeds(text: str) -> list[int]:
    """``7000,7001`` or ``7000-7019`` (or both, comma-separated)."""
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b) + 1) if b else [int(a)])
    return out


def _run(name: str, metric: str, opt: str, seed: int, budget: int
         ) -> tuple[float, int | None, float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    r = run_optimization(RunConfig(packaged_task(name), metric, opt, seed=seed,
                                   budget=budget))
    return (r.success_rate, r.first_success, time.perf_counter() - w0,
            time.process_time() - c0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(SUITE))
    ap.add_argument("--optimizers", default="auto")
    ap.add_argument("--seeds", default="7000,7001,7002")
    ap.add_argument("--metric", default="space")
    ap.add_argument("--budget", type=int, default=60)
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (processes)")
    args = ap.parse_args()
    known = set(packaged_tasks())
    tasks = [t for t in args.tasks.split(",") if t]
    for t in tasks:
        if t not in known:
            raise SystemExit(f"unknown task {t!r}; packaged: {', '.join(sorted(known))}")
    seeds = _seeds(args.seeds)
    few = len(seeds) <= 5
    print(f"metric {args.metric}, budget {args.budget}, seeds {args.seeds}, jobs {args.jobs}, "
          f"load at start {os.getloadavg()[0]:.1f}")
    print("| task | optimiser | SR | " + ("TS per seed" if few else
          "worst seed SR | median TS | worst TS") + " | never | s/run (wall) | s/run (CPU) |")
    print("|---|---|---:|" + ("---|" if few else "---:|---:|---:|") + "---:|---:|---:|")
    pool = ProcessPoolExecutor(args.jobs) if args.jobs > 1 else None
    for name in tasks:
        for opt in args.optimizers.split(","):
            jobs = [(name, args.metric, opt, seed, args.budget) for seed in seeds]
            rows = list(pool.map(_run, *zip(*jobs, strict=True)) if pool
                        else (_run(*j) for j in jobs))
            srs, tss, wall, cpu = (list(c) for c in zip(*rows, strict=True))
            never = sum(t is None for t in tss)
            if few:
                ts = ", ".join("-" if t is None else str(t) for t in tss) + " | "
            else:
                worst = max((t for t in tss if t is not None), default=None)
                med = statistics.median(args.budget + 1 if t is None else t for t in tss)
                ts = (f"{100 * min(srs):.1f}% | {med:g} | "
                      f"{'-' if never else worst} | ")
            print(f"| {name} | {opt} | {100 * statistics.mean(srs):.1f}% | {ts}{never} | "
                  f"{statistics.mean(wall):.1f} | {statistics.mean(cpu):.1f} |", flush=True)
    if pool:
        pool.shutdown()


if __name__ == "__main__":
    main()
