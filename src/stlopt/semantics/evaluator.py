"""The evaluator: the one place that walks a formula.

Demand-driven: every node is computed only on the sample range ``[lo, hi)`` its
parent needs (``F[13,15]`` evaluated at t0 reads samples 1300..1500 of its operand
and nothing else), so a value at one time costs what its windows cover, not the trace
length. The robustness *signal* is the same walk with ``[0, T)``; windows that run
past the trace end are clipped and filled with the operator's identity, and the
result says which samples saw their full horizon.

Rules checked before any work (`evaluate`): every operator's interval ``[a, b]``
holds some sample offset ``k dt`` at the trace's dt (tolerance 1e-9 dt, as the
windows'), else `EvaluationError` naming the operator, its interval, the dt and its
position; ``at`` is None, ``"all"`` or a finite number; the trace is a `Trace`.
Cost bounded by the trace: a window (or an until / release offset range) longer
than the samples it can reach is cut to them, which leaves every value unchanged
(a clipped window counts the samples it has), so ``F[0, 1e7]`` costs what
``F[0, T dt]`` costs.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import array_api_compat
import numpy as np

from ..errors import EvaluationError, HorizonError, SpecError, TraceError, UnknownChannelError
from ..stl.ast import (
    FUTURE,
    PAST,
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
    Expr,
    Formula,
    Historically,
    Interval,
    Neg,
    Not,
    Once,
    Or,
    Predicate,
    Prev,
    Release,
    Since,
    Trigger,
    Until,
    Var,
)
from ..stl.parser import parse
from ..stl.printer import number, to_text
from ..stl.transforms import channels, children, horizon, nnf
from ..trace import Trace
from .backend import namespace
from .base import PredicateContext, Semantics, position
from .boolean import Boolean
from .registry import METRICS

if TYPE_CHECKING:
    from .backend import Array, Namespace

__all__ = ["robustness", "satisfied", "RobustnessSignal", "evaluate", "sample_offsets",
           "horizon_samples", "past_samples"]

_TOL = 1e-9


@dataclass(frozen=True)
class RobustnessSignal:
    """The value at every sample (``at="all"``).

    ``values`` has layout ``batch_shape x T``; ``complete[k]`` is True where the window
    of every operator fitted inside the trace, i.e. ``t[k] + horizon <= t_end``: the
    first ``n_complete`` samples. Values at incomplete samples are computed on
    clipped windows (docs/semantics.md section 1.5).
    """

    t: np.ndarray
    values: Array
    n_complete: int
    metric: str
    horizon: float

    @property
    def complete(self) -> np.ndarray:
        return np.arange(len(self)) < self.n_complete

    def __len__(self) -> int:
        return int(self.t.shape[0])


# Offsets beyond any trace (2^62 samples): where a / dt or b / dt overflow to inf
# (F[0, 1e300] at dt = 1e-10), the count is this instead, which clips the same way.
_MAX_OFFSET = 2**62


class _NotFinite(Exception):
    """Raised inside a predicate's arithmetic; reported with the predicate's text."""


def sample_offsets(interval: Interval, dt: float) -> tuple[int, int]:
    """``[a, b]`` seconds to the sample offsets ``a_k..b_k`` it covers (tolerance 1e-9 dt)."""
    a = math.ceil(min(interval.a / dt - _TOL, _MAX_OFFSET))
    b = math.floor(min(interval.b / dt + _TOL, _MAX_OFFSET))
    return a, b


_SYMBOL = {Always: "G", Eventually: "F", Until: "U", Release: "R", Once: "O",
           Historically: "H", Since: "S", Trigger: "trigger"}


def _check_intervals(root: Formula, dt: float) -> None:
    """Every temporal operator's interval must hold a sample offset at ``dt``."""
    stack = [root]
    while stack:
        f = stack.pop()
        if isinstance(f, FUTURE + PAST) and not isinstance(f, Prev):
            a, b = sample_offsets(f.interval, dt)
            if a > b:
                op = f"{_SYMBOL[type(f)]}[{number(f.interval.a)}, {number(f.interval.b)}]"
                raise EvaluationError(
                    f"{op} holds no sample at dt = {dt:g} s: widen the interval or resample "
                    f"(the operator at {position(root, f)}: {to_text(f)!r})"
                )
        stack.extend(reversed(children(f)))


