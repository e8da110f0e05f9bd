"""`check_metric`: the contracts every robustness metric is held to.

Identities that hold for every metric, and the ones a metric's registry entry
(`MetricInfo`) declares, each on random formulas (`properties.generate`) and random
traces, all seeded so that a failure reproduces:

- ``constants``: a predicate over constants has the constant's sign and the same value
  on every trace and at every sample; an atom's value never has the wrong sign
  (positive where it is false, negative where it is true).
- ``signal``: the value (``at=None``) is the signal's first sample (``at="all"``), and
  neither depends on the trace's start time ``t0``.
- ``batch``: a batch of traces gives each trace's own signal (within 1e-12 relative).
- ``negation``: where the entry's ``laws`` include ``negation``: rho(!phi) = -rho(phi).
- ``torch``: where the entry is ``differentiable``: the torch evaluation equals NumPy's
  (within 1e-12) and its gradient is finite where the value is.
- ``monitor``: where the metric is monitorable: `stlopt.Monitor`, fed one sample and
  three samples at a time, gives the offline signal: bit for bit on the streaming route
  (space), within docs/monitoring.md's bound, 8 eps max(S, |offline|), on the window
  route.
- ``sound``: where the entry claims ``sound``: the sign agrees with the Boolean
  semantics (the property audit's search for counter-examples, `stlopt properties`).
"""

from __future__ import annotations

import random
import warnings
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import numpy as np

from ..errors import Error
from ..semantics import METRICS, MetricInfo, robustness, satisfied
from ..stl.ast import Formula, Not
from ..stl.printer import to_text
from ..trace import Trace
from ._contract import NotApplicable, Report, exceeds, fail, max_diff, registered, run_suite

__all__ = ["check_metric", "METRIC_CHECKS", "monitorable"]

DT = 0.5
RTOL = 1e-12


