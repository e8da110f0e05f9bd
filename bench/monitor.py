"""Online monitoring: stlopt's `Monitor` beside mstlo-python and RTAMT's online monitor.

    python bench/monitor.py [--samples 3000] [--repeat 3] [--windows 10,100,1000,10000]
                            [--peers mstlo,rtamt] [--episodes 64,1024]

Rows: mstlo's synthetic shapes (``G[0, w] x > 0.5``, ``F[0, w] x > 0.5`` and
``x > 0.5 U[0, w] y > 0.2``, the window w stated in samples on each row) and the paper's
specification (horizon 1500 samples at 100 Hz), space robustness, time in samples
(dt = 1, so every monitor sees the same integer time stamps and intervals). For each:

- stlopt ``update`` (one sample per call), ``update_many`` (chunks of 1000 samples, a
  Verdict per value) and ``update_arrays`` (chunks of ``--chunk``, arrays out);
- mstlo-python (a Rust monitor; ``update(signal, value, t)``, one call per channel per
  sample; DelayedQuantitative semantics, Incremental algorithm), if it is importable;
- RTAMT's discrete-time online monitor (Python), pastified, one ``update`` per sample,
  if rtamt is installed (slow: run on fewer samples with ``--rtamt-samples``).

With ``--episodes N,..``, a second table (the shapes at ``--episode-window`` and the
paper's specification): N episodes at once (reinforcement learning's vector
environments), one sample of every episode per step: stlopt's ``VectorMonitor``
(one call a step) beside N ``Monitor`` objects and, if importable, N mstlo monitors (N
calls a step), each episode's values checked against its own offline signal.

Latency is per sample (a call per channel for mstlo counts as one sample; a chunk's
time divided by its samples), median, mean and 99th percentile in microseconds; throughput in
samples per second of time spent inside the monitors' calls; every row's values
are compared with the offline signal (to 1e-9). The load average is printed: the
machine is shared, so compare rows of one run, not runs.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from functools import partial

import numpy as np

import stlopt
from stlopt.monitor import Monitor

PAPER = ("F[300, 400] (0.60 < x < 0.70 & 0.15 < y < 0.25) & "
         "F[800, 1000] (0.35 < x < 0.45 & -0.05 < y < 0.05) & "
         "F[1300, 1500] (0.55 < x < 0.65 & -0.25 < y < -0.15)")


def shapes(windows: list[int]) -> list[tuple[str, str, str, str]]:
    """(row name, stlopt text, mstlo text, RTAMT text) for each shape and window."""
    rows = []
    for w in windows:
        rows.append((f"G, w = {w}", f"G[0, {w}] x > 0.5", f"G[0, {w}](x > 0.5)",
                     f"always[0:{w}] (x > 0.5)"))
        rows.append((f"F, w = {w}", f"F[0, {w}] x > 0.5", f"F[0, {w}](x > 0.5)",
                     f"eventually[0:{w}] (x > 0.5)"))
        rows.append((f"until, w = {w}", f"x > 0.5 U[0, {w}] y > 0.2",
                     f"(x > 0.5) U[0, {w}] (y > 0.2)",
                     f"(x > 0.5) until[0:{w}] (y > 0.2)"))

    def region(xl, xh, yl, yh, style):
        if style == "mstlo":
            return f"(x > {xl} && x < {xh} && y > {yl} && y < {yh})"
        return f"((x > {xl}) and (x < {xh}) and (y > {yl}) and (y < {yh}))"

    def paper(style):
        op = "F" if style == "mstlo" else "eventually"
        iv = (lambda a, b: f"[{a}, {b}]") if style == "mstlo" else (lambda a, b: f"[{a}:{b}]")
        join = " && " if style == "mstlo" else " and "
        return join.join([f"({op}{iv(300, 400)} {region(0.60, 0.70, 0.15, 0.25, style)})",
                          f"({op}{iv(800, 1000)} {region(0.35, 0.45, -0.05, 0.05, style)})",
                          f"({op}{iv(1300, 1500)} {region(0.55, 0.65, -0.25, -0.15, style)})"])

    rows.append(("paper spec (H = 1500)", PAPER, paper("mstlo"), paper("rtamt")))
    return rows


def trace(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.01
    x = 0.5 + 0.15 * np.sin(0.31 * t + 1.0) + 0.01 * rng.normal(size=n)
    y = 0.2 * np.sin(0.53 * t + 2.0) + 0.01 * rng.normal(size=n)
    return x, y


def run_update(spec: str, x: np.ndarray, y: np.ndarray) -> tuple[list[float], list[float]]:
    mon = Monitor(spec, dt=1.0)
    reads = mon.channels
    lat, values = [], []
    xs, ys = x.tolist(), y.tolist()
    clock = time.perf_counter
    for i in range(len(xs)):
        kw = {"x": xs[i], "y": ys[i]} if len(reads) == 2 else {"x": xs[i]}
        t0 = clock()
        out = mon.update(float(i), **kw)
        lat.append(clock() - t0)
        values += [v.value for v in out]
    return lat, values


def run_many(spec: str, x: np.ndarray, y: np.ndarray, chunk: int = 1000,
             arrays: bool = False) -> tuple[list[float], list[float]]:
    """``update_many`` (a Verdict per value) or ``update_arrays`` (arrays out)."""
    mon = Monitor(spec, dt=1.0)
    two = len(mon.channels) == 2
    t = np.arange(x.size, dtype=float)
    lat, values = [], []
    for s in range(0, x.size, chunk):
        sl = slice(s, s + chunk)
        kw = {"x": x[sl], "y": y[sl]} if two else {"x": x[sl]}
        t0 = time.perf_counter()
        if arrays:
            out = mon.update_arrays(t=t[sl], **kw)[1]
        else:
            out = [v.value for v in mon.update_many(t=t[sl], **kw)]
        size = min(s + chunk, x.size) - s
        lat += [(time.perf_counter() - t0) / size] * size  # per sample
        values += list(out)
    return lat, values


def run_mstlo(text: str, x: np.ndarray, y: np.ndarray, two: bool
              ) -> tuple[list[float], list[float]]:
    import mstlo_python

    mon = mstlo_python.Monitor(mstlo_python.parse_formula(text), semantics="DelayedQuantitative")
    lat, values = [], []
    xs, ys = x.tolist(), y.tolist()
    clock = time.perf_counter
    for i in range(len(xs)):
        t0 = clock()
        outs = [mon.update("x", xs[i], float(i))]
        if two:
            outs.append(mon.update("y", ys[i], float(i)))
        lat.append(clock() - t0)
        for out in outs:
            values += [float(v) for _, v in out.verdicts()]
    return lat, values


def run_rtamt(text: str, x: np.ndarray, y: np.ndarray, horizon: int
              ) -> tuple[list[float], list[float]]:
    import rtamt

    spec = rtamt.StlDiscreteTimeOnlineSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = text
    spec.parse()
    spec.pastify()
    lat, values = [], []
    for i in range(x.size):
        t0 = time.perf_counter()
        v = spec.update(i, [("x", float(x[i])), ("y", float(y[i]))])
        lat.append(time.perf_counter() - t0)
        if i >= horizon:  # the pastified value at i is the formula's at i - H
            values.append(v)
    return lat, values


def best_of(fn: Callable[[], tuple[list[float], list[float]]], repeat: int
            ) -> tuple[float, list[float], list[float]]:
    """The run with the least time inside the monitor's calls (the throughput's
    denominator: making the monitor and the bench's own loop are left out)."""
    best = None
    for _ in range(repeat):
        lat, values = fn()
        busy = float(np.sum(lat))
        if best is None or busy < best[0]:
            best = (busy, lat, values)
    assert best is not None
    return best