def _reach(f: Formula, dt: float, kinds: tuple[type, ...]) -> int:
    if isinstance(f, Predicate):
        return 0
    own = 0
    if isinstance(f, Prev):
        own = 1 if Prev in kinds else 0
    elif isinstance(f, kinds):
        own = max(sample_offsets(f.interval, dt)[1], 0)
    return own + max(_reach(c, dt, kinds) for c in children(f))


def _horizon_samples(f: Formula, dt: float) -> int:
    return _reach(f, dt, FUTURE)


def horizon_samples(f: Formula, dt: float) -> int:
    """The horizon in samples at step ``dt``: the value at sample k reads k .. k + H."""
    return _horizon_samples(f, dt)


def past_samples(f: Formula, dt: float) -> int:
    """How far back the formula reads, in samples at step ``dt`` (at most; a bound that
    adds the past reaches along every path): the value at sample k reads no sample before
    k - P. Past windows are clipped at the trace's first sample, so a value reads exactly
    what the trace had from its start, or the last P samples."""
    return _reach(f, dt, PAST)


class _Walker:
    __slots__ = ("trace", "sem", "xp", "T", "dt", "prepared")

    def __init__(self, trace: Trace, sem: Semantics, prepared: object = None) -> None:
        self.trace = trace
        self.sem = sem
        self.prepared = prepared
        self.xp = namespace(*trace.channels.values())
        self.T = trace.T
        self.dt = trace.dt

    def read(self, name: str, lo: int, hi: int) -> Array:
        """The one place channel samples are read (tests spy on it)."""
        return self.trace.channels[name][..., lo:hi]

    def expr(self, e: Expr, lo: int, hi: int) -> Array | float:
        if isinstance(e, Var):
            return self.read(e.name, lo, hi)
        if isinstance(e, Const):
            return e.value
        if isinstance(e, Neg):
            return -self.expr(e.operand, lo, hi)
        if isinstance(e, Abs):
            v = self.expr(e.operand, lo, hi)
            return abs(v) if isinstance(v, float) else self.xp.abs(v)
        assert isinstance(e, BinOp)
        left, right = self.expr(e.left, lo, hi), self.expr(e.right, lo, hi)
        if e.op == "+":
            return left + right
        if e.op == "-":
            return left - right
        if e.op == "*":
            return left * right
        if isinstance(right, float) and right == 0.0 and isinstance(left, float):
            raise _NotFinite(f"{to_text(e)!r} divides by zero")  # a formula built in code
        out = left / right
        # a division that is not finite anywhere makes the predicate meaningless even when
        # a later operation hides it (z / (z / 0) = -0, with NaN gradients): refuse it here
        finite = math.isfinite(out) if isinstance(out, float) else bool(
            self.xp.all(self.xp.isfinite(out)))
        if not finite:
            raise _NotFinite(f"{to_text(e)!r} is not finite on the trace (division by zero?)")
        return out

    def raw(self, p: Predicate, lo: int, hi: int) -> Array:
        """The predicate's signed distance ``lhs - rhs`` (or ``rhs - lhs``) on ``[lo, hi)``."""
        xp = self.xp
        with np.errstate(all="ignore"):  # non-finite results are reported below, not warned
            try:
                lhs, rhs = self.expr(p.lhs, lo, hi), self.expr(p.rhs, lo, hi)
            except _NotFinite as exc:
                raise EvaluationError(f"predicate {to_text(p)!r} is not finite on the trace: "
                                      f"{exc}") from None
            value = lhs - rhs if p.op in (">", ">=") else rhs - lhs
        if isinstance(value, float):  # a predicate over constants only
            value = xp.full((*self.trace.batch_shape, hi - lo), value,
                            dtype=self._dtype(), device=self._device())
        elif tuple(value.shape[:-1]) != self.trace.batch_shape:
            value = xp.broadcast_to(value, (*self.trace.batch_shape, hi - lo))
        if not bool(xp.all(xp.isfinite(value))):  # the channels are finite: an overflow
            why = "division by zero?" if _has_division(p) else "it overflows float64"
            raise EvaluationError(f"predicate {to_text(p)!r} is not finite on the trace ({why})")
        limit = self.sem.max_magnitude
        if limit < math.inf and bool(xp.any(xp.abs(value) > limit)):
            top = float(xp.max(xp.abs(value)))
            raise EvaluationError(
                f"predicate {to_text(p)!r} reaches {top:.3g} on the trace, beyond the "
                f"{limit:.3g} that {self.sem!r} represents without overflow: rescale the "
                "predicate (e.g. divide it by a constant), or use space robustness")
        return value

    def predicate(self, p: Predicate, lo: int, hi: int) -> Array:
        value = self.raw(p, lo, hi)
        ctx = PredicateContext(p, self.trace, lo, hi, lambda a, b: self.raw(p, a, b),
                               self.prepared)
        return self.sem.predicate(self.xp, value, ctx)

    def _dtype(self) -> object:  # np.dtype or torch.dtype
        return next(iter(self.trace.channels.values())).dtype

    def _device(self) -> object:
        return array_api_compat.device(next(iter(self.trace.channels.values())))

    def run(self, f: Formula, lo: int, hi: int) -> Array:
        """Values of ``f`` on samples ``[lo, hi)``, layout ``batch_shape x (hi - lo)``."""
        xp, sem, T = self.xp, self.sem, self.T
        if isinstance(f, Predicate):
            return self.predicate(f, lo, hi)
        if isinstance(f, Not):
            return sem.neg(xp, self.run(f.child, lo, hi))
        if isinstance(f, And):
            return sem.and_(xp, (self.run(c, lo, hi) for c in f.children))
        if isinstance(f, Or):
            return sem.or_(xp, (self.run(c, lo, hi) for c in f.children))
        if isinstance(f, (Always, Eventually)):
            a, b = sample_offsets(f.interval, self.dt)  # a <= b: `_check_intervals`
            n = hi - lo
            start, stop = min(lo + a, T), min(hi + b, T)
            child = self.run(f.child, start, stop)
            # a window longer than the samples it can reach is those samples: the same
            # values (clipped windows count what they have), a cost bounded by the trace
            w = min(b - a + 1, max(stop - start, 1))
            op = sem.always if isinstance(f, Always) else sem.eventually
            return op(xp, child, w, n)
        if isinstance(f, (Until, Release)):
            a, b = sample_offsets(f.interval, self.dt)
            n = hi - lo
            reach = min(hi + b, T) - min(lo + a, T)  # samples of psi the offsets reach
            if reach <= 0:  # no offset inside the trace: every output is the identity
                a, b = 0, 0
            else:  # offsets past the last sample of psi add nothing: leave them out
                b = min(b, a + reach - 1)
            left = self.run(f.left, lo, min(hi + b, T))
            if reach <= 0:  # psi is needed nowhere: its values on no sample
                right = self.run(f.right, lo, lo)
            else:
                right = self.run(f.right, min(lo + a, T), min(hi + b, T))
            op = sem.until if isinstance(f, Until) else sem.release
            return op(xp, left, right, a, b, n)
        if isinstance(f, (Once, Historically, Prev)):
            return self._past_window(f, lo, hi)
        if isinstance(f, (Since, Trigger)):
            return self._since(f, lo, hi)
        raise TypeError(f"not a formula node: {f!r}")  # pragma: no cover


    # Past time is future time on the reversed samples: output k of O[a, b] reads its
    # operand at k - b .. k - a, which reversed is a future window at offsets a .. b whose
    # samples before the trace start lie past the reversed end, where the future hooks
    # clip. So every metric's own window and until hooks serve, unchanged: the past value
    # is the metric's aggregation over the mirrored window (docs/semantics.md, past time).
    def _past_window(self, f: Once | Historically | Prev, lo: int, hi: int) -> Array:
        xp, sem = self.xp, self.sem
        if isinstance(f, Prev):  # H[1 sample] (weak) or O[1 sample] (strong)
            a = b = 1
            op = sem.always if f.weak else sem.eventually
        else:
            a, b = sample_offsets(f.interval, self.dt)
            op = sem.eventually if isinstance(f, Once) else sem.always
        n = hi - lo
        start, stop = max(lo - b, 0), max(hi - a, 0)
        child = self.run(f.child, start, stop)  # reversed index m is sample stop - 1 - m
        w = min(b - a + 1, max(stop - start, 1))
        return xp.flip(op(xp, xp.flip(child, axis=-1), w, n), axis=-1)

    def _since(self, f: Since | Trigger, lo: int, hi: int) -> Array:
        xp, sem = self.xp, self.sem
        a, b = sample_offsets(f.interval, self.dt)
        n = hi - lo
        reach = max(hi - a, 0) - max(lo - b, 0)  # samples of psi the offsets reach
        if reach <= 0:  # no offset inside the trace: every output is the identity
            a, b = 0, 0
        else:  # offsets before the first sample of psi add nothing: leave them out
            b = min(b, a + reach - 1)
        # reversed, phi starts at the output's last sample, psi a samples before it
        left = self.run(f.left, min(max(lo - b + 1, 0), hi), hi)
        if reach <= 0:
            right = self.run(f.right, lo, lo)
        else:
            right = self.run(f.right, max(lo - b, 0), hi - a)
        op = sem.until if isinstance(f, Since) else sem.release
        out = op(xp, xp.flip(left, axis=-1), xp.flip(right, axis=-1), a, b, n)
        return xp.flip(out, axis=-1)


