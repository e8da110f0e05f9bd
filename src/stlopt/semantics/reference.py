"""Each metric's mathematics in plain form: AND and OR of a list of values, as the
definitions in docs/semantics.md read, with no vectorisation, no windows trickery and
no shared code with the kernels.

These classes are the oracle of the differential tests (``tests/naive.py`` runs any
formula through them by brute force) and the place a new metric states its maths: a
metric's registry entry names its class (``reference=``). ``m`` supplies ``exp``,
``log`` and ``log1p`` (floats, or mpmath for exact references). Hooks a metric may
override: ``nnf`` (evaluated on the negation normal form), ``normalise`` (a predicate's
value, e.g. AGM's clipping to [-1, 1]), ``window`` (F / G over a window, e.g. avg's
running-extremum mean) and ``from_runs`` (time robustness: predicates by the length of
their truth runs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, TypeAlias

if TYPE_CHECKING:
    from mpmath import mpf

__all__ = ["Reference", "MinMax", "Time", "Avg", "LSE", "Smooth", "AGM", "NEW"]

INF = math.inf
# a value: a float, or an mpmath number for an exact reference (``m=mpmath``)
Value: TypeAlias = "float | mpf"


class Reference:
    nnf = False
    from_runs = False

    def __init__(self, m: ModuleType = math, **params: float) -> None:  # the metric's numbers
        self.m, self.p = m, params

    def AND(self, r: Sequence[Value]) -> Value:
        raise NotImplementedError

    def OR(self, r: Sequence[Value]) -> Value:
        raise NotImplementedError

    def normalise(self, v: float, scale: float) -> float:
        return v

    def window(self, vals: Sequence[Value], eventually: bool) -> Value:
        return self.OR(vals) if eventually else self.AND(vals)

    def _lse(self, vals: Sequence[Value]) -> Value:  # log sum exp, shifted by the max
        top = max(vals)
        if top in (INF, -INF):
            return top
        return top + self.m.log(sum(self.m.exp(v - top) for v in vals))


class MinMax(Reference):
    """Space robustness: AND = min, OR = max."""

    def AND(self, r: Sequence[Value]) -> Value:
        return min(r)

    def OR(self, r: Sequence[Value]) -> Value:
        return max(r)


class Time(MinMax):
    """Time robustness: predicates by their truth runs, composites as space."""

    from_runs = True


class Avg(MinMax):
    """avg: F / G as the mean of the running maximum / minimum over the window."""

    def window(self, vals: Sequence[Value], eventually: bool) -> Value:
        run: list[Value] = []
        for v in vals:
            run.append(v if not run else (max(run[-1], v) if eventually else min(run[-1], v)))
        last, n = run[-1], len(vals)
        if eventually:
            return sum(max(x, 0.0) for x in run) / n if last > 0 else last
        return last if last > 0 else sum(min(x, 0.0) for x in run) / n


class LSE(Reference):
    def AND(self, r: Sequence[Value]) -> Value:
        k = self.p.get("k", 10.0)
        return -self._lse([-k * v for v in r]) / k

    def OR(self, r: Sequence[Value]) -> Value:
        k = self.p.get("k", 10.0)
        return self._lse([k * v for v in r]) / k


class Smooth(Reference):
    """AND: log-sum-exp soft min (``k_and``); OR: Boltzmann mean (``k_or``); on the NNF."""

    nnf = True

    def AND(self, r: Sequence[Value]) -> Value:
        k = self.p.get("k_and", self.p.get("k2", 10.0))
        return -self._lse([-k * v for v in r]) / k

    def OR(self, r: Sequence[Value]) -> Value:
        k = self.p.get("k_or", self.p.get("k1", 10.0))
        top = max(r)
        if top in (INF, -INF):
            return top
        ws = [self.m.exp(k * (v - top)) for v in r]
        return sum(v * w for v, w in zip(r, ws, strict=True) if w > 0) / sum(ws)


class AGM(Reference):
    """Arithmetic mean of the negative parts, or geometric mean of ``1 + r``."""

    def normalise(self, v: float, scale: float) -> float:
        return max(-1.0, min(1.0, v / scale))

    def AND(self, r: Sequence[Value]) -> Value:
        if any(v <= 0 for v in r):
            return sum(min(v, 0.0) for v in r) / len(r)
        return self.m.exp(sum(self.m.log1p(v) for v in r) / len(r)) - 1

    def OR(self, r: Sequence[Value]) -> Value:
        if any(v > 0 for v in r):
            return sum(max(v, 0.0) for v in r) / len(r)
        return 1 - self.m.exp(sum(self.m.log1p(-v) for v in r) / len(r))


class NEW(Reference):
    """Weighted mean relative to the minimum (``nu``); OR by duality."""

    def AND(self, r: Sequence[Value]) -> Value:
        nu = self.p.get("nu", 1.0)
        rmin = min(r)
        if rmin in (INF, -INF):
            return rmin
        if rmin == 0:
            return 0.0
        rt = [(v - rmin) / rmin if v != INF else (INF if rmin > 0 else -INF) for v in r]
        if rmin < 0:
            num = sum(rmin * self.m.exp(t) * self.m.exp(nu * t) for t in rt)
            den = sum(self.m.exp(nu * t) for t in rt)
        else:
            ws = [self.m.exp(-nu * t) for t in rt]
            num = sum(v * w for v, w in zip(r, ws, strict=True) if w > 0)
            den = sum(ws)
        return num / den

    def OR(self, r: Sequence[Value]) -> Value:
        return -self.AND([-v for v in r])
