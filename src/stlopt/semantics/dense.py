"""Space robustness in continuous time, for signals known only at their own time stamps.

A recorded channel is a list of ``(t_i, x_i)`` with its own, irregular stamps. Between
stamps it is given one of two readings, chosen by the caller and never silently:

- ``"hold"`` (zero-order hold): ``x(t) = x_i`` on ``[t_i, t_{i+1})``, the last sample held
  to the log's end. Robustness signals stay right-continuous step functions: the
  window of ``F[a,b]`` at ``t`` meets the step ``i`` exactly when ``t`` lies in
  ``[t_i - b, t_{i+1} - a)``, so every operator maps step functions to step functions
  and the result is exact.
- ``"linear"``: ``x`` is the piecewise-linear interpolation of the samples, defined on
  ``[t_0, t_n]``. Robustness is computed exactly as a piecewise-linear function (Donze,
  Ferrere and Maler, "Efficient robust monitoring for STL", CAV 2013): a min / max of
  two such functions gains the points where they cross, and ``sup`` of ``f`` over
  ``[t + a, t + b]`` is ``max(f(t + a), f(t + b), max of the vertices of f inside)``,
  which is linear between the times ``s_i - a`` and ``s_i - b`` where a vertex enters or
  leaves the window, plus crossings. Predicates must then be affine in the channels
  (``abs`` is allowed: it gains the zero crossings); a product of channels is not
  piecewise linear and is refused.

A mapping ``{channel: reading}`` reads each channel its own way (a gear held, a speed
linear); the signals then jump where a held channel does and are linear between
(`Jumpy`, below), which covers both readings at once.

Both readings cover the space metric's fragment without until / release and past-time
operators (those are refused with the reason); docs/logs.md states the semantics and
docs/semantics.md section 5 is unchanged. Times here are relative to the log's origin;
the value at one time needs ``t + horizon`` inside the log, as the discrete evaluator does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from ..errors import EvaluationError, HorizonError, UnknownChannelError, did_you_mean
from ..stl import ast
from ..stl.printer import to_text
from ..stl.transforms import channels as formula_channels
from ..stl.transforms import horizon

__all__ = ["Piecewise", "Jumpy", "INTERPOLATIONS", "dense_robustness", "dense_signal"]

INTERPOLATIONS = ("hold", "linear")
# relative tolerance for window events of held signals: 1e-13 of the log's time scale
# (1e-9 s an hour into a log), hundreds of ulps and far below any recorder's resolution
_TOL = 1e-13


@dataclass(frozen=True)
class Piecewise:
    """A signal on ``[t[0], end]``: linear between the vertices ``(t, v)``, or (``hold``)
    ``v[i]`` on ``[t[i], t[i+1])`` and ``v[-1]`` on ``[t[-1], end]``."""

    t: np.ndarray
    v: np.ndarray
    end: float
    kind: str

    @property
    def start(self) -> float:
        return float(self.t[0])

    def at(self, x: float | np.ndarray) -> np.ndarray:
        """Values at times ``x`` inside the domain."""
        if self.kind == "linear":
            return np.interp(x, self.t, self.v)
        # a step that starts within the tolerance after x has started (its start is a
        # stamp minus a bound, rounded: see window_max)
        tol = _TOL * max(1.0, abs(self.start), abs(self.end))
        return self.v[np.clip(np.searchsorted(self.t, np.asarray(x) + tol, side="right") - 1,
                              0, None)]

    def clip(self, lo: float, hi: float) -> Piecewise:
        """The same signal on ``[lo, hi]`` (inside its domain)."""
        if self.kind == "linear":
            t = np.unique(np.concatenate([[lo], self.t[(self.t > lo) & (self.t < hi)], [hi]]))
        else:
            tol = _TOL * max(1.0, abs(lo), abs(hi))
            t = np.unique(np.concatenate(
                [[lo], np.minimum(self.t[(self.t > lo) & (self.t <= hi + tol)], hi)]))
        return Piecewise(t, self.at(t), hi, self.kind)


# ------------------------------------------------------------------ pointwise algebra
def _same_grid(sigs: list[Piecewise]) -> bool:
    """Whether the signals share their breakpoints and domain (channels with one set of
    stamps, and everything computed pointwise from them): then values combine directly,
    without merging grids or interpolating, which is most of the cost otherwise."""
    first = sigs[0]
    return all(s.t is first.t or (s.end == first.end and s.t.shape == first.t.shape
                                  and np.array_equal(s.t, first.t)) for s in sigs[1:])


def _common(sigs: list[Piecewise]) -> tuple[np.ndarray, float]:
    """The breakpoints of every signal on their common domain ``[lo, hi]``: vertices and
    both ends (linear), or step starts (hold, where a step may start at ``hi``)."""
    if _same_grid(sigs):
        return sigs[0].t, sigs[0].end
    lo = max(s.start for s in sigs)
    hi = min(s.end for s in sigs)
    if sigs[0].kind == "hold":
        # a step may start at hi (a one-point step), or a rounding after it (see at)
        tol = _TOL * max(1.0, abs(lo), abs(hi))
        inner = np.concatenate([s.t[(s.t > lo) & (s.t <= hi + tol)] for s in sigs])
        grid = np.unique(np.concatenate([[lo], np.minimum(inner, hi)]))
        return grid[np.concatenate([[True], np.diff(grid) > tol])], hi
    inner = np.concatenate([s.t[(s.t > lo) & (s.t < hi)] for s in sigs])
    return np.unique(np.concatenate([[lo], inner, [hi]])), hi


def _crossings(t: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Times strictly inside segments where the linear ``d`` changes sign."""
    i = np.flatnonzero(d[:-1] * d[1:] < 0)
    return t[i] + (t[i + 1] - t[i]) * (d[i] / (d[i] - d[i + 1]))


