"""Scoring speed on tasks with until: one nominal trace, every metric.

    python bench/until.py [--tasks until,key-door] [--repeat 5] [--metrics lse,smooth,...]

For each packaged task, its nominal parameters run once in the task's default
environment, then `stlopt.scoring.score` (every metric, the task's metric parameters:
what an optimisation run pays per evaluation) timed with ``time.process_time`` (CPU time
of this process, less sensitive to other processes on a loaded machine than wall time),
best and median of ``--repeat``; then each metric alone (best of ``--repeat``). The
machine's load average is printed with the table: other processes share its cores.
Run by hand, not by CI.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from functools import partial
from typing import Any


def _cpu(fn: Callable[[], Any], repeat: int) -> list[float]:
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="until,key-door")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--metrics", default=None, help="comma-separated (default: all)")
    args = parser.parse_args()

    from stlopt.errors import Error
    from stlopt.scoring import score
    from stlopt.semantics import METRICS, robustness
    from stlopt.tasks import packaged_task

    metrics = tuple(args.metrics.split(",")) if args.metrics else tuple(METRICS)
    print(f"load average (1, 5, 15 min): {', '.join(f'{v:.2f}' for v in os.getloadavg())}"
          f" on {os.cpu_count()} cores")
    rows = []
    for name in args.tasks.split(","):
        task = packaged_task(name)
        trace = task.make_env().run(task.nominal)
        params = {m: task.metric_params.get(m, {}) for m in metrics}
        score(task.formula, trace, params, metrics)  # warm-up (numba, imports)
        total = _cpu(partial(score, task.formula, trace, params, metrics), args.repeat)
        per: dict[str, float | None] = {}
        for m in metrics:
            try:
                robustness(task.formula, trace, m, **params[m])
            except Error:  # refused (avg has no until): score records None, at no cost
                per[m] = None
                continue
            per[m] = min(_cpu(partial(robustness, task.formula, trace, m, **params[m]),
                              args.repeat))
        rows.append((name, len(trace), total, per))

    head = f"{'task':<10} {'samples':>7} {'score best':>10} {'median':>8}  " + " ".join(
        f"{m:>7}" for m in metrics)
    print(head)
    for name, size, total, per in rows:
        print(f"{name:<10} {size:>7} {min(total):>9.4f}s {statistics.median(total):>7.4f}s  "
              + " ".join(f"{'-':>7}" if per[m] is None else f"{per[m]:>7.4f}"
                       for m in metrics))
    print("(seconds of process CPU time; per-metric columns: best of --repeat; "
          "- refused by the metric)")


if __name__ == "__main__":
    main()