class _SampleWalker(_Walker):
    """The walker's expression code on one sample's floats (no trace to build)."""

    def __init__(self, sample: Mapping[str, float]) -> None:
        self.xp = np
        self.sample = sample

    def read(self, name: str, lo: int, hi: int) -> Array:
        return self.sample[name]


def expression_value(e: Expr, sample: Mapping[str, float]) -> float:
    """An expression on one sample (channel -> float), by the evaluator's own rules:
    the online monitor's predicates are then the offline ones, float for float."""
    try:
        return float(_SampleWalker(sample).expr(e, 0, 1))
    except _NotFinite as exc:
        raise EvaluationError(f"{exc} at the sample {dict(sample)}") from None
    except ZeroDivisionError:
        raise EvaluationError(f"{to_text(e)!r} divides by zero at the sample "
                              f"{dict(sample)}") from None


def _has_division(p: Predicate) -> bool:
    def walk(e: Expr) -> bool:
        if isinstance(e, BinOp):
            return e.op == "/" or walk(e.left) or walk(e.right)
        if isinstance(e, (Neg, Abs)):
            return walk(e.operand)
        return False

    return walk(p.lhs) or walk(p.rhs)


def _check_channels(f: Formula, trace: Trace) -> None:
    missing = sorted(channels(f) - set(trace.channels))
    if missing:
        name = missing[0]
        close = difflib.get_close_matches(name, list(trace.channels), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UnknownChannelError(
            f"unknown channel {name!r}{hint} in the specification; the trace has channels: "
            f"{', '.join(trace.channels)}"
        )


def _time_index(trace: Trace, at: float) -> int:
    if isinstance(at, bool) or not (isinstance(at, numbers.Real)
                                    or getattr(at, "shape", None) == ()):
        raise EvaluationError(
            f"at= takes a time in seconds (a number), None (the first sample) or 'all' (the "
            f"signal), got {at!r} ({type(at).__name__})"
        )
    try:
        at = float(at)
    except (TypeError, ValueError):
        raise EvaluationError(f"at= takes a time in seconds, got {at!r}") from None
    if not math.isfinite(at):
        raise EvaluationError(f"at= must be a finite time in seconds, got {at}")
    k = (float(at) - trace.t0) / trace.dt
    idx = round(k)
    if abs(k - idx) > 1e-6 or not 0 <= idx < trace.T:
        raise EvaluationError(
            f"t = {at:g} s is not a sample time of the trace (samples every {trace.dt:g} s "
            f"from {trace.t0:g} s to {trace.t_end:g} s)"
        )
    return int(idx)


def evaluate(
    formula: Formula,
    trace: Trace,
    sem: Semantics,
    *,
    at: float | str | None = None,
    metric_name: str = "?",
    parts: bool = False,
    fused: bool = True,
) -> Array | RobustnessSignal | tuple[str | None, list[Array]]:
    """Walk ``formula`` with the metric ``sem`` (the shared engine of the public calls).
    ``parts``: instead of the value at ``at``, ``(op, values)`` of the top-level
    conjuncts or disjuncts of the formula the metric sees (`robustness_parts`).
    ``fused``: a min / max metric's signal (``at="all"``) on NumPy float64 channels
    takes the fused offline program (`kernels.offline`), whose values are the walk's;
    False walks (the tests' reference)."""
    if not isinstance(trace, Trace):
        raise TraceError(
            f"the trace must be a stlopt.Trace (Trace.from_arrays, Trace.from_csv, ...), got "
            f"{type(trace).__name__}"
        )
    _check_channels(formula, trace)
    _check_intervals(formula, trace.dt)
    sem.check(formula, trace)
    if sem.needs_nnf:
        formula = nnf(formula)
    walker = _Walker(trace, sem, sem.prepare(formula, trace))
    H = _horizon_samples(formula, trace.dt)
    hrz = horizon(formula)
    if isinstance(at, str):
        if at != "all":
            raise EvaluationError(f"at= takes a time in seconds, None or 'all', got {at!r}")
        values = _fused_signal(formula, trace) if fused and _fusable(
            formula, trace, metric_name) else None
        if values is None:
            values = walker.run(formula, 0, trace.T)
            _check_nan(walker.xp, values, formula)
        return RobustnessSignal(trace.t, values, max(trace.T - H, 0), metric_name, hrz)
    k = 0 if at is None else _time_index(trace, at)
    if k + H > trace.T - 1:
        t = trace.t0 + k * trace.dt
        raise HorizonError(
            f"the trace ends at {trace.t_end:g} s, but evaluating at t = {t:g} s needs "
            f"samples up to {t + hrz:g} s (the specification's horizon is {hrz:g} s); "
            "use a longer trace, or at='all' for the clipped signal"
        )
    if parts:
        kids = children(formula) if isinstance(formula, And | Or) else (formula,)
        values = [walker.run(c, k, k + 1)[..., 0] for c in kids]
        for c, v in zip(kids, values, strict=True):
            _check_nan(walker.xp, v, c)
        return parts_operator(formula), values
    value = walker.run(formula, k, k + 1)[..., 0]
    _check_nan(walker.xp, value, formula)
    return value


def _fusable(formula: Formula, trace: Trace, metric_name: str) -> bool:
    """Whether the signal can take the fused offline program: space robustness's
    min / max (a registered metric that says so), NumPy float64 channels, a formula
    that reads at least one of them, and not many short traces (the walk takes a batch
    in one pass; the program a row at a time)."""
    if not (metric_name in METRICS and METRICS[metric_name].min_max and channels(formula)):
        return False
    if math.prod(trace.batch_shape) > 1 and trace.T < _FUSED_MIN_T:
        return False
    return all(type(a) is np.ndarray and a.dtype == np.float64
               for a in trace.channels.values())


# a batch of traces shorter than this takes the walk (one NumPy pass for the batch); the
# fused program's buffers may take this many bytes beyond the walk's few signals
_FUSED_MIN_T = 2048
_FUSED_BYTES = 64 << 20


def _fused_signal(formula: Formula, trace: Trace) -> np.ndarray | None:
    """The signal by `kernels.offline.OfflineProgram`, row by row of the batch; None
    (the walk) where its buffers would take far more memory than the walk's signals
    (many long windows: a buffer of the trace's length per node), or where a predicate
    is not finite on a sample, which the walk may not read (a shared sub-formula is
    computed on the hull of its parents' ranges): the walk then says so, or not."""
    from .kernels.offline import OfflineProgram

    prog = OfflineProgram(formula, trace.dt)
    if prog.buffer_bytes(trace.T) > max(_FUSED_BYTES, 16 * 8 * trace.T):
        return None
    shape = (*trace.batch_shape, trace.T)
    cols = [np.broadcast_to(trace.channels[c], shape).reshape(-1, trace.T)
            for c in prog.channels]
    out = np.empty((cols[0].shape[0], trace.T))
    try:
        for r in range(out.shape[0]):
            out[r] = prog.signal([c[r] for c in cols], trace.T)
    except EvaluationError:
        return None
    return out.reshape(shape)


def parts_operator(formula: Formula) -> str | None:
    """How the top-level parts of ``formula`` compose: ``"and"``, ``"or"`` or None."""
    return "and" if isinstance(formula, And) else "or" if isinstance(formula, Or) else None


def _check_nan(xp: Namespace, values: Array, formula: Formula) -> None:
    # NaN propagates through max: one reduction, no T-sized mask
    if math.prod(values.shape) and bool(xp.isnan(xp.max(values))):
        raise EvaluationError(
            f"robustness is NaN for {to_text(formula)!r}: a predicate's arithmetic produced "
            "NaN (0/0 or inf - inf?)"
        )


def _semantics(metric: str, params: Mapping[str, object]) -> Semantics:
    return METRICS[metric].build(**params)


def _formula(formula: object) -> Formula:
    if not isinstance(formula, (str, Formula)):
        raise SpecError(
            f"the specification must be text or a stlopt.Formula (stlopt.parse), got "
            f"{type(formula).__name__}"
        )
    return parse(formula)


def robustness(
    formula: str | Formula,
    trace: Trace,
    metric: str = "space",
    *,
    at: float | str | None = None,
    **params: object,
) -> Array | RobustnessSignal:
    """Robustness of ``formula`` on ``trace`` under ``metric`` (see `stlopt.METRICS`).

    ``at=None`` gives the value at the trace's first sample, ``at=t`` the value at time
    ``t`` (seconds; must be a sample time), both of shape ``batch_shape`` (a NumPy
    scalar or a torch tensor); ``at="all"`` a `RobustnessSignal` with a value at every
    sample. Metric parameters are keywords (``k=20``), validated against the metric.
    """
    f = _formula(formula)
    return evaluate(f, trace, _semantics(metric, params), at=at, metric_name=metric)


def robustness_parts(formula: str | Formula, trace: Trace, metric: str = "space",
                     **params: object) -> tuple[str | None, list[Array]]:
    """The values at the first sample of the top-level conjuncts (``"and"``) or
    disjuncts (``"or"``) of ``formula`` as the metric sees it (after its NNF), computed
    in the same evaluation as the formula's value, so that the metric's own AND / OR of
    the parts is that value exactly. Anything else is one part (``None``). Composite
    Bayesian optimisation models each part with its own GP output."""
    return evaluate(_formula(formula), trace, _semantics(metric, params), metric_name=metric,
                    parts=True)


def parts_of(formula: str | Formula, metric: str = "space", **params: object) -> str | None:
    """How `robustness_parts` of ``formula`` compose under ``metric``, known from the
    formula alone (after the metric's NNF)."""
    f = _formula(formula)
    return parts_operator(nnf(f) if _semantics(metric, params).needs_nnf else f)


def combine_parts(metric: str, op: str | None, parts: list[Array | float], **params: object
                  ) -> Array | float:
    """The metric's n-ary AND / OR of part values (any array namespace: NumPy, torch),
    the inverse of `robustness_parts`."""
    if op is None:
        (only,) = parts
        return only
    sem = _semantics(metric, params)
    parts = [np.asarray(p, dtype=float) if isinstance(p, float | int) else p for p in parts]
    xp = namespace(*parts)
    cols = [xp.expand_dims(p, axis=-1) for p in parts]  # the hooks' layout: time last
    out = sem.and_(xp, cols) if op == "and" else sem.or_(xp, cols)
    return out[..., 0]


def satisfied(formula: str | Formula, trace: Trace, *, at: float | str | None = None
              ) -> Array | RobustnessSignal:
    """Boolean satisfaction (strict ``>`` / ``<`` respected), shaped like `robustness`."""
    f = _formula(formula)
    out = evaluate(f, trace, Boolean(), at=at, metric_name="boolean")
    if isinstance(out, RobustnessSignal):
        return RobustnessSignal(out.t, out.values > 0, out.n_complete, "boolean", out.horizon)
    return out > 0
