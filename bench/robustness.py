"""Robustness speed: the paper task's specification, full signal, every metric.

    python bench/robustness.py [--sizes 1e3,1e4,1e5,1e6] [--rtamt-max 1e6] [--repeat 3]
                               [--metrics space,time,...] [--no-torch] [--no-stljax]
                               [--widths 10,100,1000,10000] [--width-t 1e6]

Part 1: a 2-D trace at 100 Hz (a smooth random path through the workspace) of T
samples, the full robustness signal (a value at every sample) under every metric,
best of ``--repeat`` runs, and the peak memory of one evaluation at the largest T.
Space robustness (the fused offline program, `semantics.kernels.offline`) is compared
with the evaluator's NumPy walk (``space, walk``: the route before it) and with RTAMT's
discrete-time offline monitor in the same run (once per size, up to ``--rtamt-max``),
values checked equal.

Part 2: value plus gradient on torch for a batch of 256 traces of 1600 samples, per
differentiable metric, and the same with stljax (its logsumexp and softmax
approximations, on JAX CPU) where stljax can be imported.

Part 3: cost against the window width (``--widths``) at a fixed T (``--width-t``):
``F[0, b] x > 0 & G[0, b] x > 0`` for every metric; flat but for NEW.

Part 4: until and release under space robustness (``--until-sizes``): the fused
program, the walk's O(T) route, the walk's offset loop (O(T b)) and RTAMT (up to
``--until-rtamt-max``), values checked equal.
Prints tables; run by hand, not by CI.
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
from stlopt.episodes import paper_spec_text
from stlopt.tasks import paper_task

BOUNDS = dict(paper_task().channel_bounds)

METRIC_KW = {"agm": {}}


def trace_arrays(T: int, seed: int = 0, batch: tuple[int, ...] = ()) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.01
    ph = rng.uniform(0, 6, size=(*batch, 2, 1))
    x = 0.5 + 0.15 * np.sin(0.31 * t + ph[..., 0, :]) + 0.01 * rng.normal(size=(*batch, T))
    y = 0.2 * np.sin(0.53 * t + ph[..., 1, :]) + 0.01 * rng.normal(size=(*batch, T))
    return np.clip(x, *BOUNDS["x"]), np.clip(y, *BOUNDS["y"])


def rtamt_spec_text() -> str:
    def region(xl, xh, yl, yh):
        return f"((x > {xl}) and (x < {xh}) and (y > {yl}) and (y < {yh}))"

    a = region(0.60, 0.70, 0.15, 0.25)
    b = region(0.35, 0.45, -0.05, 0.05)
    c = region(0.55, 0.65, -0.25, -0.15)
    return (f"(eventually[300:400] {a}) and (eventually[800:1000] {b}) and "
            f"(eventually[1300:1500] {c})")


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def time_rtamt(x: np.ndarray, y: np.ndarray, text: str | None = None
               ) -> tuple[float, np.ndarray]:
    """RTAMT's discrete-time offline monitor on ``text`` (default: the paper spec)."""
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = rtamt_spec_text() if text is None else text
    spec.parse()
    data = {"time": list(range(len(x))), "x": x.tolist(), "y": y.tolist()}
    start = time.perf_counter()
    out = spec.evaluate(data)
    return time.perf_counter() - start, np.array([v for _, v in out])


def part1(args: argparse.Namespace, formula: stlopt.Formula) -> None:
    metrics = args.metrics.split(",")
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    table: dict[str, dict[int, float]] = {m: {} for m in metrics}
    rtamt_row: dict[int, tuple[float, str]] = {}
    walk_row: dict[int, tuple[float, str]] = {}
    for size in sizes:
        x, y = trace_arrays(size)
        trace = stlopt.Trace.from_arrays(dt=0.01, x=x, y=y, bounds=BOUNDS)
        for m in metrics:
            secs, sig = best_of(
                lambda m=m, trace=trace: stlopt.robustness(formula, trace, m, at="all"),
                args.repeat)
            table[m][size] = secs
            if m == "space":  # the evaluator's NumPy walk, the route before the fused one
                walk_secs, walk = best_of(lambda trace=trace: walked(formula, trace),
                                          args.repeat)
                walk_row[size] = (walk_secs, "yes" if np.array_equal(walk, sig.values)
                                  else "NO")
            if m == "space" and size <= args.rtamt_max:
                theirs, ref = time_rtamt(x, y)
                same = np.allclose(sig.values, ref, rtol=0, atol=1e-12)
                rtamt_row[size] = (theirs, "yes" if same else "NO")
            print(f"  done {m} T={size}", file=sys.stderr, flush=True)
    peak = {m: peak_mib(formula, trace, m) for m in metrics}  # at the largest size
    print("\nFull robustness signal, paper specification, seconds (best of "
          f"{args.repeat}); RTAMT once; peak memory of one evaluation at T={sizes[-1]:.0e} "
          "(tracemalloc: NumPy's allocations; the trace itself excluded)")
    print(f"{'metric':<12}" + "".join(f"{'T=' + f'{s:.0e}':>12}" for s in sizes)
          + f"{'peak MiB':>12}")
    for m in metrics:
        print(f"{m:<12}" + "".join(f"{table[m][s]:>12.4f}" for s in sizes)
              + f"{peak[m]:>12.1f}")
    if walk_row:
        print(f"{'space, walk':<12}" + "".join(f"{walk_row[s][0]:>12.4f}" for s in sizes))
        print(f"{'equal':<12}" + "".join(f"{walk_row[s][1]:>12}" for s in sizes))
    if rtamt_row:
        print(f"{'RTAMT':<12}" + "".join(
            f"{rtamt_row[s][0]:>12.3f}" if s in rtamt_row else f"{'skipped':>12}" for s in sizes))
        print(f"{'speed-up':<12}" + "".join(
            f"{rtamt_row[s][0] / table['space'][s]:>11.0f}x" if s in rtamt_row and "space" in
            table else f"{'-':>12}" for s in sizes))
        print(f"{'equal':<12}" + "".join(f"{rtamt_row[s][1] if s in rtamt_row else '-':>12}"
                                           for s in sizes))


