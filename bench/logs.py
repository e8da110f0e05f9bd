"""Robot logs: chunked evaluation from disk, and dense time, on the paper's specification.

    python bench/logs.py [--samples 1e7] [--chunk 1048576] [--check-max 1e7]
                         [--dense 1e5,1e6] [--rtamt-dense 1e4] [--dir /tmp]

Prints, in one run:

1. chunked evaluation (`stlopt.logs.evaluate_log`) of a two-channel log of ``--samples``
   rows at 100 Hz, saved as a directory of ``.npy`` columns (``t``, ``x``, ``y``): wall
   time, samples per second, and the peak resident memory of the process that evaluated
   it (a fresh child, so the parent's arrays do not count); beside it the in-memory
   evaluation of the same data (``robustness(..., at="all")``, the current kernel) when
   ``samples <= --check-max``, with a check that the two agree bit for bit;
2. dense time (`stlopt.semantics.dense`) on the same specification with irregular stamps
   (jittered 100 Hz): hold and linear, seconds per evaluation of the whole signal, beside
   the discrete evaluation on a uniform grid of as many samples, and RTAMT's dense-time
   offline monitor (hold semantics) at ``--rtamt-dense`` samples.

Run by hand, not by CI; report the machine's load with the numbers.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import stlopt
from stlopt.episodes import paper_spec_text


def write_log(folder: Path, T: int, block: int = 1 << 22) -> None:
    """The paper task's kind of trajectory (bench/robustness.py's), written block by
    block so that writing a 1e8-row log needs no 2.4 GB in memory."""
    rng = np.random.default_rng(0)
    folder.mkdir(parents=True, exist_ok=True)
    files = {}
    for name in ("t", "x", "y"):
        fh = (folder / f"{name}.npy").open("wb")
        np.lib.format.write_array_header_2_0(
            fh, {"descr": "<f8", "fortran_order": False, "shape": (T,)})
        files[name] = fh
    for start in range(0, T, block):
        k = np.arange(start, min(start + block, T))
        t = k * 0.01
        x = 0.5 + 0.15 * np.sin(0.31 * t + 1.0) + 0.01 * rng.normal(size=k.size)
        y = 0.2 * np.sin(0.53 * t + 2.0) + 0.01 * rng.normal(size=k.size)
        for name, v in (("t", t), ("x", x), ("y", y)):
            files[name].write(v.astype("<f8").tobytes())
    for fh in files.values():
        fh.close()


def _child(folder: str, chunk: int, out: str | None, queue: multiprocessing.Queue) -> None:
    from stlopt.logs import evaluate_log

    x = np.sin(np.arange(5000) / 100.0)
    stlopt.robustness(paper_spec_text(), stlopt.Trace.from_arrays(dt=0.01, x=x, y=x),
                      at="all")  # compiled kernels first, as for the in-memory row
    start = time.perf_counter()
    r = evaluate_log(paper_spec_text(), folder, chunk=chunk, out=out, progress=False)
    wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB
    queue.put((wall, peak, r.robustness, r.min))


def part1(args: argparse.Namespace, work: Path) -> None:
    T = int(float(args.samples))
    folder = work / "log"
    start = time.perf_counter()
    write_log(folder, T)
    print(f"wrote {T:.0e} rows x 3 columns ({3 * 8 * T / 2**20:.0f} MiB) in "
          f"{time.perf_counter() - start:.1f} s")
    check = float(args.check_max) >= T
    out = str(work / "sig.npy") if check else None
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(str(folder), args.chunk, out, queue))
    proc.start()
    wall, peak, value, low = queue.get()
    proc.join()
    print(f"\n1. chunked evaluation, paper specification, {T:.0e} samples, chunk "
          f"{args.chunk} rows")
    print("| evaluation | seconds | samples / s | peak RSS (MiB) |")
    print("|---|---|---|---|")
    print(f"| chunked, from .npy columns (reads t, x, y) | {wall:.2f} | {T / wall:.3g} | "
          f"{peak:.0f} |")
    if check:
        x = np.load(folder / "x.npy")
        y = np.load(folder / "y.npy")
        trace = stlopt.Trace.from_arrays(dt=0.01, x=x, y=y)
        f = stlopt.parse(paper_spec_text())
        stlopt.robustness(f, stlopt.Trace.from_arrays(dt=0.01, x=x[:5000], y=y[:5000]),
                          at="all")  # compiled kernels first
        start = time.perf_counter()
        sig = np.asarray(stlopt.robustness(f, trace, at="all").values)
        mem = time.perf_counter() - start
        print(f"| in memory, robustness(at='all') (data already loaded) | {mem:.2f} | "
              f"{T / mem:.3g} | - |")
        same = np.array_equal(np.load(out), sig)
        print(f"\nchunked signal == in-memory signal, bit for bit: {same}; value at t0 "
              f"{value:.6g}, min over the log {low:.6g}")
        if not same:
            sys.exit("chunked and in-memory disagree")


def part2(args: argparse.Namespace) -> None:
    from stlopt.semantics.dense import dense_signal

    f = stlopt.parse(paper_spec_text())
    print("\n2. dense time, paper specification, whole signal, seconds (best of 3)")
    print("| samples | hold | linear | discrete, uniform grid | RTAMT dense (hold) |")
    print("|---|---|---|---|---|")
    sizes = [int(float(s)) for s in args.dense.split(",") if s]
    for T in sizes:
        rng = np.random.default_rng(1)
        t = np.cumsum(rng.uniform(0.005, 0.015, T))
        t -= t[0]
        x = 0.5 + 0.15 * np.sin(0.31 * t + 1.0) + 0.01 * rng.normal(size=T)
        y = 0.2 * np.sin(0.53 * t + 2.0) + 0.01 * rng.normal(size=T)
        ch = {"x": (t, x), "y": (t, y)}
        row = []
        for kind in ("hold", "linear"):
            best = np.inf
            for _ in range(3):
                start = time.perf_counter()
                dense_signal(f, ch, interpolation=kind)
                best = min(best, time.perf_counter() - start)
            row.append(best)
        trace = stlopt.Trace.from_arrays(dt=0.01, x=x, y=y)
        best = np.inf
        for _ in range(3):
            start = time.perf_counter()
            stlopt.robustness(f, trace, at="all")
            best = min(best, time.perf_counter() - start)
        row.append(best)
        rt = "-"
        if float(args.rtamt_dense) >= T:
            rt = f"{rtamt_dense(t, x, y):.3g}"
        print(f"| {T:.0e} | {row[0]:.3g} | {row[1]:.3g} | {row[2]:.3g} | {rt} |")


def rtamt_dense(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    import rtamt

    def region(xl, xh, yl, yh):
        return f"((x > {xl}) and (x < {xh}) and (y > {yl}) and (y < {yh}))"

    text = (f"(eventually[3:4] {region(0.60, 0.70, 0.15, 0.25)}) and "
            f"(eventually[8:10] {region(0.35, 0.45, -0.05, 0.05)}) and "
            f"(eventually[13:15] {region(0.55, 0.65, -0.25, -0.15)})")
    spec = rtamt.StlDenseTimeOfflineSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = text
    spec.parse()
    xs = [[float(a), float(b)] for a, b in zip(t, x, strict=True)]
    ys = [[float(a), float(b)] for a, b in zip(t, y, strict=True)]
    start = time.perf_counter()
    spec.evaluate(["x", xs], ["y", ys])
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", default="1e7", help="rows of the chunked log (1e8: 2.4 GB)")
    ap.add_argument("--chunk", type=int, default=1 << 20)
    ap.add_argument("--check-max", default="1e7",
                    help="compare with the in-memory signal up to this many rows")
    ap.add_argument("--dense", default="1e5,1e6", help="sizes of part 2")
    ap.add_argument("--rtamt-dense", default="1e4", help="RTAMT dense time up to this size")
    ap.add_argument("--dir", default=None, help="where the log is written (removed after)")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    work = Path(tempfile.mkdtemp(prefix="stlopt-logs-", dir=args.dir))
    try:
        part1(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    part2(args)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
