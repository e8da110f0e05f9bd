"""The measured audit of the seed paper's Table I (docs/semantics.md section 6).

Each property is a search for counter-examples; a cell holds the verdict, the cases
tried, the counter-examples found and the worst one (small and printable). A "yes"
means none was found in the cases tried, not a proof.

- sound: the sign agrees with the Boolean semantics (positive on a violating trace,
  or negative on a satisfying one, is a counter-example); random formulas and traces,
  and random parameter sets of the planar paper task.
- weakly smooth: along random segments between two traces, the value and its
  directional derivative (autograd on torch; finite differences where there is none)
  are sampled finely; a jump that does not shrink when the step is refined ten-fold
  is a discontinuity (of the value, or of the gradient).
- converges: gradient ascent (Adam, torch) from random starts on the planar paper
  task; a counter-example is a start that neither reaches a satisfying trace nor
  improves, or whose gradient vanishes (stalls) before reaching one.
- shadow-lifting: raising one non-minimal conjunct must raise a conjunction's value
  (and lowering a non-maximal disjunct must lower a disjunction's); and moving a
  waypoint part of the way towards its region (not yet inside) must raise the paper
  task's value.
- scale-invariant: scaling every predicate by c > 0 must scale the value by c.
"""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import Error
from ..semantics import METRICS, robustness, satisfied
from ..stl.ast import And, BinOp, Const, Formula, Or, Predicate, Var
from ..stl.printer import to_text
from ..tasks import paper_task
from ..trace import Trace
from .generate import random_formula, random_trace_arrays

__all__ = ["Cell", "PROPERTIES", "audit", "AUDITED_METRICS"]

PROPERTIES = ("weakly_smooth", "sound", "converges", "shadow_lifting", "scale_invariant")
# the metrics the seed paper makes claims for (a metric entry with claims is audited)
AUDITED_METRICS = METRICS.audited()


