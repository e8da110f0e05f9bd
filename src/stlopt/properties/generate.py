"""Random formulas and traces: the cases of the property audit and of the tests.

One seeded generator (driven by a `random.Random`) so the audit, the RTAMT
differential test, the printer round trip and the naive-reference tests all draw
from the same space: every operator, nested temporal operators, n-ary and/or,
arithmetic predicates.
"""

from __future__ import annotations

import random

import numpy as np

from stlopt.stl.ast import (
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

CHANNELS = ("x", "y", "z")


def random_expr(rng: random.Random, depth: int = 2, *, division: bool = False,
                smooth: bool = False) -> Expr:
    """``smooth``: no ``abs`` (a kink of the predicate is not the metric's)."""
    roll = rng.random()
    if depth <= 0 or roll < 0.45:
        return Var(rng.choice(CHANNELS)) if rng.random() < 0.7 else Const(_const(rng))
    if roll < 0.55 and not smooth:
        inner = random_expr(rng, depth - 1, division=division)
        return Abs(inner)
    if roll < 0.62:
        inner = Var(rng.choice(CHANNELS))
        return Neg(inner)
    ops = "+-*/" if division else "+-*"
    return BinOp(rng.choice(ops), random_expr(rng, depth - 1, division=division, smooth=smooth),
                 random_expr(rng, depth - 1, division=division, smooth=smooth))


def _const(rng: random.Random) -> float:
    return rng.choice([0.0, 1.0, -1.0, 0.5, 2.0, round(rng.uniform(-3, 3), 3)])


def random_predicate(rng: random.Random, *, smooth: bool = False) -> Predicate:
    lhs = random_expr(rng, 2, smooth=smooth)
    rhs = random_expr(rng, 1, smooth=smooth) if rng.random() < 0.4 else Const(_const(rng))
    return Predicate(lhs, rng.choice([">", ">=", "<", "<="]), rhs)


def random_interval(rng: random.Random, dt: float = 1.0, max_b: int = 6) -> Interval:
    a = rng.randint(0, max_b)
    b = rng.randint(a, max_b)
    return Interval(a * dt, b * dt)


def random_formula(rng: random.Random, depth: int = 3, *, dt: float = 1.0,
                   temporal: bool = True, smooth: bool = False) -> Formula:
    if depth <= 0 or rng.random() < 0.2:
        return random_predicate(rng, smooth=smooth)
    kinds = ["not", "and", "or"]
    if temporal:
        kinds += ["G", "F", "G", "F", "U", "R"]
    kind = rng.choice(kinds)

    def sub() -> Formula:
        return random_formula(rng, depth - 1, dt=dt, temporal=temporal, smooth=smooth)

    if kind == "not":
        return Not(sub())
    if kind in ("and", "or"):
        kids = tuple(sub() for _ in range(rng.randint(2, 4)))
        return And(kids) if kind == "and" else Or(kids)
    if kind in ("G", "F"):
        return (Always if kind == "G" else Eventually)(random_interval(rng, dt), sub())
    return (Until if kind == "U" else Release)(random_interval(rng, dt), sub(), sub())


_MIXED = ("not", "and", "or", "O", "H", "S", "prev", "sprev", "O", "H", "S", "F", "G", "U")
_EVERY = ("not", "and", "or", "O", "H", "S", "T", "prev", "sprev", "F", "G", "U", "R")


def random_mixed_formula(rng: random.Random, depth: int, dt: float, *,
                         duals: bool = False) -> Formula:
    """Random formulas over past and future operators, past ones twice as likely; with
    ``duals``, every operator alike, trigger and release included (RTAMT has neither)."""
    if depth <= 0 or rng.random() < 0.2:
        return random_predicate(rng)
    kind = rng.choice(_EVERY if duals else _MIXED)

    def sub() -> Formula:
        return random_mixed_formula(rng, depth - 1, dt, duals=duals)

    if kind == "not":
        return Not(sub())
    if kind in ("and", "or"):
        kids = tuple(sub() for _ in range(rng.randint(2, 3)))
        return And(kids) if kind == "and" else Or(kids)
    if kind in ("prev", "sprev"):
        return Prev(sub(), weak=kind == "prev")
    iv = random_interval(rng, dt)
    unary = {"O": Once, "H": Historically, "F": Eventually, "G": Always}
    if kind in unary:
        return unary[kind](iv, sub())
    binary = {"S": Since, "T": Trigger, "U": Until, "R": Release}
    return binary[kind](iv, sub(), sub())


def random_trace_arrays(rng: np.random.Generator, T: int, channels: tuple[str, ...] = CHANNELS
                        ) -> dict[str, np.ndarray]:
    """Smooth-ish random walks with a few exact ties and zeros, to probe edge cases."""
    out = {}
    for c in channels:
        v = np.round(np.cumsum(rng.normal(0, 1, T)) * 0.5, 2)
        v[rng.integers(0, T, size=max(1, T // 10))] = 0.0
        out[c] = v
    return out
