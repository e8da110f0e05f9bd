"""Online monitoring: stlopt's `Monitor` beside RTAMT's discrete-time online monitor.

    python bench/monitor.py [--samples 6000] [--repeat 3]

The paper's specification (horizon 15 s = 1500 samples at 100 Hz) on a smooth random
(x, y) trace. RTAMT monitors a bounded-future formula online by "pastifying" it (each
value comes out H samples late, as ours do); its Python monitor is fed one sample per
`update`. Ours is fed one sample per update, then in chunks, on both of its routes
(streaming: O(1) per sample; window: O(H + m) per update of m samples). The table gives the
per-update latency (mean and 99th percentile, microseconds), the throughput in
samples per second, and whether the values equal the offline signal (space
robustness, to 1e-9). Run it on an otherwise idle machine; the load is printed.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import stlopt
from stlopt.monitor import Monitor

SPEC = """
A := 0.60 < x < 0.70 & 0.15 < y < 0.25;
B := 0.35 < x < 0.45 & -0.05 < y < 0.05;
C := 0.55 < x < 0.65 & -0.25 < y < -0.15;
F[3, 4] A & F[8, 10] B & F[13, 15] C
"""
DT = 0.01


def rtamt_text() -> str:
    def region(xl, xh, yl, yh):
        return f"((x > {xl}) and (x < {xh}) and (y > {yl}) and (y < {yh}))"

    return (f"(eventually[300:400] {region(0.60, 0.70, 0.15, 0.25)}) and "
            f"(eventually[800:1000] {region(0.35, 0.45, -0.05, 0.05)}) and "
            f"(eventually[1300:1500] {region(0.55, 0.65, -0.25, -0.15)})")


def trace(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    t = np.arange(n) * DT
    x = 0.5 + 0.15 * np.sin(0.31 * t + 1.0) + 0.01 * rng.normal(size=n)
    y = 0.2 * np.sin(0.53 * t + 2.0) + 0.01 * rng.normal(size=n)
    return x, y


def run_ours(x: np.ndarray, y: np.ndarray, chunk: int, route: str = "auto"
             ) -> tuple[list[float], np.ndarray]:
    mon = Monitor(SPEC, "space", dt=DT, route=route)
    lat, values = [], []
    t = np.arange(x.size) * DT
    for start in range(0, x.size, chunk):
        s = slice(start, start + chunk)
        t0 = time.perf_counter()
        out = mon.update_many(t=t[s], x=x[s], y=y[s])
        lat.append(time.perf_counter() - t0)
        values += [v.value for v in out]
    return lat, np.array(values)


def run_rtamt(x: np.ndarray, y: np.ndarray, horizon: int) -> tuple[list[float], np.ndarray]:
    import rtamt

    spec = rtamt.StlDiscreteTimeOnlineSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = rtamt_text()
    spec.parse()
    spec.pastify()
    lat, values = [], []
    for i in range(x.size):
        t0 = time.perf_counter()
        v = spec.update(i, [("x", float(x[i])), ("y", float(y[i]))])
        lat.append(time.perf_counter() - t0)
        if i >= horizon:  # the pastified value at i is the formula's at i - H
            values.append(v)
    return lat, np.array(values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=6000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    x, y = trace(args.samples)
    tr = stlopt.Trace.from_arrays(dt=DT, x=x, y=y)
    sig = stlopt.robustness(SPEC, tr, "space", at="all")
    want = np.asarray(sig.values)[: sig.n_complete]
    horizon = Monitor(SPEC, dt=DT).horizon
    rows = []
    runs = [("stlopt Monitor, streaming", lambda: run_ours(x, y, 1), 1),
            ("stlopt Monitor, streaming", lambda: run_ours(x, y, 100), 100),
            ("stlopt Monitor, window", lambda: run_ours(x, y, 1, "window"), 1),
            ("stlopt Monitor, window", lambda: run_ours(x, y, 100, "window"), 100),
            ("stlopt Monitor, window", lambda: run_ours(x, y, 1500, "window"), 1500),
            ("RTAMT online (Python), 1 sample / update", lambda: run_rtamt(x, y, horizon), 1)]
    for name, fn, chunk in runs:
        best = None
        for _ in range(args.repeat):
            start = time.perf_counter()
            lat, values = fn()
            wall = time.perf_counter() - start
            if best is None or wall < best[0]:
                best = (wall, lat, values)
        wall, lat, values = best
        n = min(values.size, want.size)
        same = values.size == want.size and np.allclose(values[:n], want[:n], rtol=0, atol=1e-9)
        lat_us = np.array(lat) * 1e6
        rows.append((name, chunk, lat_us.mean(), np.percentile(lat_us, 99),
                     args.samples / wall, "yes" if same else f"NO ({values.size} values)"))
    load = os.getloadavg()[0]
    print(f"paper spec, horizon {horizon} samples, {args.samples} samples, best of "
          f"{args.repeat}; load average {load:.2f} on {os.cpu_count()} cores\n")
    print("| monitor | samples / update | latency mean (us) | latency p99 (us) | "
          "samples / s | values = offline |")
    print("|---|---:|---:|---:|---:|---|")
    for name, chunk, mean, p99, rate, same in rows:
        print(f"| {name} | {chunk} | {mean:,.0f} | {p99:,.0f} | {rate:,.0f} | {same} |")


if __name__ == "__main__":
    main()