def episode_traces(n: int, episodes: int) -> tuple[np.ndarray, np.ndarray]:
    """``episodes x n`` paths: the bench's trace, each episode with its own noise."""
    x, y = trace(n)
    rng = np.random.default_rng(1)
    return (x + 0.02 * rng.normal(size=(episodes, n)), y + 0.02 * rng.normal(size=(episodes, n)))


def run_episodes(who: str, spec: str, X: np.ndarray, Y: np.ndarray, mstlo_text: str
                 ) -> tuple[float, list[list[float]]]:
    """Seconds inside the monitors' calls for every step of every episode, and each
    episode's values."""
    from stlopt.monitor_vector import VectorMonitor

    N, n = X.shape
    two = "y" in stlopt.stl.channels(stlopt.parse(spec))
    values: list[list[float]] = [[] for _ in range(N)]
    busy = 0.0
    clock = time.perf_counter
    if who == "vector":
        warm = VectorMonitor(spec, N, dt=1.0)  # the kernel's compilation, outside the time
        warm.update(**({"x": X[:, 0], "y": Y[:, 0]} if two else {"x": X[:, 0]}))
        vm = VectorMonitor(spec, N, dt=1.0)
        for i in range(n):
            kw = {"x": X[:, i], "y": Y[:, i]} if two else {"x": X[:, i]}
            t0 = clock()
            out = vm.update(**kw)
            busy += clock() - t0
            for e in np.flatnonzero(out.known):
                values[e].append(float(out.value[e]))
        return busy, values
    if who == "monitors":
        mons = [Monitor(spec, dt=1.0) for _ in range(N)]
        xs, ys = X.tolist(), Y.tolist()
        for i in range(n):
            t0 = clock()
            outs = [mons[e].update(float(i), x=xs[e][i], y=ys[e][i]) if two else
                    mons[e].update(float(i), x=xs[e][i]) for e in range(N)]
            busy += clock() - t0
            for e, out in enumerate(outs):
                values[e] += [v.value for v in out]
        return busy, values
    import mstlo_python

    formula = mstlo_python.parse_formula(mstlo_text)
    mons = [mstlo_python.Monitor(formula, semantics="DelayedQuantitative") for _ in range(N)]
    xs, ys = X.tolist(), Y.tolist()
    for i in range(n):
        t0 = clock()
        outs = []
        for e in range(N):
            outs.append((e, mons[e].update("x", xs[e][i], float(i))))
            if two:
                outs.append((e, mons[e].update("y", ys[e][i], float(i))))
        busy += clock() - t0
        for e, out in outs:
            values[e] += [float(v) for _, v in out.verdicts()]
    return busy, values


