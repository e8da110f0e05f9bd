"""stlpy's formula objects to stlopt formulas (`from_stlpy`) and back (`to_stlpy`).

stlpy (Kurtz and Lin) has no temporal nodes: ``G[a, b] phi`` is an ``STLTree`` "and"
whose children are the same object at the time steps ``a..b``, and an until is an "or"
of such conjunctions. `from_stlpy` reads the trees back into stlopt's operators: the
children of an "and" (an "or") are grouped by object, each group's time steps cut into
runs of consecutive steps, and each run becomes one ``G[a, b]`` (``F[a, b]``). Space
robustness is a min / max over the same values in both, so the translation is exact
for it (a differential test checks this against stlpy's own robustness), whether or not
stlpy's ``simplify()`` has flattened the tree. An until in stlpy's own layout (from step
0) comes back as one ``U``. A `NonlinearPredicate`'s function is traced once with symbolic
inputs, so ``r**2 - (y[0] - c)**2`` becomes that expression; a function that needs more
than ``+ - * /``, integer powers and ``abs`` is refused with the node's name.

stlpy's time steps become seconds: step ``k`` is ``k * dt`` (``dt = 1`` by default).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from ..errors import Error
from ..extras import MissingExtraError
from ..stl import ast as A
from ..stl import nnf, parse
from ..stl.transforms import channels as formula_channels

if TYPE_CHECKING:
    from stlpy.STL import LinearPredicate, NonlinearPredicate, STLFormula, STLTree

__all__ = ["from_stlpy", "to_stlpy", "InteropError"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class InteropError(Error, ValueError):
    """A formula object that has no counterpart on the other side: names the node."""


def _stlpy() -> ModuleType:
    try:
        import stlpy.STL as stl
    except ModuleNotFoundError:
        raise MissingExtraError("stlpy formulas need stlpy, which is not installed: "
                                "pip install 'stlopt[stlpy]'") from None
    return stl


def _channels(channels: Sequence[str] | None, d: int) -> tuple[str, ...]:
    if channels is None:
        return tuple(f"y{i}" for i in range(d))
    if isinstance(channels, str) or not isinstance(channels, Sequence):
        raise InteropError(f"channels: expected a list of {d} channel names, got {channels!r}")
    names = tuple(channels)
    if len(names) != d:
        raise InteropError(f"channels: the signal has {d} rows, {len(names)} names given")
    bad = [n for n in names if not isinstance(n, str) or not _NAME.fullmatch(n)]
    if bad:
        raise InteropError(f"channels: {bad[0]!r} is not a channel name (letters, digits, _)")
    if len(set(names)) != d:
        raise InteropError(f"channels: names must be distinct, got {list(names)!r}")
    return names


def _dt(dt: object) -> float:
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
            or dt <= 0:
        raise InteropError(f"dt: expected a finite number of seconds > 0, got {dt!r}")
    return float(dt)


def _describe(node: object) -> str:
    name = getattr(node, "name", None)
    return type(node).__name__ + (f" {name!r}" if name else "")


# ---------------------------------------------------------------- stlpy -> stlopt
def from_stlpy(spec: STLFormula, channels: Sequence[str] | None = None, dt: float = 1) -> A.Formula:
    """The stlopt formula of the stlpy formula ``spec`` over the channels ``channels``
    (the rows of stlpy's signal ``y``; default ``y0, y1, ..``), its time step ``k`` at
    ``k * dt`` seconds. Its space robustness on a trace equals stlpy's
    ``spec.robustness(y, 0)`` on the same samples."""
    stl = _stlpy()
    if not isinstance(spec, stl.STLFormula):
        raise InteropError(f"expected an stlpy formula (stlpy.STL.STLFormula), got "
                           f"{type(spec).__name__}")
    names = _channels(channels, int(spec.d))
    return _FromStlpy(stl, names, _dt(dt)).node(spec, "spec")


class _FromStlpy:
    """One translation: shared stlpy sub-formulas (``always`` repeats its child object
    at every step) are translated once and shared in the result."""

    def __init__(self, stl: ModuleType, names: tuple[str, ...], dt: float) -> None:
        self.stl, self.names, self.dt = stl, names, dt
        self.done: dict[int, A.Formula] = {}

    def seconds(self, k: int) -> float:
        """Step ``k`` in seconds, as written (``3 * 0.1`` is 0.3, not 0.30000000000000004)."""
        return float(f"{k * self.dt:.12g}")

    def node(self, f: STLFormula, where: str) -> A.Formula:
        key = id(f)
        if key not in self.done:
            self.done[key] = self._node(f, where)
        return self.done[key]

    def _node(self, f: STLFormula, where: str) -> A.Formula:
        stl = self.stl
        if getattr(f, "d", None) != len(self.names):
            raise InteropError(f"{where} ({_describe(f)}): over a signal of dimension "
                               f"{getattr(f, 'd', '?')}, the formula's is {len(self.names)}")
        if isinstance(f, stl.LinearPredicate):
            return self._linear(f, where)
        if isinstance(f, stl.NonlinearPredicate):
            return self._nonlinear(f, where)
        if isinstance(f, stl.STLTree):
            return self._tree(f, where)
        raise InteropError(f"{where} ({_describe(f)}): stlopt cannot translate this node "
                           "(it reads LinearPredicate, NonlinearPredicate and STLTree)")

    def _linear(self, f: LinearPredicate, where: str) -> A.Formula:
        a = np.asarray(f.a, dtype=float).reshape(-1)
        b = float(np.asarray(f.b, dtype=float).reshape(-1)[0])
        terms = [(float(c), self.names[i]) for i, c in enumerate(a) if c != 0.0]
        if not terms or not all(math.isfinite(c) for c, _ in terms) or not math.isfinite(b):
            raise InteropError(f"{where} ({_describe(f)}): a linear predicate needs finite "
                               f"coefficients, one of them non-zero (a = {a.tolist()}, b = {b})")
        if len(terms) == 1 and abs(terms[0][0]) == 1.0:  # x >= b, or -x >= b as x <= -b
            c, name = terms[0]
            if c > 0:
                return A.Predicate(A.Var(name), ">=", A.Const(b))
            return A.Predicate(A.Var(name), "<=", A.Const(-b))
        expr: A.Expr | None = None
        for c, name in terms:
            term = A.Var(name) if abs(c) == 1.0 else A.BinOp("*", A.Const(abs(c)), A.Var(name))
            if expr is None:
                expr = term if c > 0 else A.Neg(term)
            else:
                expr = A.BinOp("+" if c > 0 else "-", expr, term)
        assert expr is not None
        return A.Predicate(expr, ">=", A.Const(b))

    def _nonlinear(self, f: NonlinearPredicate, where: str) -> A.Formula:
        y = np.empty(len(self.names), dtype=object)
        for i, name in enumerate(self.names):
            y[i] = _Sym(A.Var(name))
        try:
            out = f.g(y)
            if isinstance(out, np.ndarray) and out.size == 1:
                out = out.reshape(-1)[0]
            expr = _lift(out)
        except Exception as exc:
            raise InteropError(
                f"{where} ({_describe(f)}): its function g(y) uses an operation stlopt's "
                f"predicates lack ({type(exc).__name__}: {exc}); they have + - * /, integer "
                "powers and abs of the signal's rows") from None
        if isinstance(expr, A.Const):
            raise InteropError(f"{where} ({_describe(f)}): g(y) does not depend on y")
        return A.Predicate(expr, ">=", A.Const(0.0))

    def _tree(self, f: STLTree, where: str) -> A.Formula:
        kind = f.combination_type
        subs, steps = list(f.subformula_list), list(f.timesteps)
        if kind not in ("and", "or") or len(subs) != len(steps) or not subs \
                or not all(isinstance(t, int) and t >= 0 for t in steps):
            raise InteropError(f"{where} ({_describe(f)}): expected an 'and' / 'or' of "
                               "sub-formulas at time steps >= 0")
        until = self._until(f, where) if kind == "or" else None
        if until is not None:
            return until
        groups: dict[int, tuple[int, STLFormula, list[int]]] = {}
        for i, (sub, t) in enumerate(zip(subs, steps, strict=True)):
            groups.setdefault(id(sub), (i, sub, []))[2].append(t)
        temporal = A.Always if kind == "and" else A.Eventually
        parts: list[A.Formula] = []
        for i, sub, ts in groups.values():
            child = self.node(sub, f"{where}.subformula_list[{i}]")
            for a, b in _runs(sorted(set(ts))):
                parts.append(child if a == b == 0 else
                             temporal(A.Interval(self.seconds(a), self.seconds(b)), child))
        if len(parts) == 1:
            return parts[0]
        return (A.And if kind == "and" else A.Or)(tuple(parts))

    def _until(self, f: STLTree, where: str) -> A.Formula | None:
        """``phi U[0, b] psi`` if ``f`` is stlpy's until from step 0, else None: an "or"
        at step 0 of conjunctions ``phi`` at ``0..k-1``, ``psi`` at ``k``, ``k = 0..b``."""
        subs = f.subformula_list
        if len(subs) < 2 or any(t != 0 for t in f.timesteps):
            return None
        phi = psi = None
        for k, c in enumerate(subs):
            if not isinstance(c, self.stl.STLTree) or c.combination_type != "and" \
                    or list(c.timesteps) != list(range(k + 1)):
                return None
            *left, right = c.subformula_list
            psi = right if psi is None else psi
            if right is not psi:
                return None
            for x in left:
                phi = x if phi is None else phi
                if x is not phi:
                    return None
        if phi is None or psi is None:
            return None
        return A.Until(A.Interval(0.0, self.seconds(len(subs) - 1)),
                       self.node(phi, f"{where}.subformula_list[1].subformula_list[0]"),
                       self.node(psi, f"{where}.subformula_list[0].subformula_list[0]"))


def _runs(ts: list[int]) -> list[tuple[int, int]]:
    """Sorted distinct steps cut into maximal runs of consecutive steps."""
    out: list[tuple[int, int]] = []
    for t in ts:
        if out and t == out[-1][1] + 1:
            out[-1] = (out[-1][0], t)
        else:
            out.append((t, t))
    return out


class _Sym:
    """A stlopt expression standing in for a number while stlpy's ``g(y)`` runs."""

    __slots__ = ("e",)
    __array_ufunc__ = None  # numpy defers to the reflected operators below

    def __init__(self, e: A.Expr) -> None:
        self.e = e

    def _bin(self, op: str, other: _Sym | float, flip: bool = False) -> _Sym:
        o = _lift(other)
        return _Sym(A.BinOp(op, o, self.e) if flip else A.BinOp(op, self.e, o))

    def __add__(self, o: _Sym | float) -> _Sym:
        return self._bin("+", o)

    def __radd__(self, o: _Sym | float) -> _Sym:
        return self._bin("+", o, True)

    def __sub__(self, o: _Sym | float) -> _Sym:
        return self._bin("-", o)

    def __rsub__(self, o: _Sym | float) -> _Sym:
        return self._bin("-", o, True)

    def __mul__(self, o: _Sym | float) -> _Sym:
        return self._bin("*", o)

    def __rmul__(self, o: _Sym | float) -> _Sym:
        return self._bin("*", o, True)

    def __truediv__(self, o: _Sym | float) -> _Sym:
        return self._bin("/", o)

    def __rtruediv__(self, o: _Sym | float) -> _Sym:
        return self._bin("/", o, True)

    def __neg__(self) -> _Sym:
        return _Sym(A.Neg(self.e))

    def __pos__(self) -> _Sym:
        return self

    def __abs__(self) -> _Sym:
        return _Sym(A.Abs(self.e))

    def __pow__(self, n: object) -> _Sym:
        if isinstance(n, bool) or not isinstance(n, int | float | np.number) \
                or float(n) != int(n) or not 1 <= int(n) <= 16:
            raise TypeError(f"power {n!r} (only integer powers 1..16)")
        out = self.e
        for _ in range(int(n) - 1):
            out = A.BinOp("*", out, self.e)
        return _Sym(out)

    def __bool__(self) -> bool:
        raise TypeError("a comparison or branch on the signal's value")


def _lift(v: object) -> A.Expr:
    if isinstance(v, _Sym):
        return v.e
    if isinstance(v, bool) or not isinstance(v, int | float | np.number):
        raise TypeError(f"a value of type {type(v).__name__}")
    if not math.isfinite(float(v)):
        raise TypeError(f"the constant {v!r}")
    return A.Const(float(v))


# ---------------------------------------------------------------- stlopt -> stlpy
def to_stlpy(formula: str | A.Formula, channels: Sequence[str] | None = None,
             dt: float = 1) -> STLFormula:
    """The stlpy formula of ``formula`` over the signal rows ``channels`` (default: the
    formula's channels, sorted), its seconds at steps of ``dt``. Intervals must fall on
    whole steps; an until or release whose window starts after 0 has no stlpy form
    (stlpy's until holds its left side from the window's start, stlopt's from now)."""
    stl = _stlpy()
    f = parse(formula) if isinstance(formula, str) else formula
    if not isinstance(f, A.Predicate | A.Not | A.And | A.Or | A.Always | A.Eventually
                      | A.Until | A.Release):
        raise InteropError(f"expected specification text or a stlopt formula, got "
                           f"{type(formula).__name__}")
    if channels is None:
        names = tuple(sorted(formula_channels(f)))
    elif isinstance(channels, str) or not isinstance(channels, Sequence):
        raise InteropError(f"channels: expected a list of channel names, got {channels!r}")
    else:
        names = _channels(channels, len(channels))
    missing = sorted(formula_channels(f) - set(names))
    if missing:
        raise InteropError(f"channels: the formula reads {', '.join(missing)}, not among "
                           f"{', '.join(names)}")
    return _ToStlpy(stl, names, _dt(dt)).node(nnf(f))


class _ToStlpy:
    def __init__(self, stl: ModuleType, names: tuple[str, ...], dt: float) -> None:
        self.stl, self.names, self.dt = stl, names, dt
        self.index = {n: i for i, n in enumerate(names)}

    def steps(self, f: A.Always | A.Eventually | A.Until | A.Release) -> tuple[int, int]:
        a, b = f.interval.a / self.dt, f.interval.b / self.dt
        if abs(a - round(a)) > 1e-9 or abs(b - round(b)) > 1e-9:
            raise InteropError(f"{f}: its interval [{f.interval.a:g}, {f.interval.b:g}] does "
                               f"not fall on whole steps of dt = {self.dt:g}")
        return round(a), round(b)

    def node(self, f: A.Formula) -> STLFormula:
        stl = self.stl
        if isinstance(f, A.Predicate):
            return self.predicate(f)
        if isinstance(f, A.And | A.Or):
            kids = [self.node(c) for c in f.children]
            kind = "and" if isinstance(f, A.And) else "or"
            return kids[0] if len(kids) == 1 else stl.STLTree(kids, kind, [0] * len(kids))
        if isinstance(f, A.Always | A.Eventually):
            a, b = self.steps(f)
            child = self.node(f.child)
            return child.always(a, b) if isinstance(f, A.Always) else child.eventually(a, b)
        if isinstance(f, A.Until):
            a, b = self.steps(f)
            if a != 0:
                raise InteropError(f"{f}: stlpy's until holds its left side from the "
                                   "window's start, stlopt's from now; only U[0, b] translates")
            return self.node(f.left).until(self.node(f.right), 0, b)
        a, b = self.steps(f)  # release: stlpy has none, so its dual's layout, by hand
        if a != 0:
            raise InteropError(f"{f}: a release whose window starts after 0 has no stlpy form "
                               "(stlpy's until, its dual, holds its left side from the "
                               "window's start); only R[0, b] translates")
        phi, psi = self.node(f.left), self.node(f.right)
        return stl.STLTree([stl.STLTree([phi] * k + [psi], "or", list(range(k + 1)))
                            for k in range(b + 1)], "and", [0] * (b + 1))

    def predicate(self, p: A.Predicate) -> STLFormula:
        sign = 1.0 if p.op in (">", ">=") else -1.0
        lin = _linear(A.BinOp("-", p.lhs, p.rhs))
        d = len(self.names)
        if lin is not None:
            coef, c = lin
            a = np.zeros(d)
            for name, v in coef.items():
                a[self.index[name]] = sign * v
            if np.any(a != 0):
                return self.stl.LinearPredicate(a, -sign * c, name=str(p))
        index, lhs, rhs = self.index, p.lhs, p.rhs

        # plain operators: numbers here, and traced back by from_stlpy
        def g(y: np.ndarray) -> float:
            return sign * (_value(lhs, y, index) - _value(rhs, y, index))

        return self.stl.NonlinearPredicate(g, d, name=str(p))


_OPS = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b,
        "/": lambda a, b: a / b}