def extreme(sigs: list[Piecewise], *, upper: bool) -> Piecewise:
    """The pointwise max (``upper``) or min of signals of one kind, exactly."""
    pick = np.maximum if upper else np.minimum
    out = sigs[0]
    for other in sigs[1:]:
        if _same_grid([out, other]):
            grid, end, a, b = out.t, out.end, out.v, other.v
        else:
            grid, end = _common([out, other])
            a, b = out.at(grid), other.at(grid)
        if out.kind == "linear":
            cross = _crossings(grid, a - b)
            if cross.size:
                grid = np.sort(np.concatenate([grid, cross]))
                a, b = out.at(grid), other.at(grid)
        out = Piecewise(grid, pick(a, b), end, out.kind)
    return out


def _combine(x: Piecewise | float, y: Piecewise | float, fn: object) -> Piecewise:
    """``fn`` pointwise (arithmetic, exact for hold and for affine linear)."""
    if isinstance(y, float):
        return Piecewise(x.t, fn(x.v, y), x.end, x.kind)  # type: ignore[operator,union-attr]
    if isinstance(x, float):
        return Piecewise(y.t, fn(x, y.v), y.end, y.kind)  # type: ignore[operator]
    if _same_grid([x, y]):
        return Piecewise(x.t, fn(x.v, y.v), x.end, x.kind)  # type: ignore[operator]
    grid, end = _common([x, y])
    return Piecewise(grid, fn(x.at(grid), y.at(grid)), end, x.kind)  # type: ignore[operator]