@dataclass
class Cell:
    metric: str
    prop: str
    verdict: bool | None  # None: not measurable for this metric (shown as n/a)
    tried: int = 0
    counterexamples: int = 0
    worst: str = ""
    claimed: bool | None = None
    note: str = ""
    _worst_score: float = field(default=-math.inf, repr=False)

    def found(self, score: float, text: str) -> None:
        self.counterexamples += 1
        if score > self._worst_score:
            self._worst_score, self.worst = score, text

    def public(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("_worst_score")
        return d


def _value(f: Formula, tr: Trace, metric: str, **kw: Any) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(robustness(f, tr, metric, **{**METRICS[metric].audit_params, **kw}))


def _cases(rng: random.Random, nrng: np.random.Generator, metric: str, n: int, *,
           smooth: bool = False) -> list[tuple[Formula, dict[str, np.ndarray], Trace]]:
    out = []
    while len(out) < n:
        f = random_formula(rng, depth=2, dt=1.0, smooth=smooth)
        if not METRICS[metric].accepts(f):
            continue
        data = random_trace_arrays(nrng, 30)
        data = {k: v / (2 * max(1e-9, np.abs(v).max())) for k, v in data.items()}
        from ..stl.transforms import horizon

        if horizon(f) > 29:
            continue
        out.append((f, data, Trace.from_arrays(dt=1.0, **data)))
    return out


def _short(f: Formula, data: dict[str, np.ndarray], extra: str) -> str:
    used = sorted({c for c in data if c in to_text(f)})
    vals = "; ".join(f"{c}={np.round(data[c][:8], 3).tolist()}..." for c in used)
    return f"{to_text(f)} on {vals}: {extra}"


# ------------------------------------------------------------------ sound
def check_sound(metric: str, n: int, rng: random.Random, nrng: np.random.Generator) -> Cell:
    """The paper's definition: r > 0 iff satisfied. The note splits the two ways to
    fail: positive on a violating trace (optimistic) and negative on a satisfying
    one (conservative, the price of an under-approximation)."""
    cell = Cell(metric, "sound", True)
    counts = {"optimistic": 0, "conservative": 0}

    def judge(v: float, sat: bool, text: Callable[[], str]) -> None:
        cell.tried += 1
        if v > 0 and not sat:
            counts["optimistic"] += 1
            cell.found(abs(v) + 1.0, text())  # optimistic errors rank first
        elif v < 0 and sat:
            counts["conservative"] += 1
            cell.found(abs(v), text())

    for f, data, tr in _cases(rng, nrng, metric, n):
        v = _value(f, tr, metric)
        sat = bool(satisfied(f, tr))
        judge(v, sat, lambda f=f, data=data, v=v, sat=sat: _short(
            f, data, f"value {v:.4g}, satisfied {sat}"))
    task = paper_task()
    env = task.make_env("planar")
    P = task.from_unit(nrng.uniform(size=(max(20, n // 4), task.dim)))
    P[: len(P) // 2] = task.from_unit(np.clip(task.to_unit(task.nominal) + 0.08 * nrng.normal(
        size=(len(P) // 2, task.dim)), 0, 1))  # near the nominal: close calls
    traces = env.run_batch(P)
    for i in range(len(P)):
        tr = Trace.from_arrays(dt=traces.dt, bounds=traces.bounds,
                               **{k: v[i] for k, v in traces.channels.items()})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            v = float(robustness(task.formula, tr, metric))
        sat = bool(satisfied(task.formula, tr))
        p = ", ".join(f"{k}={x:.3g}" for k, x in zip(task.param_names, P[i], strict=True))
        judge(v, sat, lambda p=p, v=v, sat=sat: f"paper task at {p}: value {v:.4g}, "
                                                f"satisfied {sat}")
    cell.verdict = cell.counterexamples == 0
    cell.note = (f"positive on a violating trace: {counts['optimistic']}, negative on a "
                 f"satisfying one: {counts['conservative']}")
    return cell


# ------------------------------------------------------------------ scale invariance
def _scaled(f: Formula, c: float) -> Formula:
    """Every predicate ``lhs op rhs`` as ``c * lhs op c * rhs`` (robustness times c)."""
    from ..stl.transforms import map_children

    def walk(g: Formula) -> Formula:
        if isinstance(g, Predicate):
            return Predicate(BinOp("*", Const(c), g.lhs), g.op, BinOp("*", Const(c), g.rhs))
        return map_children(g, walk)

    return walk(f)


def check_scale(metric: str, n: int, rng: random.Random, nrng: np.random.Generator) -> Cell:
    cell = Cell(metric, "scale_invariant", True)
    for f, data, tr in _cases(rng, nrng, metric, n):
        c = float(rng.choice([0.1, 0.5, 2.0, 3.0, 10.0]))
        v, vc = _value(f, tr, metric), _value(_scaled(f, c), tr, metric)
        cell.tried += 1
        if not all(map(math.isfinite, (v, vc))):
            continue
        err = abs(vc - c * v)
        if err > 1e-9 * (1 + abs(c * v)):
            cell.found(err / (1 + abs(c * v)),
                       _short(f, data, f"c={c:g}: value {v:.4g}, scaled {vc:.4g} != {c * v:.4g}"))
    cell.verdict = cell.counterexamples == 0
    return cell


# ------------------------------------------------------------------ shadow lifting
def check_shadow(metric: str, n: int, rng: random.Random, nrng: np.random.Generator) -> Cell:
    cell = Cell(metric, "shadow_lifting", True)
    names = [f"a{i}" for i in range(6)]
    for _ in range(n):
        m = rng.randint(2, 5)
        vals = nrng.uniform(-0.9, 0.9, size=m).round(3)
        j = int(np.argmax(vals))
        if vals[j] == vals.min():
            continue
        delta = 0.05
        conj = And(tuple(Predicate(Var(names[i]), ">", Const(0.0)) for i in range(m)))
        disj = Or(conj.children)
        for f, up in ((conj, True), (disj, False)):
            k = j if up else int(np.argmin(vals))
            if not up and vals[k] == vals.max():
                continue
            moved = vals.copy()
            moved[k] += delta if up else -delta
            if abs(moved[k]) < 1e-9:  # not onto a branch point (AGM switches at 0)
                continue
            before = Trace.from_arrays(dt=1.0, **{names[i]: [vals[i]] for i in range(m)})
            after = Trace.from_arrays(dt=1.0, **{names[i]: [moved[i]] for i in range(m)})
            v0, v1 = _value(f, before, metric), _value(f, after, metric)
            cell.tried += 1
            changed = v1 > v0 if up else v1 < v0
            if not changed:
                op = "AND" if up else "OR"
                how = "raising" if up else "lowering"
                cell.found(delta, f"{op}{vals.tolist()}: {how} argument {k} by {delta} "
                                  f"leaves the value at {v0:.4g} -> {v1:.4g}")
    # partial progress towards a region on the paper task
    task = paper_task()
    env = task.make_env("planar")
    centres = {"x1": 0.65, "y1": 0.20, "x2": 0.40, "y2": 0.00, "x3": 0.60, "y3": -0.20}
    good = task.params_from({"d1": 3.5, "d2": 5.5, **centres})
    for _ in range(max(5, n // 10)):
        i = rng.randint(1, 3)
        start = good.copy()
        k = task.param_names.index(f"x{i}"), task.param_names.index(f"y{i}")
        direction = nrng.normal(size=2)
        direction /= np.linalg.norm(direction)
        start[list(k)] = good[list(k)] + 0.15 * direction  # outside its region
        part = good.copy()
        part[list(k)] = good[list(k)] + 0.10 * direction  # closer, still outside
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            v0 = float(robustness(task.formula, env.run(start), metric))
            v1 = float(robustness(task.formula, env.run(part), metric))
        cell.tried += 1
        if not v1 > v0:
            cell.found(1.0, f"paper task, waypoint {i} moved from 0.15 m to 0.10 m of its region "
                            f"centre: value {v0:.4g} -> {v1:.4g}")
    cell.verdict = cell.counterexamples == 0
    return cell


# ------------------------------------------------------------------ weak smoothness
def _segment_values(f: Formula, A: dict[str, np.ndarray], B: dict[str, np.ndarray], s: np.ndarray,
                    metric: str) -> tuple[np.ndarray, np.ndarray | None]:
    """Values along (1-s) A + s B, and directional derivatives where torch gives them."""
    chans = {k: (1 - s)[:, None] * A[k][None] + s[:, None] * B[k][None] for k in A}
    tr = Trace.from_arrays(dt=1.0, **chans)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = np.asarray(robustness(f, tr, metric, **METRICS[metric].audit_params), dtype=float)
    if not METRICS[metric].differentiable:
        return v, None
    import torch

    st = torch.tensor(s, dtype=torch.float64, requires_grad=True)
    tchans = {k: (1 - st)[:, None] * torch.tensor(A[k])[None] + st[:, None] *
              torch.tensor(B[k])[None] for k in A}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = robustness(f, Trace.from_arrays(dt=1.0, **tchans), metric,
                         **METRICS[metric].audit_params)
    if not out.requires_grad:  # predicates over constants only: a constant value
        return v, np.zeros_like(s)
    (g,) = torch.autograd.grad(out.sum(), st)
    return v, g.numpy()


def _jump(y: np.ndarray, s: np.ndarray, refine: Callable[[np.ndarray], np.ndarray]
          ) -> tuple[float, float]:
    """The largest step of y, and the step at the same place with a 10x finer grid."""
    d = np.abs(np.diff(y))
    i = int(np.argmax(d))
    fine = np.linspace(s[i], s[i + 1], 11)
    return float(d[i]), float(np.abs(np.diff(refine(fine))).max())


def _smooth_case(f: Formula, A: dict[str, np.ndarray], B: dict[str, np.ndarray],
                 s: np.ndarray, metric: str) -> tuple[float, str] | None:
    """None when the case is smooth (or not finite), else (jump size, what jumped)."""
    v, g = _segment_values(f, A, B, s, metric)
    if not np.all(np.isfinite(v)):
        return None
    big, fine = _jump(v, s, lambda q: _segment_values(f, A, B, q, metric)[0])
    if big > 1e-6 and fine > 0.5 * big:
        return big, "value"
    if g is None:  # no autograd: finite differences of the value
        g = np.gradient(v, s)

        def grad_at(q: np.ndarray) -> np.ndarray:
            return np.gradient(_segment_values(f, A, B, q, metric)[0], q)
    else:
        def grad_at(q: np.ndarray) -> np.ndarray:
            out = _segment_values(f, A, B, q, metric)[1]
            assert out is not None
            return out
    if not np.all(np.isfinite(g)):
        return None
    big, fine = _jump(g, s, grad_at)
    if big > 1e-6 * (1 + np.abs(g).max()) and fine > 0.5 * big:
        return big, "gradient"
    return None


def check_smooth(metric: str, n: int, rng: random.Random, nrng: np.random.Generator) -> Cell:
    cell = Cell(metric, "weakly_smooth", True)
    s = np.linspace(0, 1, 201)
    for f, A, _ in _cases(rng, nrng, metric, n, smooth=True):
        B = random_trace_arrays(nrng, 30)
        B = {k: v / (2 * max(1e-9, np.abs(v).max())) for k, v in B.items()}
        cell.tried += 1
        found = _smooth_case(f, A, B, s, metric)
        if found is not None:
            big, what = found
            cell.found(big, _short(f, A, f"the {what} jumps by {big:.3g} along a segment"))
    cell.verdict = cell.counterexamples == 0
    return cell


# ------------------------------------------------------------------ convergence
def check_converges(metric: str, n: int, rng: random.Random, nrng: np.random.Generator,
                    steps: int = 60) -> Cell:
    from ..optim.gradient import Adam

    cell = Cell(metric, "converges", None)
    if not METRICS[metric].differentiable:  # not measured, and shown so (n/a), never as a "no"
        cell.note = "not measured: the metric has no gradient, so gradient ascent cannot run"
        return cell
    import torch

    task = paper_task()
    env = task.make_env("planar")
    lower, upper = torch.tensor(task.lower), torch.tensor(task.upper)
    reached = stalled = 0
    for trial in range(n):
        opt = Adam(task.dim, seed=trial, x0=nrng.uniform(size=task.dim), lr=0.03)
        first = None
        ok = False
        for _ in range(steps):
            x = opt.ask()
            xt = torch.tensor(x, requires_grad=True)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                tr = env.run(lower + xt * (upper - lower))
                value = robustness(task.formula, tr, metric)
            value.backward()
            if first is None:
                first = float(value.detach())
            if bool(satisfied(task.formula, Trace.from_arrays(
                    dt=tr.dt, **{k: v.detach().numpy() for k, v in tr.channels.items()}))):
                ok = True
                break
            grad = xt.grad.numpy()
            if not np.any(grad):
                stalled += 1
                break
            opt.tell(x, float(value.detach()), grad=grad)
        cell.tried += 1
        if ok:
            reached += 1
        else:
            why = "the gradient vanished" if not np.any(grad) else f"not satisfied in {steps} steps"
            cell.found(1.0, f"start {np.round(task.from_unit(opt.x0), 3).tolist()}: {why} "
                            f"(value {first:.3g} -> {float(value.detach()):.3g})")
    cell.note = f"reached a satisfying trace from {reached}/{n} starts, stalled {stalled}"
    cell.verdict = reached == n
    return cell


CHECKS = {"weakly_smooth": check_smooth, "sound": check_sound, "converges": check_converges,
          "shadow_lifting": check_shadow, "scale_invariant": check_scale}


def audit(metrics: tuple[str, ...] | None = None, *, samples: int = 100, seed: int = 0,
          properties: tuple[str, ...] = PROPERTIES,
          progress: Callable[[str, str], None] | None = None) -> list[Cell]:
    """Every (metric, property) cell; ``samples`` random cases per cell (fewer gradient
    ascents: ``max(4, samples // 10)`` starts)."""
    cells = []
    metrics = METRICS.audited() if metrics is None else metrics
    for metric in metrics:
        METRICS[metric]  # unknown names fail here, with suggestions
        for prop in properties:
            if prop not in CHECKS:
                raise Error(f"unknown property {prop!r}; properties: {', '.join(PROPERTIES)}")
            if progress is not None:
                progress(metric, prop)
            rng = random.Random(f"{seed}/{metric}/{prop}")
            nrng = np.random.default_rng([seed, len(metric), PROPERTIES.index(prop)])
            n = max(4, samples // 10) if prop == "converges" else samples
            cell = CHECKS[prop](metric, n, rng, nrng)
            cell.claimed = METRICS[metric].claims.get(prop)
            cells.append(cell)
    return cells