def walked(formula: stlopt.Formula, trace: stlopt.Trace) -> np.ndarray:
    """Space robustness by the evaluator's NumPy walk (``fused=False``): one array per
    node over the whole trace."""
    from stlopt.semantics.evaluator import evaluate
    from stlopt.semantics.space import Space

    return np.asarray(evaluate(formula, trace, Space(), at="all", metric_name="space",
                               fused=False).values)


def peak_mib(formula: stlopt.Formula, trace: stlopt.Trace, metric: str) -> float:
    """Peak memory allocated while evaluating the full signal once, in MiB."""
    import tracemalloc

    stlopt.robustness(formula, trace, metric, at="all")  # caches and compiled kernels first
    tracemalloc.start()
    stlopt.robustness(formula, trace, metric, at="all")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def part2(args: argparse.Namespace, formula: stlopt.Formula) -> None:
    import torch

    torch.set_num_threads(1)
    x, y = trace_arrays(1600, batch=(256,))
    print("\nTorch value + gradient, batch of 256 traces x 1600 samples, seconds (best of "
          f"{args.repeat})")
    print(f"{'metric':<12}{'stlopt':>12}")
    for m in ("space", "lse", "smooth", "agm", "new"):
        def run(m=m):
            xt = torch.tensor(x, requires_grad=True)
            yt = torch.tensor(y, requires_grad=True)
            tr = stlopt.Trace.from_arrays(dt=0.01, x=xt, y=yt, bounds=BOUNDS)
            v = stlopt.robustness(formula, tr, m)
            v.sum().backward()
            return xt.grad

        secs, grad = best_of(run, args.repeat)
        finite = bool(torch.isfinite(grad).all())
        print(f"{m:<12}{secs:>12.4f}" + ("" if finite else "  (non-finite gradient!)"))
    if args.no_stljax:
        return
    for batch in (256, 16, 1):  # stljax materialises large intermediates: shrink until it runs
        try:
            rows = stljax_bench(x[:batch], y[:batch], args.repeat)
        except Exception as exc:  # a peer that cannot run is recorded, not fatal
            print(f"stljax, batch {batch}: could not run ({type(exc).__name__}: "
                  f"{str(exc).splitlines()[0][:120]})")
            continue
        for name, secs in rows:
            print(f"{name + f' (batch {batch})':<30}{secs:>12.4f}")
        break


def part3(args: argparse.Namespace) -> None:
    """Cost against the window width at a fixed T: flat for every metric but NEW."""
    T = int(float(args.width_t))
    widths = [int(float(w)) for w in args.widths.split(",")]
    metrics = args.metrics.split(",")
    x, _ = trace_arrays(T)
    trace = stlopt.Trace.from_arrays(dt=0.01, x=x - 0.5, bounds={"x": (-0.5, 0.5)})
    rows = []
    for m in metrics:
        cells = []
        for w in widths:
            if m == "new" and T * w > args.new_max_work:
                cells.append(f"{'skipped':>12}")
                continue
            b = (w - 1) * 0.01
            spec = stlopt.parse(f"F[0, {b:.2f}] (x > 0) & G[0, {b:.2f}] (x > 0)")
            secs, _ = best_of(lambda spec=spec, m=m: stlopt.robustness(spec, trace, m, at="all"),
                              args.repeat)
            cells.append(f"{secs:>12.4f}")
            print(f"  done {m} w={w}", file=sys.stderr, flush=True)
        rows.append(f"{m:<12}" + "".join(cells))
    print(f"\nWindow width: F[0, b] (x > 0) & G[0, b] (x > 0) at T = {T:.0e}, full signal, "
          f"seconds (best of {args.repeat}); NEW is O(T + S w), S = runs of equal window minimum")
    print(f"{'metric':<12}" + "".join(f"{'w=' + str(w):>12}" for w in widths))
    print("\n".join(rows))