# ------------------------------------------------------------------ windows
def _range_max(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``max(v[lo_j : hi_j + 1])`` for each j (``-inf`` where empty), in O(n log n) time
    and O(n) memory: a sparse table built one level at a time, each query answered at
    the level of its length."""
    out = np.full(lo.shape, -np.inf)
    length = hi - lo + 1
    ok = length > 0
    if not ok.any():
        return out
    level = np.zeros(lo.shape, dtype=np.int64)
    level[ok] = np.floor(np.log2(length[ok])).astype(np.int64)
    table = v.astype(float, copy=True)
    for k in range(int(level.max()) + 1):
        q = ok & (level == k)
        if q.any():
            out[q] = np.maximum(table[lo[q]], table[hi[q] - (1 << k) + 1])
        width = 1 << k
        table = np.maximum(table[:-width], table[width:]) if table.size > width else table
    return out


def window_max(f: Piecewise, a: float, b: float) -> Piecewise:
    """``g(t) = sup of f over [t + a, t + b]`` on ``[f.start, f.end - b]``.

    The caller has checked the horizon; ``end - b`` a rounding below ``start`` (a window
    that spans the log exactly, ``0.1 + 0.2`` against ``0.3``) is the one point ``start``."""
    lo, hi = f.start, max(f.start, f.end - b)
    if f.kind == "hold":
        nxt = np.append(f.t[1:], np.inf)  # the last step reaches the end (inclusive)
        enter, leave = f.t - b, nxt - a  # step i is in the window for t in [enter, leave)
        # an event is a stamp minus a bound, rounded: 0.4 - 0.3 is 0.10000000000000003,
        # not the stamp 0.1 where the step before it ends, which would leave a step of one
        # ulp with neither sample in the window and give a wrong value at t = 0.1 itself.
        # Events closer than TOL are one event, with every step they bring.
        tol = _TOL * max(1.0, abs(lo), abs(f.end), b)
        cand = np.concatenate([[lo], enter, leave])
        e = np.unique(np.clip(cand[(cand >= lo - tol) & (cand <= hi + tol)], lo, hi))
        e = e[np.concatenate([[True], np.diff(e) > tol])]
        first = np.searchsorted(leave, e + tol, side="right")
        last = np.searchsorted(enter, e + tol, side="right") - 1
        v = _range_max(f.v, first, last)
        change = np.concatenate([[True], v[1:] != v[:-1]])  # steps of one value are one
        return Piecewise(e[change], v[change], hi, "hold")
    s = f.t
    cand = np.concatenate([[lo, hi], s - a, s - b])
    e = np.unique(cand[(cand >= lo) & (cand <= hi)])
    ends = extreme([Piecewise(e, f.at(e + a), hi, "linear"),
                    Piecewise(e, f.at(e + b), hi, "linear")], upper=True)
    if e.size == 1:  # a one-point domain (the horizon spans the log): no pieces, so the
        # vertices inside the window are taken directly
        inside = f.v[(s >= lo + a) & (s <= lo + b)]
        top = max(float(ends.v.max()), float(inside.max()) if inside.size else -math.inf)
        return Piecewise(ends.t[:1], np.array([top]), hi, "linear")
    mid = (e[:-1] + e[1:]) / 2  # the vertices strictly inside the window on each piece
    inside = _range_max(f.v, np.searchsorted(s - a, mid, side="left"),
                        np.searchsorted(s - b, mid, side="right") - 1)
    g, h = ends.t, ends.v
    piece = np.clip(np.searchsorted(e, g, side="right") - 1, 0, mid.size - 1)
    m = inside[piece]
    # a segment of g lies in one piece: the one of its left end
    d0, d1 = h[:-1] - m[:-1], h[1:] - m[:-1]
    i = np.flatnonzero(d0 * d1 < 0)
    cross_t = g[i] + (g[i + 1] - g[i]) * (d0[i] / (d0[i] - d1[i]))
    t = np.concatenate([g, cross_t])
    v = np.concatenate([np.maximum(h, m), m[i]])
    order = np.argsort(t, kind="stable")
    return Piecewise(t[order], v[order], hi, "linear")


def _negate(f: Piecewise) -> Piecewise:
    return Piecewise(f.t, -f.v, f.end, f.kind)


# ------------------------------------------------------------------ the recursion
def _constant(value: float, like: Piecewise) -> Piecewise:
    t = np.array([like.start]) if like.kind == "hold" else np.array([like.start, like.end])
    return Piecewise(t, np.full(t.size, float(value)), like.end, like.kind)


S = TypeVar("S")  # the signal type a walk computes with: Piecewise or Jumpy
_Ufunc = Callable[..., np.ndarray]  # np.add, np.subtract, ...


class _Walk(Generic[S]):
    """The recursion over a formula shared by the two dense evaluators: expressions,
    predicates, Boolean and temporal operators, on signals whose primitives (negation,
    pointwise extremum, window maximum, arithmetic) the subclass supplies."""

    def __init__(self, signals: Mapping[str, S]) -> None:
        self.signals = signals
        self.domain = next(iter(signals.values()))

    # the primitives -------------------------------------------------------------
    def negate(self, x: S) -> S:
        raise NotImplementedError

    def extreme(self, xs: list[S], *, upper: bool) -> S:
        raise NotImplementedError

    def window_max(self, x: S, a: float, b: float) -> S:
        raise NotImplementedError

    def combine(self, x: S | float, y: S | float, fn: _Ufunc) -> S:
        raise NotImplementedError

    def absolute(self, x: S) -> S:
        raise NotImplementedError

    def constant(self, value: float) -> S:
        raise NotImplementedError

    def not_affine(self, where: ast.Predicate, e: ast.Expr) -> str | None:
        """Why a product or quotient of channels cannot be evaluated (None: it can)."""
        raise NotImplementedError

    def checked(self, value: S, p: ast.Predicate) -> S:
        return value

    # the recursion --------------------------------------------------------------
    def expr(self, e: ast.Expr, where: ast.Predicate) -> S | float:
        if isinstance(e, ast.Var):
            return self.signals[e.name]
        if isinstance(e, ast.Const):
            return float(e.value)
        if isinstance(e, ast.Neg):
            x = self.expr(e.operand, where)
            return -x if isinstance(x, float) else self.negate(x)
        if isinstance(e, ast.Abs):
            x = self.expr(e.operand, where)
            return abs(x) if isinstance(x, float) else self.absolute(x)
        left, right = self.expr(e.left, where), self.expr(e.right, where)
        ops = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}
        fn = ops[e.op]
        if isinstance(left, float) and isinstance(right, float):
            return float(fn(left, right))
        product = e.op == "*" and not (isinstance(left, float) or isinstance(right, float))
        quotient = e.op == "/" and not isinstance(right, float)
        why = self.not_affine(where, e) if product or quotient else None
        if why is not None:
            raise EvaluationError(why)
        with np.errstate(all="ignore"):
            return self.combine(left, right, fn)

    def predicate(self, p: ast.Predicate) -> S:
        diff = ast.BinOp("-", p.lhs, p.rhs) if p.op in (">", ">=") else \
            ast.BinOp("-", p.rhs, p.lhs)
        value = self.expr(diff, p)
        if isinstance(value, float):
            value = self.constant(value)
        return self.checked(value, p)

    def run(self, f: ast.Formula) -> S:
        if isinstance(f, ast.Predicate):
            return self.predicate(f)
        if isinstance(f, ast.Not):
            return self.negate(self.run(f.child))
        if isinstance(f, ast.And | ast.Or):
            return self.extreme([self.run(c) for c in f.children], upper=isinstance(f, ast.Or))
        if isinstance(f, ast.Eventually):
            return self.window_max(self.run(f.child), f.interval.a, f.interval.b)
        if isinstance(f, ast.Always):
            inner = self.negate(self.run(f.child))
            return self.negate(self.window_max(inner, f.interval.a, f.interval.b))
        what = ("until / release" if isinstance(f, ast.Until | ast.Release)
                else "past-time operators (once, historically, since, trigger, prev)")
        raise EvaluationError(
            f"dense-time robustness does not evaluate {what} yet ({to_text(f)!r}); "
            "resample onto a uniform grid (resample=DT) for the discrete semantics")


class _Dense(_Walk[Piecewise]):
    """On `Piecewise` signals, every channel read one way (``kind``: hold or linear)."""

    def __init__(self, signals: Mapping[str, Piecewise], kind: str, root: ast.Formula) -> None:
        super().__init__(signals)
        self.kind, self.root = kind, root

    def negate(self, x: Piecewise) -> Piecewise:
        return _negate(x)

    def extreme(self, xs: list[Piecewise], *, upper: bool) -> Piecewise:
        return extreme(xs, upper=upper)

    def window_max(self, x: Piecewise, a: float, b: float) -> Piecewise:
        return window_max(x, a, b)

    def combine(self, x: Piecewise | float, y: Piecewise | float, fn: _Ufunc) -> Piecewise:
        return _combine(x, y, fn)

    def absolute(self, x: Piecewise) -> Piecewise:
        if x.kind == "linear":
            return extreme([x, _negate(x)], upper=True)
        return Piecewise(x.t, np.abs(x.v), x.end, x.kind)

    def constant(self, value: float) -> Piecewise:
        return _constant(value, self.domain)

    def not_affine(self, where: ast.Predicate, e: ast.Expr) -> str | None:
        if self.kind != "linear":
            return None
        return (f"{to_text(where)!r} is not affine in the channels ({to_text(e)!r}), so its "
                "value between samples is not piecewise linear: linear interpolation "
                "cannot evaluate it exactly; use interpolation 'hold' or resample")

    def checked(self, value: Piecewise, p: ast.Predicate) -> Piecewise:
        bad = ~np.isfinite(value.v)
        if bad.any():
            t = float(value.t[int(np.argmax(bad))])
            raise EvaluationError(f"{to_text(p)!r} is not finite at t = {t:g} s (a division "
                                  "by zero or an overflow)")
        return value


def _kinds(interpolation: str | Mapping[str, str], names: list[str]) -> dict[str, str]:
    """The reading of each channel: one for all, or one per channel (a mapping)."""
    if isinstance(interpolation, str):
        given = dict.fromkeys(names, interpolation)
    elif isinstance(interpolation, Mapping):
        # "*": the reading of every channel not named
        missing = [n for n in names if n not in interpolation and "*" not in interpolation]
        if missing:
            raise EvaluationError(f"interpolation gives no reading for channel(s) "
                                  f"{', '.join(map(repr, missing))}; give 'hold' or 'linear' "
                                  "for each channel the specification reads (or '*' for "
                                  "the others)")
        given = {n: interpolation.get(n, interpolation.get("*")) for n in names}
    else:
        raise EvaluationError(f"interpolation must be 'hold', 'linear' or a mapping of "
                              f"channels to them, got {type(interpolation).__name__}")
    for n, k in given.items():
        if k not in INTERPOLATIONS:
            raise EvaluationError(f"interpolation must be 'hold' or 'linear', got {k!r}"
                                  + (f" for channel {n!r}" if not isinstance(interpolation, str)
                                     else ""))
    return given


def _signals(formula: ast.Formula, channels: Mapping[str, tuple[np.ndarray, np.ndarray]],
             interpolation: str | Mapping[str, str], end: float | None
             ) -> tuple[dict[str, Piecewise] | dict[str, Jumpy], str]:
    """The channels the formula reads, checked and cut to their common domain, and the
    engine that evaluates them: ``hold``, ``linear``, or ``mixed`` (`Jumpy`)."""
    names = sorted(formula_channels(formula)) or list(channels)[:1]
    kinds = _kinds(interpolation, names)
    kind = next(iter(kinds.values())) if len(set(kinds.values())) == 1 else "mixed"
    out = {}
    for name in names:
        if name not in channels:
            raise UnknownChannelError(
                f"unknown channel {name!r}{did_you_mean(name, list(channels))} in the "
                f"specification; the log has channels: {', '.join(channels)}")
        t, v = (np.asarray(a, dtype=float) for a in channels[name])
        if t.ndim != 1 or t.shape != v.shape or t.size == 0:
            raise EvaluationError(f"channel {name!r}: time stamps and values must be 1-D "
                                  f"arrays of one length, got {t.shape} and {v.shape}")
        if not (np.isfinite(t).all() and np.isfinite(v).all()):
            raise EvaluationError(f"channel {name!r} holds a non-finite time or value")
        steps = np.diff(t)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise EvaluationError(f"channel {name!r}: its time stamps are not strictly "
                                  f"increasing at sample {i + 1} (t = {t[i + 1]!r} after "
                                  f"{t[i]!r})")
        out[name] = (t, v)
    last = max(float(t[-1]) for t, _ in out.values()) if end is None else float(end)
    if kind == "mixed":
        jumpy = {name: _to_jumpy(t, v, kinds[name], last) for name, (t, v) in out.items()}
        lo = max(s.start for s in jumpy.values())
        hi = min(s.end for s in jumpy.values())
        if hi < lo:
            raise EvaluationError("the channels' time spans do not overlap: "
                                  + ", ".join(f"{k} [{s.start:g}, {s.end:g}]"
                                              for k, s in jumpy.items()))
        return {k: _jclip(s, lo, hi) for k, s in jumpy.items()}, kind
    sigs = {}
    for name, (t, v) in out.items():
        stop = float(t[-1]) if kind == "linear" else last
        sigs[name] = Piecewise(t, v, stop, kind)
    lo = max(s.start for s in sigs.values())
    hi = min(s.end for s in sigs.values())
    if hi < lo:
        raise EvaluationError("the channels' time spans do not overlap: "
                              + ", ".join(f"{k} [{s.start:g}, {s.end:g}]"
                                          for k, s in sigs.items()))
    return {k: s.clip(lo, hi) for k, s in sigs.items()}, kind


def _run(formula: ast.Formula, sigs: Mapping[str, Piecewise], kind: str) -> Piecewise | Jumpy:
    if kind == "mixed":
        return _MixedDense(sigs).run(formula)
    return _Dense(sigs, kind, formula).run(formula)


def dense_signal(formula: ast.Formula, channels: Mapping[str, tuple[np.ndarray, np.ndarray]],
                 *, interpolation: str | Mapping[str, str] = "hold",
                 end: float | None = None) -> Piecewise | Jumpy:
    """The robustness signal of ``formula`` on ``[start, end - horizon]``, exactly.

    ``channels`` maps a name to ``(t, values)``, each channel with its own stamps;
    ``interpolation`` is one reading for all, or a mapping of each channel read to its
    own (then, with both readings, a `Jumpy`); ``end`` (held channels) is where the log
    ends, by default its last stamp."""
    sigs, kind = _signals(formula, channels, interpolation, end)
    _check_horizon(formula, sigs, None)
    return _run(formula, sigs, kind)


def _check_horizon(formula: ast.Formula, sigs: Mapping[str, Piecewise],
                   at: float | None) -> float:
    """The evaluation time (``at``, default the common start), checked to lie in the log
    with its horizon after it."""
    first = next(iter(sigs.values()))
    start, stop = first.start, first.end
    t = start if at is None else float(at)
    if not math.isfinite(t) or t < start:
        raise EvaluationError(f"t = {t:g} s is before the log's first time with every channel "
                              f"({start:g} s)")
    hrz = horizon(formula)
    if t + hrz > stop + 1e-9 * max(1.0, abs(stop)):
        raise HorizonError(f"the log ends at {stop:g} s, but evaluating at t = {t:g} s needs "
                           f"it up to {t + hrz:g} s (the specification's horizon is "
                           f"{hrz:g} s)")
    return t


def dense_robustness(formula: ast.Formula,
                     channels: Mapping[str, tuple[np.ndarray, np.ndarray]], *,
                     interpolation: str | Mapping[str, str] = "hold",
                     at: float | None = None, end: float | None = None) -> float:
    """The robustness at time ``at`` (default: the first time every channel read has a
    sample), which needs ``at + horizon`` inside the log."""
    sigs, kind = _signals(formula, channels, interpolation, end)
    t = _check_horizon(formula, sigs, at)
    sig = _run(formula, sigs, kind)
    return float(sig.at(min(max(t, sig.start), sig.end)))


# ------------------------------------------------------------------ mixed interpolation
# Channels read each their own way (a gear held, a speed linear): the signals are then
# piecewise linear with jumps, right-continuous. A `Jumpy` keeps at each breakpoint its
# value ``v`` (the right limit) and its left limit ``vl``; between breakpoints it is linear
# from ``v[i]`` to ``vl[i + 1]``. Held and linear signals are the special cases (flat
# pieces; no jumps), so the operators below are the two readings' operators in one, with
# the left limits that a supremum over a closed window can approach from inside: the sup
# of f over [t + a, t + b] is the largest of f(t + a), f and its left limit at t + b, and
# both values at every breakpoint strictly inside. That stays right-continuous in t (a
# breakpoint that leaves at the window's start takes its left limit with it, one that
# enters at its end brings both), so every robustness signal is again a `Jumpy`.
@dataclass(frozen=True)
class Jumpy:
    """A right-continuous piecewise-linear signal with jumps on ``[t[0], t[-1]]``."""

    t: np.ndarray
    v: np.ndarray  # the value at t[i] (the limit from the right)
    vl: np.ndarray  # the limit from the left at t[i] (vl[0] = v[0])
    kind: str = "mixed"

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def _tol(self) -> float:
        return _TOL * max(1.0, abs(self.start), abs(self.end))

    def _inside(self, x: np.ndarray, i: np.ndarray) -> np.ndarray:
        """The linear piece ``i`` (from t[i] to t[i + 1]) at ``x``."""
        i = np.clip(i, 0, self.t.size - 2) if self.t.size > 1 else np.zeros_like(i)
        if self.t.size == 1:
            return self.v[i]
        t0, t1 = self.t[i], self.t[i + 1]
        w = np.clip((x - t0) / (t1 - t0), 0.0, 1.0)
        return self.v[i] + (self.vl[i + 1] - self.v[i]) * w

    def at(self, x: float | np.ndarray) -> np.ndarray:
        """Values (right limits) at ``x``; within the tolerance of a breakpoint, the
        breakpoint's (a breakpoint is a stamp minus a bound, rounded)."""
        x = np.asarray(x, dtype=float)
        tol = self._tol()
        i = np.clip(np.searchsorted(self.t, x + tol, side="right") - 1, 0, None)
        on = np.abs(x - self.t[i]) <= tol
        return np.where(on, self.v[i], self._inside(x, i))

    def left(self, x: float | np.ndarray) -> np.ndarray:
        """Limits from the left at ``x``."""
        x = np.asarray(x, dtype=float)
        tol = self._tol()
        j = np.clip(np.searchsorted(self.t, x - tol, side="left"), 0, self.t.size - 1)
        on = np.abs(self.t[j] - x) <= tol
        i = np.clip(np.searchsorted(self.t, x, side="left") - 1, 0, None)
        return np.where(on, self.vl[j], self._inside(x, i))


def _to_jumpy(t: np.ndarray, v: np.ndarray, kind: str, end: float) -> Jumpy:
    if kind == "linear":
        return Jumpy(t, v, v.copy())
    if end > t[-1]:  # held to the log's end: one more breakpoint, no jump
        t, v = np.append(t, end), np.append(v, v[-1])
    return Jumpy(t, v, np.concatenate([v[:1], v[:-1]]))


def _jclip(f: Jumpy, lo: float, hi: float) -> Jumpy:
    tol = _TOL * max(1.0, abs(lo), abs(hi))
    inner = f.t[(f.t > lo + tol) & (f.t < hi - tol)]
    t = np.concatenate([[lo], inner, [hi]]) if hi > lo else np.array([lo])
    v, vl = f.at(t), f.left(t)
    vl[0] = v[0]
    return Jumpy(t, v, vl)


def _jgrid(x: Jumpy, y: Jumpy) -> np.ndarray:
    lo, hi = max(x.start, y.start), min(x.end, y.end)
    tol = _TOL * max(1.0, abs(lo), abs(hi))
    grid = np.unique(np.concatenate([[lo, hi], x.t[(x.t > lo) & (x.t < hi)],
                                     y.t[(y.t > lo) & (y.t < hi)]]))
    return grid[np.concatenate([[True], np.diff(grid) > tol])] if grid.size > 1 else grid


def _jcombine(x: Jumpy | float, y: Jumpy | float,
              fn: Callable[..., np.ndarray]) -> Jumpy:
    """``fn`` pointwise, exact for affine ``fn`` (linear pieces stay linear)."""
    if isinstance(y, float):
        return Jumpy(x.t, fn(x.v, y), fn(x.vl, y))  # type: ignore[union-attr]
    if isinstance(x, float):
        return Jumpy(y.t, fn(x, y.v), fn(x, y.vl))
    g = _jgrid(x, y)
    v, vl = fn(x.at(g), y.at(g)), fn(x.left(g), y.left(g))
    vl[0] = v[0]
    return Jumpy(g, v, vl)


def _jcross(g: np.ndarray, right: np.ndarray, left: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a difference, linear from ``right[k]`` at g[k] to ``left[k + 1]`` at g[k + 1],
    changes sign strictly inside a piece: the times and the piece index."""
    d0, d1 = right[:-1], left[1:]
    k = np.flatnonzero(d0 * d1 < 0)
    return g[k] + (g[k + 1] - g[k]) * (d0[k] / (d0[k] - d1[k])), k


def _jextreme(sigs: list[Jumpy], *, upper: bool) -> Jumpy:
    pick = np.maximum if upper else np.minimum
    out = sigs[0]
    for other in sigs[1:]:
        g = _jgrid(out, other)
        ar, al, br, bl = out.at(g), out.left(g), other.at(g), other.left(g)
        cross, _ = _jcross(g, ar - br, al - bl)
        v, vl = pick(ar, br), pick(al, bl)
        if cross.size:
            c = out.at(cross)  # the two agree there; no jump inside a piece
            order = np.argsort(np.concatenate([g, cross]), kind="stable")
            g = np.concatenate([g, cross])[order]
            v = np.concatenate([v, c])[order]
            vl = np.concatenate([vl, c])[order]
        vl[0] = v[0]
        out = Jumpy(g, v, vl)
    return out


def _jabs(x: Jumpy) -> Jumpy:
    cross, _ = _jcross(x.t, x.v, x.vl)
    t = np.concatenate([x.t, cross])
    order = np.argsort(t, kind="stable")
    v = np.abs(np.concatenate([x.v, np.zeros(cross.size)]))[order]
    vl = np.abs(np.concatenate([x.vl, np.zeros(cross.size)]))[order]
    return Jumpy(t[order], v, vl)


def _jwindow_max(f: Jumpy, a: float, b: float) -> Jumpy:
    """``g(t) = sup of f over [t + a, t + b]`` on ``[f.start, f.end - b]`` (see above)."""
    lo, hi = f.start, max(f.start, f.end - b)
    tol = _TOL * max(1.0, abs(lo), abs(f.end), b)
    s = f.t
    cand = np.concatenate([[lo, hi], s - a, s - b])
    e = np.unique(np.clip(cand[(cand >= lo - tol) & (cand <= hi + tol)], lo, hi))
    if e.size > 1:
        keep = np.concatenate([[True], np.diff(e) > tol])
        keep[-1] = True
        e = e[keep]
        if e.size > 1 and e[-1] - e[-2] <= tol:
            e = np.delete(e, -2)
    both = np.maximum(f.v, f.vl)
    # the breakpoints in (e + a, e + b]: strictly after the window's start, up to its end
    first = np.searchsorted(s, e + a + tol, side="right")
    last = np.searchsorted(s, e + b + tol, side="right") - 1
    m = _range_max(both, first, last)
    ra, rb = f.at(e + a), f.at(e + b)
    v = np.maximum(np.maximum(ra, rb), m)
    if e.size == 1:
        return Jumpy(e, v, v.copy())
    la, lb = f.left(e + a), f.left(e + b)
    # piece k, (e[k], e[k+1]): max(A, B, m[k]) with A linear from ra[k] to la[k+1] (f at
    # the window's start) and B from rb[k] to lb[k+1] (at its end), m[k] the breakpoints
    # inside; at e[k+1] from the left, the same three
    vl = np.concatenate([v[:1], np.maximum(np.maximum(la[1:], lb[1:]), m[:-1])])
    k = np.arange(e.size - 1)
    d0, d1 = ra[:-1] - rb[:-1], la[1:] - lb[1:]
    ab = d0 * d1 < 0  # A and B cross inside the piece: max(A, B) has a kink there
    t_ab = e[k] + (e[k + 1] - e[k]) * np.where(ab, d0 / np.where(ab, d0 - d1, 1.0), 0.0)
    c_ab = ra[:-1] + (la[1:] - ra[:-1]) * np.where(ab, (t_ab - e[k]) / (e[k + 1] - e[k]), 0)
    u0, u1 = np.maximum(ra[:-1], rb[:-1]), np.maximum(la[1:], lb[1:])
    # the sub-pieces of max(A, B): [e_k, t_ab], [t_ab, e_k+1] where they cross, else one
    sk = np.concatenate([k, k[ab]])
    st = np.concatenate([e[:-1], t_ab[ab]])
    et = np.concatenate([np.where(ab, t_ab, e[1:]), e[1:][ab]])
    su = np.concatenate([u0, c_ab[ab]])
    eu = np.concatenate([np.where(ab, c_ab, u1), u1[ab]])
    mk = m[sk]
    c = (su - mk) * (eu - mk) < 0  # max(A, B) crosses the inner maximum
    t_m = st[c] + (et[c] - st[c]) * ((su[c] - mk[c]) / (su[c] - eu[c]))
    t_all = np.concatenate([e, t_ab[ab], t_m])
    v_all = np.concatenate([v, np.maximum(c_ab[ab], m[:-1][ab]), mk[c]])
    vl_all = np.concatenate([vl, np.maximum(c_ab[ab], m[:-1][ab]), mk[c]])
    order = np.argsort(t_all, kind="stable")
    return Jumpy(t_all[order], v_all[order], vl_all[order])


def _jnegate(f: Jumpy) -> Jumpy:
    return Jumpy(f.t, -f.v, -f.vl)


class _MixedDense(_Walk[Jumpy]):
    """The recursion of `_Walk` on `Jumpy` signals (channels read in different ways)."""

    def negate(self, x: Jumpy) -> Jumpy:
        return _jnegate(x)

    def extreme(self, xs: list[Jumpy], *, upper: bool) -> Jumpy:
        return _jextreme(xs, upper=upper)

    def window_max(self, x: Jumpy, a: float, b: float) -> Jumpy:
        return _jwindow_max(x, a, b)

    def combine(self, x: Jumpy | float, y: Jumpy | float, fn: _Ufunc) -> Jumpy:
        return _jcombine(x, y, fn)

    def absolute(self, x: Jumpy) -> Jumpy:
        return _jabs(x)

    def constant(self, value: float) -> Jumpy:
        d = self.domain
        return Jumpy(np.array([d.start, d.end]), np.full(2, value), np.full(2, value))

    def not_affine(self, where: ast.Predicate, e: ast.Expr) -> str | None:
        return (f"{to_text(where)!r} is not affine in the channels ({to_text(e)!r}), so its "
                "value between samples of the linear channels is not piecewise linear; "
                "read every channel with 'hold', or resample")