def episodes_table(rows: list[tuple[str, str, str, str]], counts: list[int], n: int,
                   have_mstlo: bool) -> list[tuple[str, int, str, float, str]]:
    table = []
    for name, ours, mstlo_text, _ in rows:
        for N in counts:
            X, Y = episode_traces(n, N)
            want = []
            for e in range(N):
                sig = stlopt.robustness(ours, stlopt.Trace.from_arrays(dt=1.0, x=X[e], y=Y[e]),
                                        at="all")
                want.append(np.asarray(sig.values)[: sig.n_complete])
            whos = ["vector", "monitors"] + (["mstlo"] if have_mstlo else [])
            for who in whos:
                busy, values = run_episodes(who, ours, X, Y, mstlo_text)
                same = all(len(v) == w.size and np.allclose(v, w, rtol=0, atol=1e-9)
                           for v, w in zip(values, want, strict=True))
                label = {"vector": "stlopt VectorMonitor (1 call a step)",
                         "monitors": f"{N} stlopt Monitor objects",
                         "mstlo": f"{N} mstlo-python 0.2.2 monitors"}[who]
                table.append((name, N, label, N * n / busy, "yes" if same else "NO"))
    return table


def importable(name: str) -> bool:
    try:
        __import__(name)
    except ImportError:
        return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=3000)
    ap.add_argument("--rtamt-samples", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--windows", default="10,100,1000,10000")
    ap.add_argument("--peers", default="mstlo,rtamt")
    ap.add_argument("--paper-only", action="store_true")
    ap.add_argument("--chunk", type=int, default=10000, help="update_arrays' chunk")
    ap.add_argument("--episodes", default="", help="e.g. 64,1024: the vector table")
    ap.add_argument("--episode-samples", type=int, default=2000)
    ap.add_argument("--episode-window", type=int, default=100,
                    help="the vector table's shapes: this window (and the paper spec)")
    args = ap.parse_args()
    windows = [int(w) for w in args.windows.split(",") if w]
    peers = [p for p in args.peers.split(",") if p]
    have_mstlo = "mstlo" in peers and importable("mstlo_python")
    have_rtamt = "rtamt" in peers and importable("rtamt")
    rows = shapes(windows)
    if args.paper_only:
        rows = rows[-1:]
    table = []
    load0 = os.getloadavg()[0]
    for name, ours, mstlo_text, rtamt_text in rows:
        n = args.samples
        two = "y" in stlopt.stl.channels(stlopt.parse(ours))
        x, y = trace(n)
        sig = stlopt.robustness(ours, stlopt.Trace.from_arrays(dt=1.0, x=x, y=y), at="all")
        want = np.asarray(sig.values)[: sig.n_complete]
        horizon = Monitor(ours, dt=1.0).horizon
        runs = [("stlopt update", partial(run_update, ours, x, y), n),
                ("stlopt update_many (1000)", partial(run_many, ours, x, y), n),
                (f"stlopt update_arrays ({args.chunk})",
                 partial(run_many, ours, x, y, args.chunk, arrays=True), n)]
        if have_mstlo:
            runs.append(("mstlo-python 0.2.2", partial(run_mstlo, mstlo_text, x, y, two), n))
        if have_rtamt and horizon < args.rtamt_samples:
            m = args.rtamt_samples
            runs.append(("RTAMT online (Python)",
                         partial(run_rtamt, rtamt_text, x[:m], y[:m], horizon), m))
        for who, fn, count in runs:
            busy, lat, values = best_of(fn, args.repeat)
            ref = want[: len(values)] if count == n else np.asarray(stlopt.robustness(
                ours, stlopt.Trace.from_arrays(dt=1.0, x=x[:count], y=y[:count]),
                at="all").values)[: max(count - horizon, 0)]
            got = np.asarray(values, dtype=float)
            same = got.size == ref.size and np.allclose(got, ref, rtol=0, atol=1e-9)
            lat_us = np.asarray(lat) * 1e6
            table.append((name, who, np.median(lat_us), lat_us.mean(), np.percentile(lat_us, 99),
                          count / busy,
                          "yes" if same else f"NO ({got.size} values, {ref.size} expected)"))
    load1 = os.getloadavg()[0]
    print(f"{args.samples} samples a row (RTAMT: {args.rtamt_samples}), best of {args.repeat}; "
          f"load average {load0:.2f} at the start, {load1:.2f} at the end, on "
          f"{os.cpu_count()} cores\n")
    print("| formula (window in samples) | monitor | latency / sample median (us) | mean (us) | "
          "p99 (us) | samples / s | values = offline |")
    print("|---|---|---:|---:|---:|---:|---|")
    for name, who, med, mean, p99, rate, same in table:
        print(f"| {name} | {who} | {med:,.2f} | {mean:,.2f} | {p99:,.2f} | {rate:,.0f} | {same} |")
    counts = [int(c) for c in args.episodes.split(",") if c]
    if counts:
        keep = [r for r in rows if r[0].endswith(f"w = {args.episode_window}")
                or r[0].startswith("paper")]
        vec = episodes_table(keep, counts, args.episode_samples, have_mstlo)
        print(f"\n{args.episode_samples} steps of every episode; load average "
              f"{os.getloadavg()[0]:.2f} at the end\n")
        print("| formula (window in samples) | episodes | monitor | samples / s (all "
              "episodes) | values = offline |")
        print("|---|---:|---|---:|---|")
        for name, N, who, rate, same in vec:
            print(f"| {name} | {N} | {who} | {rate:,.0f} | {same} |")


if __name__ == "__main__":
    main()