def part4(args: argparse.Namespace) -> None:
    """Until and release under space robustness: stlopt's O(T) route against its own
    offset loop (O(T b), what the other metrics use) and RTAMT, values checked equal."""
    from stlopt.semantics.base import AggregatorSemantics, MinMaxSemantics

    specs = {"x > 0 U[0,2] y > 0": "(x > 0) until[0:200] (y > 0)",
             "x > 0 U[1,3] y > 0": "(x > 0) until[100:300] (y > 0)",
             "x > 0 R[1,3] y > 0": "not ((not (x > 0)) until[100:300] (not (y > 0)))"}
    rows = []
    for size in (int(float(t)) for t in args.until_sizes.split(",")):
        rng = np.random.default_rng(0)
        x, y = (np.cumsum(rng.normal(size=size)) * 0.01 for _ in range(2))
        trace = stlopt.Trace.from_arrays(dt=0.01, x=x, y=y)
        for spec, theirs in specs.items():
            f = stlopt.parse(spec)
            fast, sig = best_of(lambda f=f, tr=trace: stlopt.robustness(f, tr, "space",
                                                                        at="all"), args.repeat)
            walk, _ = best_of(lambda f=f, tr=trace: walked(f, tr), args.repeat)
            linear = MinMaxSemantics.until
            MinMaxSemantics.until = AggregatorSemantics.until  # the offset loop, to compare
            try:  # (the walk: the fused program does not call the semantics' hooks)
                loop, ref = best_of(lambda f=f, tr=trace: walked(f, tr), 1)
            finally:
                MinMaxSemantics.until = linear
            same = np.array_equal(sig.values, ref)
            cell = "skipped"
            if size <= args.until_rtamt_max:
                secs, values = time_rtamt(x, y, theirs)
                agree = np.allclose(values, sig.values, rtol=0, atol=1e-12)
                cell = f"{secs:.3f}{'' if agree else ' (DIFFERS)'}"
            rows.append(f"{spec:<22}{f'{size:.0e}':>8}{fast:>12.4f}{walk:>12.4f}{loop:>12.4f}"
                        f"{cell:>14}{'yes' if same else 'NO':>8}")
            print(f"  done {spec} T={size}", file=sys.stderr, flush=True)
    print(f"\nUntil / release, space robustness, full signal, seconds (stlopt: the fused "
          f"program, and the walk's O(T) route, best of {args.repeat}; the walk's offset loop "
          "and RTAMT once)")
    print(f"{'formula':<22}{'T':>8}{'stlopt':>12}{'walk':>12}{'loop':>12}{'RTAMT':>14}"
          f"{'equal':>8}")
    print("\n".join(rows))


def stljax_bench(x: np.ndarray, y: np.ndarray, repeat: int) -> list[tuple[str, float]]:
    import jax
    import jax.numpy as jnp
    from stljax.formula import And, Eventually, GreaterThan, LessThan, Predicate

    jax.config.update("jax_enable_x64", True)
    px = Predicate("x", lambda s: s[..., 0])
    py = Predicate("y", lambda s: s[..., 1])

    def region(xl, xh, yl, yh):
        return And(And(GreaterThan(px, xl), LessThan(px, xh)),
                   And(GreaterThan(py, yl), LessThan(py, yh)))

    phi = And(And(Eventually(region(0.60, 0.70, 0.15, 0.25), interval=[300, 400]),
                  Eventually(region(0.35, 0.45, -0.05, 0.05), interval=[800, 1000])),
              Eventually(region(0.55, 0.65, -0.25, -0.15), interval=[1300, 1500]))
    sig = jnp.stack([jnp.asarray(x), jnp.asarray(y)], axis=-1)  # batch x time x 2
    rows = []
    for approx in ("logsumexp", "softmax"):
        def value(s, approx=approx):
            return jax.vmap(lambda one: phi.robustness(one, approx_method=approx,
                                                       temperature=10.0))(s).sum()

        grad = jax.jit(jax.value_and_grad(value))
        grad(sig)[1].block_until_ready()  # compile
        secs, _ = best_of(lambda grad=grad: grad(sig)[1].block_until_ready(), repeat)
        rows.append((f"stljax {approx}", secs))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e3,1e4,1e5,1e6")
    ap.add_argument("--rtamt-max", type=float, default=1e6)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--metrics", default=",".join(stlopt.METRICS))
    ap.add_argument("--no-torch", action="store_true")
    ap.add_argument("--no-stljax", action="store_true")
    ap.add_argument("--widths", default="10,100,1000,10000",
                    help="window widths (samples) of part 3; empty to skip it")
    ap.add_argument("--width-t", default="1e6", help="trace length of part 3")
    ap.add_argument("--new-max-work", type=float, default=2e10,
                    help="part 3 skips NEW where T * w exceeds this")
    ap.add_argument("--until-sizes", default="1e4,1e6",
                    help="trace lengths of part 4 (until); empty to skip it")
    ap.add_argument("--until-rtamt-max", type=float, default=1e4,
                    help="RTAMT's until is slow (about 25-50 s at T = 1e4): up to this T only")
    args = ap.parse_args()
    formula = stlopt.parse(paper_spec_text())
    part1(args, formula)
    if not args.no_torch:
        part2(args, formula)
    if args.widths:
        part3(args)
    if args.until_sizes:
        part4(args)


if __name__ == "__main__":
    main()