def _value(e: A.Expr, y: np.ndarray, index: dict[str, int]) -> float:
    if isinstance(e, A.Var):
        return y[index[e.name]]
    if isinstance(e, A.Const):
        return e.value
    if isinstance(e, A.BinOp):
        return _OPS[e.op](_value(e.left, y, index), _value(e.right, y, index))
    if isinstance(e, A.Neg):
        return -_value(e.operand, y, index)
    return abs(_value(e.operand, y, index))


def _linear(e: A.Expr) -> tuple[dict[str, float], float] | None:
    """``e`` as (coefficients by channel, constant), or None where it is not linear."""
    if isinstance(e, A.Var):
        return {e.name: 1.0}, 0.0
    if isinstance(e, A.Const):
        return {}, float(e.value)
    if isinstance(e, A.Neg):
        inner = _linear(e.operand)
        return None if inner is None else _scale(inner, -1.0)
    if isinstance(e, A.BinOp):
        left, right = _linear(e.left), _linear(e.right)
        if left is None or right is None:
            return None
        if e.op in "+-":
            s = 1.0 if e.op == "+" else -1.0
            coef = dict(left[0])
            for k, v in right[0].items():
                coef[k] = coef.get(k, 0.0) + s * v
            return coef, left[1] + s * right[1]
        if e.op == "*":
            if not left[0]:
                return _scale(right, left[1])
            if not right[0]:
                return _scale(left, right[1])
            return None
        if e.op == "/" and not right[0] and right[1] != 0:
            return _scale(left, 1.0 / right[1])
    return None


def _scale(lin: tuple[dict[str, float], float], s: float) -> tuple[dict[str, float], float]:
    return {k: s * v for k, v in lin[0].items()}, s * lin[1]