class _Metric:
    """What a check needs: the entry, the parameters, seeded cases."""

    def __init__(self, info: MetricInfo, params: Mapping[str, Any], samples: int,
                 seed: int) -> None:
        self.info, self.name, self.samples, self.seed = info, info.name, samples, seed
        self.params = {**info.audit_params, **params}

    def rho(self, f: Formula | str, tr: Trace, at: Any = None) -> Any:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # AGM's normalisation warning
            return robustness(f, tr, self.name, at=at, **self.params)

    def cases(self, check: str, T: tuple[int, int] = (2, 16), batch: int | None = None
              ) -> Iterator[tuple[Formula, dict[str, np.ndarray], Trace]]:
        """``samples`` (formula, data, trace) the metric evaluates; a formula outside its
        fragment, or one it refuses with an `stlopt.Error`, is replaced by another."""
        rng = random.Random(f"{self.seed}/{self.name}/{check}")
        nrng = np.random.default_rng([self.seed, len(check), len(self.name)])
        from ..properties.generate import random_formula, random_trace_arrays

        made = tries = 0
        while made < self.samples and tries < 20 * self.samples:
            tries += 1
            f = random_formula(rng, depth=3, dt=DT)
            if not self.info.accepts(f):
                continue
            from ..semantics.evaluator import horizon_samples

            # past the horizon by 2..15 samples: the value at t0 is defined
            n = horizon_samples(f, DT) + int(nrng.integers(*T))
            if batch is None:
                data = random_trace_arrays(nrng, n)
            else:
                rows = [random_trace_arrays(nrng, n) for _ in range(batch)]
                data = {c: np.stack([r[c] for r in rows]) for c in rows[0]}
            tr = Trace.from_arrays(dt=DT, **data)
            try:
                self.rho(f, tr, at="all")
            except Error:
                continue
            made += 1
            yield f, data, tr
        if made < max(1, self.samples // 2):
            raise fail(f"only {made} of {self.samples} random formulas could be evaluated "
                       f"({tries} tried): the metric refuses most formulas of its fragment")


def _close(got: Any, want: Any, what: str, f: Formula, rtol: float = RTOL) -> None:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    if got.shape != want.shape:
        raise fail(f"{what}: shape {got.shape}, expected {want.shape}, on {to_text(f)}")
    off = exceeds(got, want, rtol)
    if off is not None:
        d, i, tol = off
        raise fail(f"{what}: differs by {d:.3g} (tolerance {tol:.3g}) at entry {i} "
                   f"({float(got.ravel()[i])!r} vs {float(want.ravel()[i])!r}) on {to_text(f)}")


def _constants(m: _Metric) -> None:
    from ..properties.generate import random_trace_arrays
    from ..stl import parse

    nrng = np.random.default_rng(m.seed)
    traces = [Trace.from_arrays(dt=DT, **random_trace_arrays(nrng, 9)) for _ in range(2)]
    for c in (0.75, 2.0, -1.5, -0.25):
        f = parse(f"{c!r} > 0")
        first = None
        for tr in traces:
            sig = np.asarray(m.rho(f, tr, at="all").values, dtype=float)
            # time robustness is 0 at the last sample: the wrong sign is what is refused
            if np.sign(sig[0]) != np.sign(c) or np.any(np.sign(sig) == -np.sign(c)):
                raise fail(f"the constant predicate {c!r} > 0 has values {sig.tolist()}: "
                           f"the first must have the sign of {c!r}, none the opposite sign")
            if first is not None and not np.array_equal(sig, first):
                raise fail(f"the constant predicate {c!r} > 0 has values {first.tolist()} "
                           f"on one trace and {sig.tolist()} on another: a constant's value "
                           "cannot depend on the trace")
            first = sig
    for f, _data, tr in m.cases("atoms"):
        from ..stl.transforms import predicates

        for p in predicates(f):
            v = np.asarray(m.rho(p, tr, at="all").values, dtype=float)
            truth = np.asarray(satisfied(p, tr, at="all").values, dtype=bool)
            wrong = ((v > 0) & ~truth) | ((v < 0) & truth)
            if wrong.any():
                k = int(np.argmax(wrong))
                raise fail(f"the atom {to_text(p)} is {bool(truth[k])} at sample {k} but its "
                           f"value is {float(v[k])!r}")


def _signal(m: _Metric) -> None:
    for f, data, tr in m.cases("signal"):
        sig = m.rho(f, tr, at="all")
        _close(m.rho(f, tr), np.asarray(sig.values)[0], "the value (at=None) against the "
               "signal's first sample", f)
        shifted = Trace.from_arrays(dt=DT, t0=3.0, **data)
        _close(m.rho(f, shifted, at="all").values, sig.values, "the signal of the trace "
               "started at t0 = 3 s against the one started at 0", f)


def _batch(m: _Metric) -> None:
    for f, data, tr in m.cases("batch", batch=3):
        both = np.asarray(m.rho(f, tr, at="all").values, dtype=float)
        for i in range(3):
            one = Trace.from_arrays(dt=DT, **{c: v[i] for c, v in data.items()})
            _close(both[i], m.rho(f, one, at="all").values,
                   f"row {i} of a batch of 3 traces against the trace alone", f)


def _negation(m: _Metric) -> None:
    if "negation" not in m.info.laws:
        raise NotApplicable("the entry does not declare negation (rho(!phi) = -rho(phi))")
    for f, _data, tr in m.cases("negation"):
        if not m.info.accepts(Not(f)):
            continue
        _close(m.rho(Not(f), tr, at="all").values, -np.asarray(m.rho(f, tr, at="all").values),
               "rho(!phi) against -rho(phi)", f)


def _torch(m: _Metric) -> None:
    if not m.info.differentiable:
        raise NotApplicable("the entry is not differentiable (no torch form declared)")
    try:
        import torch
    except ModuleNotFoundError:
        raise NotApplicable("torch is not installed") from None
    for f, data, tr in m.cases("torch"):
        leaves = {c: torch.tensor(v, dtype=torch.float64, requires_grad=True)
                  for c, v in data.items()}
        try:
            got = m.rho(f, Trace.from_arrays(dt=DT, **leaves), at="all").values
        except Exception as exc:  # a NumPy-only operation on a tensor, say
            raise fail(f"evaluating on torch tensors raised {type(exc).__name__}: {exc} "
                       f"(on {to_text(f)})") from None
        if not isinstance(got, torch.Tensor):
            raise fail(f"on torch tensors the signal is a {type(got).__name__}, not a tensor "
                       f"(on {to_text(f)})")
        _close(got.detach().numpy(), m.rho(f, tr, at="all").values,
               "the torch signal against NumPy's", f)
        value = got[0]
        if bool(torch.isfinite(value)) and value.requires_grad:
            value.backward()
            for c, t in leaves.items():
                if t.grad is not None and not bool(torch.isfinite(t.grad).all()):
                    raise fail(f"the gradient d value / d {c} is not finite ({t.grad.tolist()})"
                               f" where the value is ({float(value)!r}) on {to_text(f)}")


def monitorable(info: MetricInfo) -> str | None:
    """None if the metric can be monitored online, else why not (its entry's
    ``online``)."""
    return info.online


def _monitor(m: _Metric) -> None:
    why = monitorable(m.info)
    if why is not None:
        raise NotApplicable(f"not monitorable: {why}")
    from ..monitor import Monitor
    from ..stl.transforms import predicates

    eps = np.finfo(float).eps
    for f, data, tr in m.cases("monitor"):
        sig = m.rho(f, tr, at="all")
        want = np.asarray(sig.values, dtype=float)[: sig.n_complete]
        S = max(float(np.max(np.abs(robustness(p, tr, at="all").values)))
                for p in predicates(f))
        T = len(next(iter(data.values())))
        for chunk in (1, 3):
            try:
                mon = Monitor(f, m.name, dt=DT, **m.params)
            except Error as exc:
                raise fail(f"the monitor refuses {to_text(f)}, which the metric evaluates "
                           f"offline: {exc}") from None
            got: list[Any] = []
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for s in range(0, T, chunk):
                    idx = slice(s, min(s + chunk, T))
                    got += mon.update_many(t=np.arange(T)[idx] * DT,
                                           **{c: v[idx] for c, v in data.items()})
            values = np.array([v.value for v in got], dtype=float)
            what = f"the monitor's values ({mon.route} route, {chunk} sample(s) per update)"
            if values.shape != want.shape:
                raise fail(f"{what}: {values.size} values, the offline signal has "
                           f"{want.size} complete samples, on {to_text(f)}")
            if mon.route == "streaming":
                _d, i = max_diff(values, want)
                if i >= 0:
                    raise fail(f"{what} differ from the offline signal at sample {i} "
                               f"({float(values[i])!r} vs {float(want[i])!r}); the streaming "
                               f"route gives the offline floats, on {to_text(f)}")
                continue
            fin = np.isfinite(want)
            if not np.array_equal(values[~fin], want[~fin]):
                raise fail(f"{what}: the infinite values differ from the offline signal's "
                           f"on {to_text(f)}")
            diff = np.abs(values[fin] - want[fin])
            bound = 8 * eps * np.maximum(S, np.abs(want[fin]))
            if not (diff <= bound).all():  # also catches NaN
                k = int(np.argmax(~(diff <= bound)))
                raise fail(f"{what} differ from the offline signal by {diff[k]:.3g}, more than "
                           f"8 eps max(S, |offline|) = {bound[k]:.3g} (docs/monitoring.md), "
                           f"on {to_text(f)}")


def _sound(m: _Metric) -> None:
    if m.info.claims.get("sound") is not True:
        raise NotApplicable("the entry does not claim soundness")
    from ..properties.audit import audit

    # the audit's cases are cheap (about 3 ms each): enough of them to find rare ones
    (cell,) = audit((m.name,), samples=max(10 * m.samples, 100), seed=m.seed,
                    properties=("sound",))
    if cell.counterexamples:
        raise fail(f"claims soundness, but {cell.counterexamples} of {cell.tried} cases have "
                   f"the wrong sign ({cell.note}); worst: {cell.worst}")


METRIC_CHECKS = {"constants": _constants, "signal": _signal, "batch": _batch,
                 "negation": _negation, "torch": _torch, "monitor": _monitor, "sound": _sound}


def check_metric(metric: str | MetricInfo, *, checks: Iterable[str] | None = None,
                 params: Mapping[str, Any] | None = None, samples: int = 12,
                 seed: int = 0) -> Report:
    """Run the metric contracts (module docstring) on ``metric``: a registered name, or a
    `MetricInfo` (registered for the duration of the check if it is not). ``checks``
    picks some (default all, in `METRIC_CHECKS` order); ``params`` are the metric's
    parameters (default: its ``audit_params``); ``samples`` random formulas per check.
    Returns check -> "ok" / "n/a: why"; raises `ContractError` (an AssertionError)
    naming the contract, the formula and the size of the difference."""
    info, added = _entry(metric)
    try:
        m = _Metric(info, dict(params or {}), samples, seed)
        return run_suite("metric", info.name, METRIC_CHECKS, checks, m)
    finally:
        if added:
            METRICS.unregister(info.name)


def _entry(metric: str | MetricInfo) -> tuple[MetricInfo, bool]:
    return registered(METRICS, MetricInfo, metric, "metric")
