"""Robustness speed: the paper task's specification, full signal, stlopt vs RTAMT.

    python bench/robustness.py [--sizes 1e3,1e4,1e5,1e6] [--rtamt-max 1e6] [--repeat 5]

A 2-D trace at 100 Hz (a smooth random path through the workspace) of T samples;
the full robustness signal (a value at every sample). stlopt's time is the best of
``--repeat`` runs; RTAMT's discrete-time offline monitor runs once per size (it is
slow) up to ``--rtamt-max`` samples, and both results are checked equal.
Prints one table; run by hand, not by CI.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import stlopt
from stlopt.demo import paper_spec_text


def trace_arrays(T: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.01
    x = 0.5 + 0.15 * np.sin(0.31 * t + rng.uniform(0, 6)) + 0.01 * rng.normal(size=T)
    y = 0.2 * np.sin(0.53 * t + rng.uniform(0, 6)) + 0.01 * rng.normal(size=T)
    return x, y


def rtamt_spec_text() -> str:
    def region(xl, xh, yl, yh):
        return f"((x > {xl}) and (x < {xh}) and (y > {yl}) and (y < {yh}))"

    a = region(0.60, 0.70, 0.15, 0.25)
    b = region(0.35, 0.45, -0.05, 0.05)
    c = region(0.55, 0.65, -0.25, -0.15)
    return (f"(eventually[300:400] {a}) and (eventually[800:1000] {b}) and "
            f"(eventually[1300:1500] {c})")


def time_stlopt(formula, trace, repeat: int) -> tuple[float, np.ndarray]:
    best = float("inf")
    values = None
    for _ in range(repeat):
        start = time.perf_counter()
        values = stlopt.robustness(formula, trace, at="all").values
        best = min(best, time.perf_counter() - start)
    return best, values


def time_rtamt(x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = rtamt_spec_text()
    spec.parse()
    data = {"time": list(range(len(x))), "x": x.tolist(), "y": y.tolist()}
    start = time.perf_counter()
    out = spec.evaluate(data)
    return time.perf_counter() - start, np.array([v for _, v in out])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e3,1e4,1e5,1e6")
    ap.add_argument("--rtamt-max", type=float, default=1e6)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    formula = stlopt.parse(paper_spec_text())
    rows = []
    for size in (int(float(s)) for s in args.sizes.split(",")):
        x, y = trace_arrays(size)
        trace = stlopt.Trace.from_arrays(dt=0.01, x=x, y=y)
        ours, values = time_stlopt(formula, trace, args.repeat)
        if size <= args.rtamt_max:
            theirs, ref = time_rtamt(x, y)
            agree = "yes" if np.allclose(values, ref, rtol=0, atol=1e-12) else "NO"
            rows.append((size, ours, theirs, theirs / ours, agree))
        else:
            rows.append((size, ours, None, None, "-"))
        print(f"  done T={size}", file=sys.stderr, flush=True)
    print(f"{'T':>9}  {'stlopt s':>10}  {'RTAMT s':>10}  {'speed-up':>9}  equal")
    for size, ours, theirs, ratio, agree in rows:
        t_str = f"{theirs:10.3f}" if theirs is not None else f"{'skipped':>10}"
        r_str = f"{ratio:8.0f}x" if ratio is not None else f"{'-':>9}"
        print(f"{size:>9}  {ours:10.5f}  {t_str}  {r_str}  {agree}")


if __name__ == "__main__":
    main()
