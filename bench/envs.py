"""Environment speed: planar (single, batched, torch with gradient) and Panda.

    python bench/envs.py [--batch 1000] [--repeat 3] [--panda-episodes 3]

Prints one table: seconds per episode and, for the Panda, the real-time factor
(simulated seconds per wall second) of a 16 s episode. Run by hand, not by CI.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from stlopt.tasks import paper_task


def best(fn, repeat):
    out = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - start)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--panda-episodes", type=int, default=3)
    args = ap.parse_args()
    task = paper_task()
    rng = np.random.default_rng(0)
    P = task.from_unit(rng.uniform(size=(args.batch, task.dim)))
    planar = task.make_env("planar")
    rows = []
    t1 = best(lambda: planar.run(P[0]), args.repeat)
    rows.append(("planar, one episode", t1, 16.0 / t1))
    tb = best(lambda: planar.run_batch(P), args.repeat) / args.batch
    rows.append((f"planar, batch of {args.batch} (per episode)", tb, 16.0 / tb))
    noisy = type(planar)(noise=0.5, bounds=planar.bounds)
    tn = best(lambda: noisy.run_batch(P, seed=1), args.repeat) / args.batch
    rows.append((f"planar + noise, batch of {args.batch}", tn, 16.0 / tn))
    try:
        import torch

        torch.set_num_threads(1)
        import stlopt

        def grad():
            pt = torch.tensor(P[:256], requires_grad=True)
            stlopt.robustness(task.formula, planar.run_batch(pt), "smooth").sum().backward()

        tg = best(grad, args.repeat) / 256
        rows.append(("planar torch + smooth gradient, batch 256", tg, 16.0 / tg))
    except ImportError:
        rows.append(("planar torch: torch not installed", float("nan"), float("nan")))
    try:
        panda = task.make_env("panda")
        times = []
        for i in range(args.panda_episodes):
            start = time.perf_counter()
            panda.run(P[i])
            times.append(time.perf_counter() - start)
        tp = min(times)
        rows.append(("panda (MuJoCo, 500 Hz control), one episode", tp, 16.0 / tp))
        from stlopt.episodes import SATISFYING

        errs = {"nominal": panda.tracking_error(task.nominal),
                "satisfying set": panda.tracking_error(task.params_from(SATISFYING)),
                f"worst of {args.panda_episodes} random sets":
                    max(panda.tracking_error(P[i]) for i in range(args.panda_episodes))}
    except Exception as exc:  # the sim extra may be missing
        rows.append((f"panda: {exc}", float("nan"), float("nan")))
        errs = {}
    print(f"{'environment':<48}{'s / episode':>14}{'real-time x':>14}")
    for name, secs, rtf in rows:
        print(f"{name:<48}{secs:>14.6f}{rtf:>14.1f}")
    for what, err in errs.items():
        print(f"panda tracking error, {what}: {1000 * err:.2f} mm")


if __name__ == "__main__":
    main()
