#!/usr/bin/env python
"""Fuzz stlopt's public surface with random formulas and traces (run by hand, not by CI).

    python bench/fuzz.py --formulas 100000 --jobs 2        # the issue's run
    python bench/fuzz.py --formulas 2000 --seed 7          # a quick one
    python bench/fuzz.py --only 1234 --seed 0              # one case, every finding shown

Every case is drawn from its own generators, seeded by ``(--seed, case index)`` (no
``hash()``, no global state), so a case is the same whatever ``--jobs`` is and a reported
case is regenerated with ``--only INDEX``. A case is a random formula (predicates with
``+ - * /``, unary minus and ``abs``, chained comparisons, ``! & | ->``, n-ary and
explicitly grouped and/or, ``F G U R`` with intervals on, off and between the trace's
sample grid -- an interval that holds no sample must be refused -- and sometimes far
past the trace), spelt as text with definitions ``A := ...;``, comments, keyword and
symbol spellings, redundant parentheses and odd whitespace, and a random trace (1..300
samples, random dt and t0, values with exact zeros, ties, magnitudes up to 1e12 and
down to 1e-12, sometimes a batch axis, channel bounds or AGM scales). Checks per case:

- parse: the generated text parses to the generated formula;
- printer: ``parse(str(phi)) == phi``, printing idempotent (for the few ASTs the parser
  never builds, such as ``Neg(Const)``, equal evaluation instead);
- numpy <metric>: ``robustness`` at t0 and ``at="all"`` for all seven metrics and
  ``satisfied``: exceptions other than `stlopt.Error` (class: type + innermost stlopt
  frame), NaN, refusals the metric does not document (a metric refusing what space
  accepts: avg's until / nesting and AGM's missing bounds are documented), a value at t0
  (or at a random complete sample) that differs from the signal there, signal shapes and
  ``n_complete`` that disagree, an interval holding no sample that is not refused;
- sign: space, time, avg and new must agree in sign with `stlopt.satisfied` (value > 0
  -> satisfied, value < 0 -> violated) at t0 and at every sample of the signal; lse,
  smooth and agm are documented as unsound, so theirs are counted, not flagged;
- torch <metric>: float64 leaves with ``requires_grad``; value at t0 plus the finite
  values of the signal, summed, backward: NaN gradients, torch values against NumPy's
  (rtol 1e-9, atol 1e-12) for space, lse, smooth, agm, new (and, without gradients,
  time and avg);
- csv: the trace written to CSV and read back with `Trace.from_csv` (exact values), and
  a mutated copy (duplicate / empty / quoted names, BOM, CRLF, no time column, junk cells,
  ragged rows, non-uniform or decreasing stamps, bad bytes, ...): exceptions other than
  `stlopt.Error`, files that must fail but load, files that must load but differ;
- toml: mutated copies of ``src/stlopt/tasks/paper.toml`` (keys deleted, types changed,
  out-of-range numbers, nan / inf, the case's formula as the spec, lines dropped or
  truncated) through `stlopt.tasks.files.task_from_toml` (and, when accepted, the planar
  environment built from it): exceptions other than `stlopt.Error`;
- cli: `stlopt.cli.main` in-process on every ``--cli-every``-th case (``eval`` with
  ``--metric all``, ``--at all``, ``--at T``, ``--json``, ``--out``, bad arguments;
  ``simulate`` on the mutated task): exceptions escaping ``main``, exit codes other than
  0 / 1 / 2, ``--json`` output that is not JSON, values that differ from the API's.

The table at the end counts, per check: runs, crashes (exceptions other than
`stlopt.Error`), NaN values, NaN gradients, sign disagreements, mismatches (round trips,
value comparisons, files accepted or refused wrongly) and refusals no document explains;
then every class with its count, the first ``--report-examples`` examples and a minimal
reproducer (greedily shrunk formula and trace), and the wall time.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import math
import multiprocessing
import os
import random
import re
import sys
import tempfile
import time
import tomllib
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import stlopt  # noqa: E402
import stlopt.cli  # noqa: E402
from stlopt.envs import ENVIRONMENTS  # noqa: E402
from stlopt.stl.ast import (  # noqa: E402
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
    Expr,
    Formula,
    Interval,
    Neg,
    Not,
    Or,
    Predicate,
    Release,
    Until,
    Var,
)
from stlopt.tasks.files import task_from_toml  # noqa: E402

try:
    import torch
except ImportError:  # pragma: no cover - the torch extra is optional
    torch = None

ROOT = Path(__file__).resolve().parent.parent
PAPER_TOML = ROOT / "src" / "stlopt" / "tasks" / "paper.toml"

METRICS = tuple(stlopt.METRICS)  # space, time, lse, smooth, agm, avg, new
SOUND = ("space", "time", "avg", "new")  # sign must agree with satisfied
UNSOUND = ("lse", "smooth", "agm")  # documented unsound: counted, not flagged
DIFFERENTIABLE = ("space", "lse", "smooth", "agm", "new")
RTOL, ATOL = 1e-9, 1e-12
TOL = 1e-9  # the evaluator's window tolerance, in dt

CHANNEL_POOL = ("x", "y", "z", "Gx", "v_1", "android")
KEYWORDS = {"G", "F", "U", "R", "abs", "not", "and", "or", "implies", "always", "eventually",
            "until", "release"}
DTS = (1.0, 0.5, 0.1, 0.25, 0.01, 1 / 3, 0.3, 1e-3, 2.0, 0.2)
COMMENTS = ("c", "F[0, 1] x > 0 & (", "A := x > 0;", "caf\u00e9 \u2192 \u2200 t", "#", "")

# kinds of finding, the table's columns (refusal: a stlopt.Error no document explains)
KINDS = ("crash", "nan", "nangrad", "sign", "mismatch", "refusal")
INFO_KINDS = ("sign-info", "nangrad-info", "info")  # shown, not counted as failures
# docs/semantics.md "Gradients": a predicate whose constants lie beyond this (or an AGM
# scale below its inverse) may overflow inside autograd although its value is finite
HUGE = 1e100


# ============================================================== the generator
def fold(e: Expr) -> float | str | None:
    """The value of a constant expression as the parser folds it, None if it reads a
    channel, "bad" if the parser refuses it (division by zero, non-finite)."""
    if isinstance(e, Const):
        return e.value
    if isinstance(e, Var):
        return None
    if isinstance(e, (Neg, Abs)):
        v = fold(e.operand)
        if v is None or v == "bad":
            return v
        return -v if isinstance(e, Neg) else abs(v)
    a, b = fold(e.left), fold(e.right)
    if "bad" in (a, b):
        return "bad"
    if e.op == "/" and b == 0:
        return "bad"
    if a is None or b is None:
        return None
    with np.errstate(all="ignore"):
        v = {"+": a + b, "-": a - b, "*": a * b}[e.op] if e.op != "/" else a / b
    return v if math.isfinite(v) else "bad"


def holds_sample(i: Interval, dt: float) -> bool:
    return math.ceil(i.a / dt - TOL) <= math.floor(i.b / dt + TOL)


def temporal_nodes(f: Formula) -> Iterator[Formula]:
    stack = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, (Always, Eventually, Until, Release)):
            yield g
        stack.extend(sub_formulas(g))


def sub_formulas(f: Formula) -> tuple[Formula, ...]:
    if isinstance(f, (Not, Always, Eventually)):
        return (f.child,)
    if isinstance(f, (And, Or)):
        return f.children
    if isinstance(f, (Until, Release)):
        return (f.left, f.right)
    return ()


def predicates(f: Formula) -> list[Predicate]:
    out: list[Predicate] = []
    stack = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, Predicate):
            out.append(g)
        stack.extend(sub_formulas(g))
    return out


def expr_nodes(e: Expr) -> Iterator[Expr]:
    yield e
    if isinstance(e, (Neg, Abs)):
        yield from expr_nodes(e.operand)
    elif isinstance(e, BinOp):
        yield from expr_nodes(e.left)
        yield from expr_nodes(e.right)


def channels_of(f: Formula) -> set[str]:
    return {n.name for p in predicates(f) for side in (p.lhs, p.rhs) for n in expr_nodes(side)
            if isinstance(n, Var)}


def canonical(f: Formula) -> bool:
    """Whether the parser can build ``f`` (no Neg(Const), no constant it refuses)."""
    for p in predicates(f):
        for side in (p.lhs, p.rhs):
            if fold(side) == "bad":
                return False
            for n in expr_nodes(side):
                if isinstance(n, Neg) and isinstance(n.operand, Const):
                    return False
                if fold(n) == "bad":
                    return False
    return True


def depth(f: Formula | Expr) -> int:
    """`stlopt.stl.transforms.depth`'s count (every node but channels and numbers)."""
    if isinstance(f, (Var, Const)):
        return 0
    if isinstance(f, (Neg, Abs)):
        return 1 + depth(f.operand)
    if isinstance(f, BinOp):
        return 1 + max(depth(f.left), depth(f.right))
    if isinstance(f, Predicate):
        return 1 + max(depth(f.lhs), depth(f.rhs))
    return 1 + max(depth(c) for c in sub_formulas(f))


class FormulaGen:
    """Random formulas over ``chans``; constants often taken from the trace (exact zeros)."""

    def __init__(self, rnd: random.Random, chans: list[str], dt: float, T: int,
                 values: dict[str, np.ndarray], *, canonical: bool = True) -> None:
        self.rnd, self.chans, self.dt, self.T = rnd, chans, dt, T
        self.samples = np.concatenate([v.ravel() for v in values.values()])
        self.canonical = canonical

    def const(self) -> float:
        r = self.rnd
        if r.random() < 0.4:
            return float(self.samples[r.randrange(self.samples.size)])
        pick = r.randrange(14)
        if pick == 12:
            return round(r.uniform(-3, 3), 3)
        if pick == 13:
            return r.choice((-1, 1)) * 10 ** r.uniform(-12, 12)
        return (0.0, 1.0, -1.0, 0.5, 2.0, 0.1, 3.0, 1e12, -1e12, 1e-12, -1e-12, 1e300)[pick]

    def var(self) -> Var:
        return Var(self.rnd.choice(self.chans))

    def expr(self, d: int) -> Expr:
        r = self.rnd
        roll = r.random()
        if d <= 0 or roll < 0.4:
            return self.var() if r.random() < 0.7 else Const(self.const())
        if roll < 0.5:
            return Abs(self.expr(d - 1))
        if roll < 0.58:
            inner = self.expr(d - 1)
            if isinstance(inner, Const) and self.canonical:
                inner = self.var()  # the parser folds "-3" into Const(-3)
            return Neg(inner)
        op = r.choice("++--**//")
        e = BinOp(op, self.expr(d - 1), self.expr(d - 1))
        if self.canonical and fold(e) == "bad":
            return self.var()
        return e

    def predicate(self) -> Predicate:
        r = self.rnd
        if r.random() < 0.03:  # constants only
            return Predicate(Const(self.const()), r.choice((">", ">=", "<", "<=")),
                             Const(self.const()))
        lhs = self.expr(r.choice((0, 0, 1, 2)))
        if r.random() < 0.6:
            rhs: Expr = Const(self.const())
        else:
            rhs = self.expr(r.choice((0, 1)))
        if self.canonical and (fold(lhs) == "bad" or fold(rhs) == "bad"):
            lhs, rhs = self.var(), Const(0.0)
        return Predicate(lhs, r.choice((">", ">=", "<", "<=")), rhs)

    def chain(self) -> And:
        n = self.rnd.choice((2, 2, 3))
        operands = [self.expr(self.rnd.choice((0, 0, 1))) for _ in range(n + 1)]
        if self.canonical:
            operands = [self.var() if fold(o) == "bad" else o for o in operands]
        return And(tuple(Predicate(operands[i], self.rnd.choice((">", ">=", "<", "<=")),
                                   operands[i + 1]) for i in range(n)))

    def interval(self) -> Interval:
        r, dt, T = self.rnd, self.dt, self.T
        span = r.choice((0, 1, 2, 3, 5, 10, max(1, T // 4), max(1, T // 2), T, T + 5))
        ak = r.randint(0, span)
        bk = r.randint(ak, span)
        style = r.random()
        if style < 0.03:  # strictly between two sample offsets: holds none
            k = r.randint(0, span)
            return Interval((k + r.uniform(0.2, 0.45)) * dt, (k + r.uniform(0.55, 0.8)) * dt)
        if style < 0.06:
            return Interval(ak * dt, r.choice((1e7, 1e3 * T * dt)))
        if style < 0.3:  # off the grid, covering offsets ak..bk
            a = 0.0 if ak == 0 else (ak - r.uniform(0.05, 0.95)) * dt
            return Interval(a, (bk + r.uniform(0.05, 0.95)) * dt)
        if style < 0.45:  # a decimal near the grid point (within 1e-12 relative)
            return Interval(float(f"{ak * dt:.13g}"), float(f"{bk * dt:.13g}"))
        if style < 0.5:
            return Interval(ak * dt, ak * dt)
        return Interval(ak * dt, bk * dt)

    def formula(self, d: int) -> Formula:
        r = self.rnd
        if d <= 0 or r.random() < 0.15:
            return self.predicate()
        kind = r.choices(("not", "and", "or", "implies", "chain", "G", "F", "U", "R"),
                         weights=(1, 2, 2, 1, 1, 2, 2, 1, 1))[0]

        def sub() -> Formula:
            return self.formula(d - 1)

        if kind == "not":
            return Not(sub())
        if kind in ("and", "or"):
            kids = tuple(sub() for _ in range(r.choice((2, 2, 3, 4))))
            return And(kids) if kind == "and" else Or(kids)
        if kind == "implies":
            return Or((Not(sub()), sub()))
        if kind == "chain":
            return self.chain()
        if kind in ("G", "F"):
            return (Always if kind == "G" else Eventually)(self.interval(), sub())
        return (Until if kind == "U" else Release)(self.interval(), sub(), sub())

    def deep(self) -> Formula:
        """Nesting around the parser's limit (MAX_DEPTH = 100)."""
        r = self.rnd
        n = r.randint(94, 104)
        f: Formula = self.predicate()
        for _ in range(n):
            pick = r.random()
            if pick < 0.5:
                f = Not(f)
            elif pick < 0.8:
                f = Eventually(Interval(0.0, self.dt), f)
            else:
                f = And((f, self.predicate()))
        return f


# ------------------------------------------------------------------ spelling
IMP, OR, AND, BIN, PRE, ATOM = 0, 1, 2, 3, 4, 5


class Speller:
    """Text that parses to a given formula, spelt in as many of the language's ways as
    are safe: keyword or symbol operators, ``[a, b]`` or ``[a:b]``, number spellings,
    chained comparisons for chained predicates, ``->`` for ``Or(Not a, b)``, redundant
    parentheses, definitions (used where the formula has its own node), comments."""

    def __init__(self, rnd: random.Random, chans: list[str], *, defs: bool) -> None:
        self.rnd = rnd
        self.use_defs = defs
        self.p_def = rnd.choice((0.1, 0.25)) if defs else 0.0
        self.names: dict[Formula, str] = {}
        self.bodies: dict[str, str] = {}
        self.taken = set(chans) | KEYWORDS
        self.channels = chans

    def ws(self, required: bool = False) -> str:
        r = self.rnd.random()
        if r < 0.55:
            return " "
        if r < 0.7:
            return " " if required else ""
        if r < 0.8:
            return "  "
        if r < 0.86:
            return "\t"
        if r < 0.93:
            return "\n"
        if r < 0.97:
            return f" # {self.rnd.choice(COMMENTS)}\n"
        return "\r\n"

    def number(self, v: float) -> str:
        """A spelling of ``|v|`` that reads back exactly (the sign is the caller's)."""
        v = abs(v)
        cands = [repr(v), f"{v:.17g}", f"{v:.17e}", f"{v:.20g}"]
        if v.is_integer() and v < 1e16:
            n = int(v)
            cands += [str(n), f"{n}.", f"{n}.0", f"{n}e0", f"{n}0e-1", f"{n}E+0"]
        if 0 < v < 1:
            cands.append(repr(v)[1:] if repr(v).startswith("0.") else repr(v))
        ok = [c for c in cands if re.fullmatch(r"([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?",
                                                c) and float(c) == v]
        return self.rnd.choice(ok)

    def paren(self, text: str) -> str:
        return "(" + self.ws() + text + self.ws() + ")"

    # ------------------------------------------------------------ expressions
    def expr(self, e: Expr, need: int) -> str:
        r = self.rnd
        if isinstance(e, Var):
            text, level = e.name, 4
        elif isinstance(e, Const):
            if e.value < 0 or (e.value == 0 and math.copysign(1, e.value) < 0):
                text = "-" + self.ws() + self.number(e.value)
                if need >= 3 and r.random() < 0.5:  # "x * -3" is x * Const(-3) too
                    return self.paren(text)
                level = 3
            else:
                text, level = self.number(e.value), 4
        elif isinstance(e, Abs):
            text, level = "abs" + self.ws() + self.paren(self.expr(e.operand, 0)), 4
        elif isinstance(e, Neg):
            text, level = "-" + self.ws() + self.expr(e.operand, 3), 3
        else:
            own = 1 if e.op in "+-" else 2
            text = (self.expr(e.left, own) + self.ws() + e.op + self.ws()
                    + self.expr(e.right, own + 1))
            level = own
        if level == 4 and r.random() < 0.03:
            text, level = "+" + self.ws() + text, 3
        if level < need or r.random() < 0.04:
            return self.paren(text)
        return text

    # --------------------------------------------------------------- formulas
    def reference(self, f: Formula) -> str:
        if f not in self.names:
            n = len(self.names)
            name = self.rnd.choice((f"D{n}", f"A_{n}", f"def{n}x", f"Phi{n}"))
            self.names[f] = name
            self.bodies[name] = self.formula(f, IMP, nodef=True)
        return self.names[f]

    def formula(self, f: Formula, need: int, *, nodef: bool = False) -> str:
        if not nodef and self.use_defs and self.rnd.random() < self.p_def:
            return self.reference(f)
        text, level = self._formula(f)
        if level < need or self.rnd.random() < 0.04:
            return self.paren(text)
        return text

    def separate(self, f: Formula) -> str:
        """``f`` as its own node inside an n-ary node of its kind: a name or parentheses."""
        if self.use_defs and self.rnd.random() < 0.3:
            return self.reference(f)
        return self.paren(self.formula(f, IMP))

    def interval(self, i: Interval) -> str:
        def bound(v: float) -> str:
            return "-0" if v == 0 and self.rnd.random() < 0.05 else self.number(v)

        sep = self.rnd.choice((",", ",", ":"))
        return ("[" + self.ws() + bound(i.a) + self.ws() + sep + self.ws() + bound(i.b)
                + self.ws() + "]")

    def chain_text(self, preds: tuple[Predicate, ...]) -> str:
        parts = [self.expr(preds[0].lhs, 0)]
        for p in preds:
            parts += [self.ws(), p.op, self.ws(), self.expr(p.rhs, 0)]
        return "".join(parts)

    def _formula(self, f: Formula) -> tuple[str, int]:
        r = self.rnd
        if isinstance(f, Predicate):
            return self.chain_text((f,)), ATOM
        if isinstance(f, Not):
            op = r.choice(("!", "!", "not "))
            return op + self.ws() + self.formula(f.child, PRE), PRE
        if isinstance(f, (Always, Eventually)):
            kw = r.choice(("G", "always")) if isinstance(f, Always) else r.choice(
                ("F", "eventually"))
            return kw + self.interval(f.interval) + self.ws() + self.formula(f.child, PRE), PRE
        if isinstance(f, (Until, Release)):
            kw = r.choice(("U", "until")) if isinstance(f, Until) else r.choice(("R", "release"))
            return (self.formula(f.left, PRE) + self.ws(True) + kw + self.interval(f.interval)
                    + self.ws() + self.formula(f.right, BIN)), BIN
        if isinstance(f, And):
            kids = f.children
            if (len(kids) >= 2 and all(isinstance(k, Predicate) for k in kids)
                    and all(kids[i].rhs == kids[i + 1].lhs for i in range(len(kids) - 1))
                    and r.random() < 0.6):
                return self.chain_text(kids), ATOM  # a chained comparison
            parts, i = [], 0
            while i < len(kids):
                j = i
                while (j + 1 < len(kids) and isinstance(kids[j], Predicate)
                       and isinstance(kids[j + 1], Predicate) and kids[j].rhs == kids[j + 1].lhs):
                    j += 1
                if j > i and r.random() < 0.6:  # merges into this conjunction
                    parts.append(self.chain_text(kids[i:j + 1]))
                    i = j + 1
                    continue
                c = kids[i]
                parts.append(self.separate(c) if isinstance(c, And) else self.formula(c, AND))
                i += 1
            return self.join(parts, ("&", "&&", " and ")), AND
        assert isinstance(f, Or)
        kids = f.children
        if len(kids) == 2 and isinstance(kids[0], Not) and r.random() < 0.4:
            arrow = r.choice(("->", "->", " implies "))
            return (self.formula(kids[0].child, OR) + self.ws(True) + arrow + self.ws(True)
                    + self.formula(kids[1], IMP)), IMP
        parts = [self.separate(c) if isinstance(c, Or) else self.formula(c, OR) for c in kids]
        return self.join(parts, ("|", "||", " or ")), OR

    def join(self, parts: list[str], seps: tuple[str, ...]) -> str:
        out = parts[0]
        for p in parts[1:]:
            out += self.ws() + self.rnd.choice(seps) + self.ws() + p
        return out

    def text(self, f: Formula) -> str:
        main = self.formula(f, IMP)
        r = self.rnd
        head = f"# {r.choice(COMMENTS)}\n" if r.random() < 0.2 else ""
        defs = list(self.bodies.items())
        r.shuffle(defs)  # definitions in any order
        body = "".join(f"{n}{self.ws()}:={self.ws()}{t}{self.ws()};{self.ws()}" for n, t in defs)
        tail = r.choice(("", "", ";", " ;", "\n", " # end"))
        return head + body + main + tail


# -------------------------------------------------------------------- traces
def gen_values(rnd: random.Random, nrng: np.random.Generator, shape: tuple[int, ...]
               ) -> np.ndarray:
    kind = rnd.choice(("walk", "walk", "walk", "ints", "const", "zeros", "big", "tiny", "mixed",
                       "sparse", "alternate", "smooth"))
    T = shape[-1]
    if kind == "walk":
        v = np.round(np.cumsum(nrng.normal(0, 1, shape), axis=-1) * 0.5, 2)
    elif kind == "ints":
        v = nrng.integers(-3, 4, shape).astype(float)
    elif kind == "const":
        v = np.full(shape, rnd.choice((0.0, 1.0, -0.5, 1e12, 1e-12)))
    elif kind == "zeros":
        v = np.zeros(shape)
    elif kind == "big":
        v = nrng.normal(0, 1, shape) * 1e12
        if rnd.random() < 0.5:
            v = np.round(v, -6)
    elif kind == "tiny":
        v = nrng.normal(0, 1, shape) * 1e-12
    elif kind == "mixed":
        v = np.where(nrng.random(shape) < 0.5, nrng.normal(0, 1, shape) * 1e12,
                     nrng.normal(0, 1, shape) * 1e-12)
    elif kind == "sparse":
        v = np.where(nrng.random(shape) < 0.1, nrng.choice([-1.0, 1.0], shape), 0.0)
    elif kind == "alternate":
        v = np.where(np.arange(T) % 2 == 0, 1.0, -1.0) * rnd.choice((1.0, 1e12, 1e-12))
        v = np.broadcast_to(v, shape).copy()
    else:
        v = np.sin(np.linspace(0, rnd.uniform(0, 20), T)) * rnd.choice((1.0, 3.0))
        v = np.broadcast_to(v, shape).copy()
    flat = v.reshape(-1)
    if rnd.random() < 0.4:  # exact zeros
        flat[nrng.integers(0, flat.size, max(1, flat.size // 8))] = 0.0
    if rnd.random() < 0.3:  # ties
        idx = nrng.integers(0, flat.size, max(1, flat.size // 6))
        flat[idx] = flat[idx[0]]
    if rnd.random() < 0.05:
        flat[nrng.integers(0, flat.size)] = -0.0
    return flat.reshape(shape)


# ---------------------------------------------------------------------- cases
@dataclass
class Case:
    index: int
    formula: Formula
    text: str
    canonical: bool
    channels: dict[str, np.ndarray]
    dt: float
    t0: float
    bounds: dict[str, tuple[float, float]] | None
    params: dict[str, dict[str, Any]]
    agm_mode: str
    seed_extra: int  # drives the CSV / TOML / CLI mutations
    notes: dict[str, Any] = field(default_factory=dict)

    @property
    def T(self) -> int:
        return next(iter(self.channels.values())).shape[-1]

    @property
    def batch(self) -> tuple[int, ...]:
        return next(iter(self.channels.values())).shape[:-1]

    def trace(self) -> stlopt.Trace:
        return stlopt.Trace(self.channels, dt=self.dt, t0=self.t0, bounds=self.bounds)

    def size(self) -> int:
        try:
            n = len(stlopt.to_text(self.formula))
        except Exception:
            n = 10_000
        return n + self.T * len(self.channels) * 3 + 50 * (len(self.batch) > 0)


def make_case(seed: int, index: int) -> Case:
    rnd = random.Random(f"stlopt-fuzz:{seed}:{index}")
    nrng = np.random.default_rng([seed, index])
    chans = rnd.sample(CHANNEL_POOL, rnd.choice((1, 1, 2, 2, 3)))
    dt = rnd.choice(DTS) if rnd.random() < 0.8 else rnd.uniform(1e-3, 3.0)
    t0 = rnd.choice((0.0, 0.0, 0.0, 1.5, -3.0, 1e3, 0.1))
    T = rnd.randint(1, 10) if rnd.random() < 0.3 else rnd.randint(1, 300)
    batch = (rnd.choice((2, 3)),) if rnd.random() < 0.08 else ()
    values = {c: gen_values(rnd, nrng, (*batch, T)) for c in chans}
    is_canonical = rnd.random() > 0.05
    gen = FormulaGen(rnd, chans, dt, T, values, canonical=is_canonical)
    formula = gen.deep() if rnd.random() < 0.004 else gen.formula(rnd.choice((0, 1, 2, 2, 3, 3, 4)))
    used = sorted(channels_of(formula))
    # sometimes a channel the formula does not read; rarely one it reads is missing
    keep = {c: v for c, v in values.items() if c in used or rnd.random() < 0.3}
    if not keep or rnd.random() < 0.01:
        keep = {c: v for c, v in values.items() if c not in used[:1]} or {"w": values[chans[0]]}
    speller = Speller(rnd, chans, defs=rnd.random() < 0.4)
    try:
        text = speller.text(formula) if depth(formula) < 200 else ""
    except RecursionError:
        text = ""
    params: dict[str, dict[str, Any]] = {m: {} for m in METRICS}
    if rnd.random() < 0.3:
        params["lse"] = {"k": rnd.choice((0.1, 1.0, 10.0, 100.0, 1e3))}
    if rnd.random() < 0.3:
        names = ("k_or", "k_and") if rnd.random() < 0.8 else ("k1", "k2")
        params["smooth"] = {n: rnd.choice((0.5, 1.0, 10.0, 100.0)) for n in names
                            if rnd.random() < 0.7}
    if rnd.random() < 0.3:
        params["new"] = {"nu": rnd.choice((0.1, 0.5, 1.0, 2.0, 10.0, 100.0))}
    if rnd.random() < 0.3:
        params["time"] = {"side": rnd.choice(("right", "left"))}
    agm_mode = rnd.choice(("bounds", "bounds", "tight", "wide", "scale", "scales", "none"))
    bounds = None
    if agm_mode in ("bounds", "tight", "wide"):
        bounds = {}
        for c, v in keep.items():
            lo, hi = float(v.min()), float(v.max())
            if agm_mode == "tight":
                lo, hi = lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)
            elif agm_mode == "wide":
                lo, hi = lo - abs(lo) - 1.0, hi + abs(hi) + 1.0
            if not lo < hi:
                lo, hi = lo - 1.0, hi + 1.0
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                lo, hi = -1.0, 1.0
            bounds[c] = (lo, hi)
    elif agm_mode == "scale":
        params["agm"] = {"scale": rnd.choice((1.0, 0.3, 1e12, 1e-12, 2.5))}
    elif agm_mode == "scales":
        try:
            texts = sorted({stlopt.to_text(p) for p in predicates(formula)})
        except stlopt.Error:
            texts = []
        params["agm"] = {"scale": 1.0,
                         "scales": {t: rnd.choice((0.5, 2.0, 1e6)) for t in texts
                                    if rnd.random() < 0.5}}
    return Case(index, formula, text, is_canonical, keep, dt, t0, bounds, params, agm_mode,
                rnd.randrange(2**31))


# ============================================================ findings, tally
@dataclass
class Finding:
    row: str
    kind: str
    cls: str
    detail: str = ""
    repro: str = ""  # a call that shows it, for the report


class Recorder:
    """What one case's checks saw: runs and documented refusals per row, findings."""

    def __init__(self) -> None:
        self.runs: dict[str, int] = {}
        self.refused: dict[str, int] = {}
        self.findings: list[Finding] = []

    def run(self, row: str) -> None:
        self.runs[row] = self.runs.get(row, 0) + 1

    def refuse(self, row: str) -> None:
        self.refused[row] = self.refused.get(row, 0) + 1

    def add(self, row: str, kind: str, cls: str, detail: str = "", repro: str = "") -> None:
        self.findings.append(Finding(row, kind, cls, detail, repro))


def crash_class(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    ours = [fr for fr in tb if "/stlopt/" in fr.filename.replace("\\", "/")
            and "/bench/" not in fr.filename.replace("\\", "/")]
    fr = ours[-1] if ours else (tb[-1] if tb else None)
    where = "?"
    if fr is not None:
        path = fr.filename.replace("\\", "/")
        path = path.split("/src/", 1)[-1] if "/src/" in path else path.rsplit("/", 1)[-1]
        where = f"{path}:{fr.lineno} ({fr.name})"
    return f"{type(exc).__name__} at {where}"


def short(exc: BaseException, n: int = 160) -> str:
    text = f"{type(exc).__name__}: {exc}".replace("\n", " | ")
    return text if len(text) <= n else text[:n] + "..."


@dataclass
class Outcome:
    status: str  # ok, err (stlopt.Error), crash
    value: Any = None
    exc: BaseException | None = None
    warned: tuple[str, ...] = ()


def call(fn: Callable[[], Any]) -> Outcome:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            value = fn()
        except stlopt.Error as exc:
            return Outcome("err", exc=exc)
        except Exception as exc:
            return Outcome("crash", exc=exc)
    return Outcome("ok", value, warned=tuple(type(w.message).__name__ for w in caught))


# ================================================================ reproducers
def formula_source(case: Case) -> str:
    try:
        text = stlopt.to_text(case.formula)
        if stlopt.parse(text) == case.formula:
            return f"phi = stlopt.parse({text!r})"
    except Exception:
        pass
    return ("from stlopt.stl.ast import *  # noqa\n"
            f"phi = {case.formula!r}")


def array_source(v: np.ndarray) -> str:
    return f"np.array({[float(x) for x in v.ravel()]!r}).reshape({v.shape!r})" if v.ndim > 1 \
        else f"np.array({[float(x) for x in v]!r})"


def trace_source(case: Case, kind: str = "numpy") -> str:
    chans = ", ".join(f"{k!r}: {array_source(v)}" for k, v in case.channels.items())
    bounds = f", bounds={case.bounds!r}" if case.bounds else ""
    if kind == "torch":
        return ("chans = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True) for k, v in "
                f"{{{chans}}}.items()}}\n"
                f"tr = stlopt.Trace(chans, dt={case.dt!r}, t0={case.t0!r}{bounds})")
    return f"tr = stlopt.Trace({{{chans}}}, dt={case.dt!r}, t0={case.t0!r}{bounds})"


def params_source(params: dict[str, Any]) -> str:
    return "".join(f", {k}={v!r}" for k, v in params.items())


def repro(case: Case, calls: str, kind: str = "numpy") -> str:
    head = "import numpy as np, stlopt" + (", torch" if "torch" in kind else "")
    return "\n".join((head, formula_source(case), trace_source(case, kind), calls))


# ===================================================================== checks
def check_parse(case: Case, rec: Recorder) -> None:
    if not case.text or not case.canonical:
        return
    row = "parse (generated text)"
    rec.run(row)
    out = call(lambda: stlopt.parse(case.text))
    if out.status == "crash":
        rec.add(row, "crash", crash_class(out.exc), short(out.exc), f"stlopt.parse({case.text!r})")
    elif out.status == "err":
        if depth(case.formula) > 100:
            rec.refuse(row)
            return
        rec.add(row, "mismatch", "valid text refused", f"{case.text!r}: {short(out.exc)}",
                f"stlopt.parse({case.text!r})")
    elif depth(case.formula) > 100:
        rec.add(row, "mismatch", "nesting deeper than MAX_DEPTH accepted", case.text[:200])
    elif out.value != case.formula:
        rec.add(row, "mismatch", "parses to another formula",
                f"{case.text!r}\n  expected {case.formula!r}\n  got      {out.value!r}",
                f"stlopt.parse({case.text!r})")


def same_values(a: Any, b: Any, rtol: float = RTOL, atol: float = ATOL) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return False
    with np.errstate(all="ignore"):
        ok = (a == b) | np.isclose(a, b, rtol=rtol, atol=atol)
    return bool(np.all(ok))


def differ(a: Any, b: Any) -> str:
    """Where two arrays first differ (beyond rtol / atol), for a finding's detail."""
    a, b = np.atleast_1d(np.asarray(a, dtype=float)), np.atleast_1d(np.asarray(b, dtype=float))
    with np.errstate(all="ignore"):
        bad = ~((a == b) | np.isclose(a, b, rtol=RTOL, atol=ATOL))
    idx = np.argwhere(bad)
    if not idx.size:
        return "equal"
    i = tuple(int(j) for j in idx[0])
    return f"{int(bad.sum())} of {bad.size} differ; first at {i}: {a[i]!r} vs {b[i]!r}"


def check_printer(case: Case, rec: Recorder) -> None:
    row = "printer round trip"
    rec.run(row)
    f = case.formula
    out = call(lambda: stlopt.to_text(f))
    deep = depth(f) > 100
    if out.status == "crash":
        rec.add(row, "crash", crash_class(out.exc), short(out.exc))
        return
    if out.status == "err":
        if deep:
            rec.refuse(row)
        else:
            rec.add(row, "mismatch", "to_text refused a formula", short(out.exc), repr(f)[:300])
        return
    text = out.value
    if deep:
        rec.add(row, "mismatch", "to_text printed a formula deeper than MAX_DEPTH")
        return
    if str(f) != text:
        rec.add(row, "mismatch", "str(phi) != to_text(phi)")
    back = call(lambda: stlopt.parse(text))
    if back.status == "crash":
        rec.add(row, "crash", crash_class(back.exc), short(back.exc), f"stlopt.parse({text!r})")
        return
    if back.status == "err":
        cls = "printed text refused by parse"
        if not case.canonical:
            cls += " (non-canonical AST)"
        rec.add(row, "mismatch" if case.canonical else "info", cls,
                f"{text!r}: {short(back.exc)}", f"stlopt.parse({text!r})")
        return
    g = back.value
    if g != f:
        if case.canonical:
            rec.add(row, "mismatch", "parse(str(phi)) != phi",
                    f"{text!r}\n  phi  {f!r}\n  back {g!r}", f"stlopt.parse({text!r})")
        else:  # equal evaluation is what is left to ask
            tr = case.trace()
            a = call(lambda: stlopt.robustness(f, tr, "space", at="all"))
            b = call(lambda: stlopt.robustness(g, tr, "space", at="all"))
            if a.status == b.status == "ok" and not same_values(a.value.values, b.value.values):
                rec.add(row, "mismatch", "non-canonical AST: reparsed text evaluates differently",
                        f"{text!r}")
            else:
                rec.add(row, "info", "non-canonical AST prints as its canonical form",
                        f"{f!r} -> {text!r}")
        return
    again = call(lambda: stlopt.to_text(g))
    if again.status != "ok" or again.value != text:
        rec.add(row, "mismatch", "printing is not idempotent", f"{text!r}")


_DOCUMENTED = (
    ("avg", "is defined for eventually and always only"),
    ("avg", "does not support nested temporal operators"),
    ("agm", "which has no bounds"),
    ("agm", "cannot bound predicate"),
    # README "Semantics conventions": values beyond what the metric's arithmetic holds
    ("lse", "represents without overflow"),
    ("smooth", "represents without overflow"),
    ("new", "represents without overflow"),
)


def documented(metric: str, exc: BaseException) -> bool:
    msg = str(exc)
    return any(m == metric and s in msg for m, s in _DOCUMENTED)


def message_class(exc: BaseException) -> str:
    msg = str(exc).split("\n")[0]
    msg = re.sub(r"'[^']*'", "'...'", msg)
    msg = re.sub(r"[-+]?\d[\d.e+-]*", "N", msg)
    return f"{type(exc).__name__}: {msg[:110]}"


def extreme_constants(case: Case, metric: str) -> bool:
    """The documented NaN-gradient class: constants beyond ``HUGE`` in a predicate, or
    metric parameters beyond it (an AGM ``scale`` below ``1 / HUGE``)."""
    for p in predicates(case.formula):
        for e in (*expr_nodes(p.lhs), *expr_nodes(p.rhs)):
            if isinstance(e, Const) and abs(e.value) >= HUGE:
                return True
    for v in case.params.get(metric, {}).values():
        if isinstance(v, int | float) and v != 0 and not 1 / HUGE < abs(v) < HUGE:
            return True
    return False


def predicates_finite(case: Case, tr: stlopt.Trace) -> bool:
    for p in predicates(case.formula):
        out = call(lambda p=p: stlopt.robustness(p, tr, "space", at="all"))
        if out.status != "ok":
            return False
        if not np.all(np.isfinite(np.asarray(out.value.values))):
            return False
    return True


def at_text(at: Any) -> str:
    return "at=None" if at is None else f"at={at!r}"


def numpy_results(case: Case, tr: stlopt.Trace, rec: Recorder
                  ) -> dict[tuple[str, Any], Outcome]:
    f = case.formula
    res: dict[tuple[str, Any], Outcome] = {}
    for at in (None, "all"):
        res[("satisfied", at)] = call(lambda at=at: stlopt.satisfied(f, tr, at=at))
        for m in METRICS:
            res[(m, at)] = call(lambda m=m, at=at: stlopt.robustness(f, tr, m, at=at,
                                                                     **case.params[m]))
    return res


def check_numpy(case: Case, rec: Recorder, *, res: dict | None = None) -> dict:
    f = case.formula
    tr_out = call(case.trace)
    if tr_out.status != "ok":
        if tr_out.status == "crash":
            rec.add("trace", "crash", crash_class(tr_out.exc), short(tr_out.exc))
        return {}
    tr = tr_out.value
    res = numpy_results(case, tr, rec) if res is None else res
    empty = any(not holds_sample(g.interval, tr.dt) for g in temporal_nodes(f))
    missing = bool(channels_of(f) - set(tr.channels))
    deep = depth(f) > 100
    must_fail = empty or missing or deep
    pred_finite: bool | None = None
    for (m, at), out in res.items():
        row = "satisfied" if m == "satisfied" else f"numpy {m}"
        rec.run(row)
        params = case.params.get(m, {})
        call_text = (f"stlopt.satisfied(phi, tr, {at_text(at)})" if m == "satisfied" else
                     f"stlopt.robustness(phi, tr, {m!r}, {at_text(at)}{params_source(params)})")
        if out.status == "crash":
            rec.add(row, "crash", crash_class(out.exc), short(out.exc), repro(case, call_text))
            continue
        if must_fail:
            if out.status == "ok":
                why = ("an interval that holds no sample" if empty else
                       "a channel the trace does not have" if missing else "nesting > MAX_DEPTH")
                rec.add(row, "mismatch", f"accepted {why}", f"{case.text[:200]!r}",
                        repro(case, call_text))
            else:
                rec.refuse(row)
            continue
        if out.status == "err":
            space = res.get(("space", at))
            if m in ("satisfied", "space") or space is None or space.status != "ok" \
                    or documented(m, out.exc):
                rec.refuse(row)
                continue
            if m == "time" and "is not finite on the trace" in str(out.exc):
                # README: time robustness reads each predicate to the end of its run, past
                # the window; a division by zero there is refused where space is not
                rec.add(row, "info", "time reads past the window: " + message_class(out.exc),
                        short(out.exc), repro(case, call_text))
                continue
            if "is NaN" in str(out.exc):
                if pred_finite is None:
                    pred_finite = predicates_finite(case, tr)
                where = "finite" if pred_finite else "infinite"
                rec.add(row, "nan", f"NaN (raised as EvaluationError), {where} predicate values",
                        short(out.exc), repro(case, call_text))
            else:
                rec.add(row, "refusal", message_class(out.exc), short(out.exc),
                        repro(case, call_text))
            continue
        values = out.value.values if at == "all" else out.value
        arr = np.asarray(values)
        if m != "satisfied" and np.isnan(arr).any():
            rec.add(row, "nan", "NaN value", f"{at_text(at)}", repro(case, call_text))
        want = (*tr.batch_shape, tr.T) if at == "all" else tr.batch_shape
        if arr.shape != want:
            rec.add(row, "mismatch", f"shape {arr.shape} for {want}", at_text(at),
                    repro(case, call_text))
    if must_fail:
        return res
    check_consistency(case, tr, res, rec)
    check_signs(case, tr, res, rec)
    return res


def check_consistency(case: Case, tr: stlopt.Trace, res: dict, rec: Recorder) -> None:
    """Value at t0 == signal[0]; n_complete agrees; a random complete sample too."""
    ncs = {}
    for m in ("satisfied", *METRICS):
        sig, v0 = res[(m, "all")], res[(m, None)]
        if sig.status != "ok":
            continue
        ncs[m] = sig.value.n_complete
        row = "satisfied" if m == "satisfied" else f"numpy {m}"
        if v0.status == "ok" and not same_values(np.asarray(v0.value),
                                                 np.asarray(sig.value.values)[..., 0]):
            call_text = (f"v0 = stlopt.robustness(phi, tr, {m!r}{params_source(case.params[m])})"
                         f"\nsig = stlopt.robustness(phi, tr, {m!r}, at='all'"
                         f"{params_source(case.params[m])})\nprint(v0, sig.values[..., 0])"
                         if m != "satisfied" else
                         "print(stlopt.satisfied(phi, tr), "
                         "stlopt.satisfied(phi, tr, at='all').values[..., 0])")
            rec.add(row, "mismatch", "value at t0 != signal[0]",
                    f"{np.asarray(v0.value)!r} vs {np.asarray(sig.value.values)[..., 0]!r}",
                    repro(case, call_text))
        if (v0.status == "ok") != (sig.value.n_complete >= 1) and v0.status != "crash":
            rec.add(row, "mismatch", "t0 evaluation and n_complete disagree",
                    f"n_complete={sig.value.n_complete}, t0: {v0.status}")
    if len(set(ncs.values())) > 1:
        rec.add("numpy space", "mismatch", "metrics disagree on n_complete", repr(ncs))
    # one complete sample in the middle, one metric per case (rotating)
    m = METRICS[case.index % len(METRICS)]
    sig = res[(m, "all")]
    if sig.status == "ok" and sig.value.n_complete > 1:
        rnd = random.Random(f"mid:{case.seed_extra}")
        k = rnd.randrange(1, sig.value.n_complete)
        t = tr.t0 + k * tr.dt
        row = f"numpy {m}"
        rec.run(row)
        out = call(lambda: stlopt.robustness(case.formula, tr, m, at=t, **case.params[m]))
        call_text = (f"stlopt.robustness(phi, tr, {m!r}, at={t!r}{params_source(case.params[m])})"
                     f"  # vs signal[..., {k}]")
        if out.status == "crash":
            rec.add(row, "crash", crash_class(out.exc), short(out.exc), repro(case, call_text))
        elif out.status == "err":
            rec.add(row, "refusal", "at=t (a complete sample) refused: " + message_class(out.exc),
                    short(out.exc), repro(case, call_text))
        elif not same_values(np.asarray(out.value), np.asarray(sig.value.values)[..., k]):
            rec.add(row, "mismatch", "value at t != signal at t (complete sample)",
                    f"k={k}: {np.asarray(out.value)!r} vs {np.asarray(sig.value.values)[..., k]!r}",
                    repro(case, call_text))


def check_signs(case: Case, tr: stlopt.Trace, res: dict, rec: Recorder) -> None:
    for at in (None, "all"):
        sat = res[("satisfied", at)]
        if sat.status != "ok":
            continue
        s = np.asarray(sat.value.values if at == "all" else sat.value, dtype=bool)
        for m in METRICS:
            out = res[(m, at)]
            if out.status != "ok":
                continue
            v = np.asarray(out.value.values if at == "all" else out.value, dtype=float)
            row = f"sign {m}"
            rec.run(row)
            call_text = (f"print(stlopt.robustness(phi, tr, {m!r}, {at_text(at)}"
                         f"{params_source(case.params[m])}), stlopt.satisfied(phi, tr, "
                         f"{at_text(at)}))")
            for direction, bad in (("positive on a violation", (v > 0) & ~s),
                                   ("negative on a satisfaction", (v < 0) & s)):
                if not bad.any():
                    continue
                i = tuple(int(j) for j in np.argwhere(bad)[0]) if bad.ndim else ()
                if at == "all":
                    place = "complete" if i[-1] < out.value.n_complete else "clipped"
                    detail = f"sample {i}: value {v[i]!r}, satisfied {bool(s[i])}"
                else:
                    place = "t0"
                    detail = f"value {v[i]!r}, satisfied {bool(s[i])}"
                # README: smooth is conservative, "never positive on a violating trace"
                sound = m in SOUND or (m == "smooth" and direction.startswith("positive"))
                rec.add(row, "sign" if sound else "sign-info", f"{direction} ({place})", detail,
                        repro(case, call_text))


def check_torch(case: Case, rec: Recorder, res: dict) -> None:
    if torch is None or not res:
        return
    f = case.formula
    if any(not holds_sample(g.interval, case.dt) for g in temporal_nodes(f)) \
            or channels_of(f) - set(case.channels) or depth(f) > 100:
        return
    for m in METRICS:
        row = f"torch {m}"
        grad = m in DIFFERENTIABLE
        rec.run(row)
        leaves = {k: torch.tensor(v, dtype=torch.float64, requires_grad=grad)
                  for k, v in case.channels.items()}
        tt = call(lambda leaves=leaves: stlopt.Trace(leaves, dt=case.dt, t0=case.t0,
                                                     bounds=case.bounds))
        if tt.status != "ok":
            if tt.status == "crash":
                rec.add(row, "crash", crash_class(tt.exc), short(tt.exc))
            continue
        tr = tt.value
        params = case.params[m]
        ctx = contextlib.nullcontext() if grad else torch.no_grad()
        with ctx:
            v0 = call(lambda tr=tr, m=m, p=params: stlopt.robustness(f, tr, m, **p))
            sig = call(lambda tr=tr, m=m, p=params: stlopt.robustness(f, tr, m, at="all", **p))
        call_text = (f"v0 = stlopt.robustness(phi, tr, {m!r}{params_source(params)})\n"
                     f"sig = stlopt.robustness(phi, tr, {m!r}, at='all'{params_source(params)})")
        for at, out in ((None, v0), ("all", sig)):
            ref = res.get((m, at))
            if out.status == "crash":
                rec.add(row, "crash", crash_class(out.exc), short(out.exc),
                        repro(case, call_text, "torch"))
                continue
            if ref is None or ref.status == "crash":
                continue
            if out.status != ref.status:
                if out.status == "err":
                    rec.add(row, "refusal", "torch refuses what NumPy evaluates: "
                            + message_class(out.exc), short(out.exc),
                            repro(case, call_text, "torch"))
                else:
                    rec.add(row, "mismatch", "torch evaluates what NumPy refuses",
                            f"{at_text(at)}; NumPy: {short(ref.exc)}",
                            repro(case, call_text, "torch"))
                continue
            if out.status != "ok":
                rec.refuse(row)
                continue
            tv = out.value.values if at == "all" else out.value
            tv = tv.detach().numpy() if hasattr(tv, "detach") else np.asarray(tv)
            nv = np.asarray(ref.value.values if at == "all" else ref.value)
            if np.isnan(tv).any():
                rec.add(row, "nan", "NaN value (torch)", at_text(at), repro(case, call_text,
                                                                            "torch"))
            elif not same_values(tv, nv):
                rec.add(row, "mismatch", f"torch != NumPy ({at_text(at)})", differ(tv, nv),
                        repro(case, call_text, "torch"))
        if not grad:
            continue
        terms = []
        if v0.status == "ok":
            terms.append(v0.value[torch.isfinite(v0.value)].sum())
        if sig.status == "ok":
            vals = sig.value.values
            terms.append(vals[torch.isfinite(vals)].sum())
        if not terms:
            continue
        loss = sum(terms)
        if not getattr(loss, "requires_grad", False):
            continue
        back = call(lambda loss=loss: loss.backward())
        if back.status != "ok":
            rec.add(row, "crash" if back.status == "crash" else "refusal",
                    crash_class(back.exc) if back.status == "crash" else message_class(back.exc),
                    short(back.exc), repro(case, call_text + "\n(v0 + sig.values[sig.values."
                                           "isfinite()].sum()).backward()", "torch"))
            continue
        nan_in = [k for k, t in leaves.items() if t.grad is not None
                  and bool(torch.isnan(t.grad).any())]
        if nan_in:
            which = []
            for at, out in ((None, v0), ("all", sig)):
                if out.status != "ok":
                    continue
                lv = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True)
                      for k, v in case.channels.items()}
                tr2 = stlopt.Trace(lv, dt=case.dt, t0=case.t0, bounds=case.bounds)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    o = stlopt.robustness(f, tr2, m, at=at, **params)
                    vals = o.values if at == "all" else o
                    vals[torch.isfinite(vals)].sum().backward()
                if any(t.grad is not None and bool(torch.isnan(t.grad).any())
                       for t in lv.values()):
                    which.append("t0" if at is None else "signal")
            kind = "nangrad-info" if extreme_constants(case, m) else "nangrad"
            rec.add(row, kind, f"NaN gradient ({'+'.join(which) or 'sum only'})",
                    f"channels {nan_in}",
                    repro(case, call_text + "\n(v0 + sig.values[sig.values.isfinite()].sum())"
                          ".backward()  # then look at chans[...].grad", "torch"))


def check_torch_low_precision(case: Case, rec: Recorder) -> None:
    """float32 / float16 torch traces (kept in their dtype by `Trace`): no gradient, no
    comparison (the rounding differs), only exceptions other than `stlopt.Error`."""
    if torch is None or depth(case.formula) > 100:
        return
    rnd = random.Random(f"f32:{case.seed_extra}")
    dtype = torch.float16 if rnd.random() < 0.15 else torch.float32
    name = str(dtype).removeprefix("torch.")
    row = "torch float32/16"
    for m in dict.fromkeys(("space", METRICS[case.index % len(METRICS)])):
        rec.run(row)
        tt = call(lambda: stlopt.Trace({k: torch.tensor(v, dtype=dtype)
                                        for k, v in case.channels.items()},
                                       dt=case.dt, t0=case.t0, bounds=case.bounds))
        if tt.status != "ok":
            if tt.status == "crash":
                rec.add(row, "crash", f"{crash_class(tt.exc)} ({name})", short(tt.exc))
            continue
        for at in (None, "all"):
            out = call(lambda m=m, at=at, tr=tt.value: stlopt.robustness(
                case.formula, tr, m, at=at, **case.params[m]))
            if out.status == "crash":
                text = (f"chans = {{k: torch.tensor(v, dtype=torch.{name}) for k, v in "
                        f"tr.channels.items()}}\ntr32 = stlopt.Trace(chans, dt=tr.dt, t0=tr.t0, "
                        f"bounds=tr.bounds)\nstlopt.robustness(phi, tr32, {m!r}, {at_text(at)}"
                        f"{params_source(case.params[m])})")
                rec.add(row, "crash", f"{crash_class(out.exc)} ({name})", short(out.exc),
                        repro(case, text, "numpy+torch"))
            elif out.status == "err":
                rec.refuse(row)


# ------------------------------------------------------------------------ CSV
TIME_NAMES = ("t", "time", "T", "Time", "TIME")
JUNK = ("abc", "", " ", "nan", "NaN", "inf", "-inf", "1e999", "0x10", "1,5", "--1", "1 2",
        "None", "1e-400", " 3 ", "1_0", "\u0661", "+1", "1e", ".", "-", "\x00", "1.5.2",
        "\u00a01")


def csv_text(header: list[str], rows: list[list[str]], newline: str = "\n") -> str:
    def cell(c: str) -> str:
        return '"' + c.replace('"', '""') + '"' if any(ch in c for ch in ',"\n\r') else c

    return newline.join(",".join(cell(c) for c in r) for r in [header, *rows]) + newline


def clean_csv(case: Case, tname: str) -> tuple[list[str], list[list[str]]]:
    names = list(case.channels)
    header = [tname, *names]
    T = case.T
    rows = [[repr(case.t0 + k * case.dt), *(repr(float(case.channels[c][k])) for c in names)]
            for k in range(T)]
    return header, rows


def read_csv_bytes(data: bytes, path: Path, **kw: Any) -> Outcome:
    path.write_bytes(data)
    return call(lambda: stlopt.Trace.from_csv(path, **kw))


def compare_trace(case: Case, tr: stlopt.Trace) -> str | None:
    if list(tr.channels) != list(case.channels):
        return f"channels {list(tr.channels)} for {list(case.channels)}"
    for k, v in case.channels.items():
        if not np.array_equal(np.asarray(tr.channels[k]), v):
            return f"values of {k!r} differ"
    if abs(tr.dt - case.dt) > 1e-6 * case.dt:
        return f"dt {tr.dt!r} for {case.dt!r}"
    if abs(tr.t0 - case.t0) > 1e-9 * max(1.0, abs(case.t0)):
        return f"t0 {tr.t0!r} for {case.t0!r}"
    return None


def csv_mutation(case: Case, rnd: random.Random, header: list[str], rows: list[list[str]]
                 ) -> tuple[str, str, bytes, dict[str, Any]]:
    """(name, expectation: fail / match / either, file bytes, from_csv keywords)."""
    h, rs = list(header), [list(r) for r in rows]
    kw: dict[str, Any] = {}
    names = ["dup name", "empty name", "bom", "no time column", "junk cell", "crlf", "spaces",
             "blank lines", "quoted", "ragged row", "non-uniform stamps", "decreasing stamps",
             "t and time", "header only", "empty file", "nul byte", "bad utf-8", "reordered",
             "unicode name", "semicolons", "truncated", "time_column=", "resample", "control char",
             "only time column", "cr only"]
    name = rnd.choice(names)
    newline = "\n"
    expect = "fail"
    if name == "dup name" and len(h) >= 2:
        i = rnd.randrange(1, len(h))
        h[i] = h[rnd.randrange(len(h))] if rnd.random() < 0.5 else h[0]
        if len(set(h)) == len(h):
            h[i] = h[0]
    elif name == "empty name":
        i = rnd.randrange(len(h))
        h[i] = rnd.choice(("", " ", "\t"))
        if rnd.random() < 0.3:  # a quoted empty name
            text = csv_text(h, rs).split("\n", 1)
            cells = text[0].split(",")
            cells[i] = '""'
            return name, "fail", (",".join(cells) + "\n" + text[1]).encode(), kw
    elif name == "bom":
        expect = "match"
        return name, expect, b"\xef\xbb\xbf" + csv_text(h, rs).encode(), kw
    elif name == "no time column":
        h[0] = rnd.choice(("tt", "times", "", "t0", "x_t"))
        if h[0] == "" or h[0] in h[1:]:
            h[0] = "tt"
    elif name == "junk cell" and rs:
        i, j = rnd.randrange(len(rs)), rnd.randrange(len(h))
        rs[i][j] = rnd.choice(JUNK)
        expect = "either"
    elif name == "crlf":
        newline, expect = "\r\n", "match"
    elif name == "spaces":
        h = [f" {c}  " for c in h]
        rs = [[f"  {c} " for c in r] for r in rs]
        expect = "match"
    elif name == "blank lines":
        text = csv_text(h, rs)
        lines = text.split("\n")
        for _ in range(rnd.randint(1, 3)):
            lines.insert(rnd.randint(1, len(lines)), rnd.choice(("", " ", ",,", " , ")))
        return name, "match", "\n".join(lines).encode(), kw
    elif name == "quoted":
        text = "\n".join(",".join(f'"{c}"' for c in r) for r in [h, *rs]) + "\n"
        return name, "match", text.encode(), kw
    elif name == "ragged row" and rs:
        i = rnd.randrange(len(rs))
        if rnd.random() < 0.5 and len(rs[i]) > 1:
            rs[i] = rs[i][:-1]
        else:
            rs[i] = [*rs[i], "1.0"]
    elif name == "non-uniform stamps" and len(rs) >= 3:
        i = rnd.randrange(1, len(rs) - 1)
        rs[i][0] = repr(float(rs[i][0]) + 0.3 * case.dt)
    elif name == "decreasing stamps" and len(rs) >= 2:
        i = rnd.randrange(1, len(rs))
        rs[i][0] = rs[i - 1][0]
    elif name == "t and time":
        h = [*h, "time" if h[0].lower() == "t" else "t"]
        rs = [[*r, r[0]] for r in rs]
    elif name == "header only":
        rs = []
    elif name == "empty file":
        return name, "fail", rnd.choice((b"", b"\n", b"  \n\n", b"\xef\xbb\xbf")), kw
    elif name == "nul byte":
        text = csv_text(h, rs)
        i = rnd.randrange(len(text))
        return name, "either", (text[:i] + "\x00" + text[i:]).encode(), kw
    elif name == "bad utf-8":
        text = csv_text(h, rs).encode()
        i = rnd.randrange(len(text))
        return name, "fail", text[:i] + rnd.choice((b"\xff", b"\xe9", b"\xc3")) + text[i:], kw
    elif name == "reordered" and len(h) >= 2:
        order = list(range(len(h)))
        rnd.shuffle(order)
        h = [h[j] for j in order]
        rs = [[r[j] for j in order] for r in rs]
        expect = "either"  # channel order follows the file
    elif name == "unicode name" and len(h) >= 2:
        h[1] = rnd.choice(("\u00e9", "x\u00b2", "\u03b8", "a b", "1x"))
        expect = "either"
    elif name == "semicolons":
        text = "\n".join(";".join(r) for r in [h, *rs]) + "\n"
        return name, "fail", text.encode(), kw
    elif name == "truncated":
        text = csv_text(h, rs)
        return name, "either", text[:rnd.randrange(len(text) + 1)].encode(), kw
    elif name == "time_column=":
        kw["time_column"] = rnd.choice([*h, "nosuch"])
        expect = "either"
    elif name == "resample":
        kw["resample"] = rnd.choice((case.dt, case.dt / 2, 0.0, -1.0, float("nan"), 1e-9, 1e9))
        expect = "either"
    elif name == "control char":
        h[rnd.randrange(len(h))] += rnd.choice(("\x01", "\x1b", "\x7f"))
    elif name == "only time column":
        h, rs = h[:1], [r[:1] for r in rs]
    elif name == "cr only":
        newline, expect = "\r", "either"
    else:
        expect = "either"
    return name, expect, csv_text(h, rs, newline).encode(), kw


def check_csv(case: Case, rec: Recorder, workdir: Path) -> None:
    if case.batch:
        return
    rnd = random.Random(f"csv:{case.seed_extra}")
    tname = rnd.choice(TIME_NAMES)
    if tname.lower() == "t" and any(c.lower() in ("t", "time") for c in case.channels):
        tname = "t"
    header, rows = clean_csv(case, tname)
    path = workdir / "case.csv"
    row = "csv clean"
    rec.run(row)
    out = read_csv_bytes(csv_text(header, rows).encode(), path)
    if out.status == "crash":
        rec.add(row, "crash", crash_class(out.exc), short(out.exc))
    elif out.status == "err":
        if case.T == 1:
            rec.refuse(row)
        else:
            rec.add(row, "mismatch", "clean CSV refused: " + message_class(out.exc),
                    short(out.exc), csv_text(header, rows)[:400])
    else:
        problem = compare_trace(case, out.value)
        if problem:
            rec.add(row, "mismatch", "clean CSV reads back different", problem,
                    csv_text(header, rows)[:400])
    row = "csv mutated"
    rec.run(row)
    name, expect, data, kw = csv_mutation(case, rnd, header, rows)
    out = read_csv_bytes(data, path, **kw)
    shown = f"from_csv(path{params_source(kw)}) on {data[:300]!r}"
    if out.status == "crash":
        rec.add(row, "crash", crash_class(out.exc), f"[{name}] {short(out.exc)}", shown)
    elif out.status == "err":
        if expect == "match" and case.T >= 2:
            rec.add(row, "mismatch", f"[{name}] refused a valid file: {message_class(out.exc)}",
                    short(out.exc), shown)
        else:
            rec.refuse(row)
    else:
        tr = out.value
        if expect == "fail":
            rec.add(row, "mismatch", f"[{name}] accepted a bad file", "", shown)
        elif expect == "match":
            problem = compare_trace(case, tr)
            if problem:
                rec.add(row, "mismatch", f"[{name}] reads back different", problem, shown)
        if not all(np.all(np.isfinite(np.asarray(v))) for v in tr.channels.values()):
            rec.add(row, "nan", f"[{name}] non-finite values accepted", "", shown)


# ----------------------------------------------------------------------- TOML
def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_dump(data: dict[str, Any]) -> str:
    lines: list[str] = []

    def table(prefix: str, d: dict[str, Any]) -> None:
        plain = {k: v for k, v in d.items() if not isinstance(v, dict)
                 and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        for k, v in plain.items():
            lines.append(f"{toml_key(k)} = {toml_value(v)}")
        for k, v in d.items():
            if k in plain:
                continue
            name = f"{prefix}.{toml_key(k)}" if prefix else toml_key(k)
            if isinstance(v, dict):
                lines.append(f"\n[{name}]")
                table(name, v)
            else:
                for item in v:
                    lines.append(f"\n[[{name}]]")
                    table(name, item)

    table("", data)
    return "\n".join(lines) + "\n"


ODD_VALUES: tuple[Any, ...] = (0, 1, -1, 1.5, -0.5, 0.0, float("nan"), float("inf"),
                               float("-inf"), 10**30, -(10**20), 1e308, 5e-324, "", "abc", "x > 0",
                               True, False, [], [1], [0.5, 0.0], [0.5, 0.0, 1.0], ["a", 1], {},
                               {"a": 1}, [{"name": "d1"}])


def mutate(rnd: random.Random, data: Any, case: Case) -> Any:
    """One random change somewhere in a nested TOML document (lists and tables)."""
    if not isinstance(data, (dict, list)) or not data:
        return copy.deepcopy(rnd.choice(ODD_VALUES))
    keys = list(data) if isinstance(data, dict) else list(range(len(data)))
    k = rnd.choice(keys)
    action = rnd.random()
    if action < 0.15:
        if isinstance(data, dict):
            del data[k]
        else:
            data.pop(k)
        return data
    if action < 0.2 and isinstance(data, dict):
        key = rnd.choice(("nmae", "extra", "spec ", "Lower", "metric"))
        data[key] = copy.deepcopy(rnd.choice(ODD_VALUES))
        return data
    if action < 0.55 and isinstance(data[k], (dict, list)) and data[k]:
        data[k] = mutate(rnd, data[k], case)
        return data
    v = data[k]
    if isinstance(v, (int, float)) and not isinstance(v, bool) and rnd.random() < 0.6:
        data[k] = rnd.choice((-v, v * 1e6, v + 100, 0, -1e-9, float("nan"), float("inf"), v / 3,
                              int(v) if math.isfinite(v) else 0, 10**19))
    elif isinstance(v, str) and rnd.random() < 0.6:
        data[k] = rnd.choice((case.text or "x > 0", v[: len(v) // 2], "", v + " &", "G[0, 1e400] x",
                              "F[0, 1] z > 0", "x > 0", "planar ", "panda", "\x00", v.upper()))
    else:
        data[k] = copy.deepcopy(rnd.choice(ODD_VALUES))
    return data


METRIC_TABLES: tuple[dict[str, Any], ...] = (
    {"lse": {"k": -1}}, {"lse": {"k": "a"}}, {"lse": {"k": 20}}, {"smooth": {"k1": 2, "k_or": 3}},
    {"smooth": {"k2": 5.0}}, {"new": {"nu": float("nan")}}, {"new": {"nu": True}},
    {"agm": {"scales": {"x > 0.6": 0.3}}}, {"agm": {"scale": 0}}, {"time": {"side": "up"}},
    {"avg": {"k": 1}}, {"nosuch": {}}, {"space": []}, {"agm": {"scales": [1]}},
    {"smooth": {"k_or": 1e308, "k_and": 5e-324}},
)


def check_toml(case: Case, rec: Recorder, base: str) -> Any:
    row = "toml task reader"
    rec.run(row)
    rnd = random.Random(f"toml:{case.seed_extra}")
    if rnd.random() < 0.25:  # text-level damage
        lines = base.split("\n")
        op = rnd.random()
        if op < 0.4:
            del lines[rnd.randrange(len(lines))]
            text = "\n".join(lines)
        elif op < 0.7:
            text = base[:rnd.randrange(len(base))]
        else:
            i = rnd.randrange(len(lines))
            lines.insert(i, lines[rnd.randrange(len(lines))])
            text = "\n".join(lines)
        what = "text damage"
    else:
        data = tomllib.loads(base)
        for _ in range(rnd.randint(1, 3)):
            data = mutate(rnd, data, case)
            if not isinstance(data, dict):
                data = {"task": data}
        if rnd.random() < 0.2:
            data["metrics"] = rnd.choice(METRIC_TABLES)
        if rnd.random() < 0.1 and isinstance(data.get("task"), dict):
            data["task"]["spec"] = case.text or "x > 0"
        what = "mutated"
        try:
            text = toml_dump(data)
        except TypeError:
            return None
    out = call(lambda: task_from_toml(text, source="fuzz.toml"))
    if out.status == "crash":
        rec.add(row, "crash", crash_class(out.exc), f"[{what}] {short(out.exc)}", text[:1500])
        return text
    if out.status == "err":
        rec.refuse(row)
        return text
    task = out.value
    problems = []
    if not np.all(task.lower < task.upper):
        problems.append("lower >= upper")
    if not np.all((task.lower <= task.nominal) & (task.nominal <= task.upper)):
        problems.append("nominal outside its bounds")
    if not all(np.isfinite(a).all() for a in (task.lower, task.upper, task.nominal)):
        problems.append("non-finite parameter bounds")
    for ch, (lo, hi) in task.channel_bounds.items():
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            problems.append(f"channel bounds {ch}={lo, hi}")
    if problems:
        rec.add(row, "mismatch", "accepted: " + ", ".join(problems), "", text[:1500])
    if task.environment == "planar":
        row = "toml -> planar env"
        rec.run(row)
        env = call(lambda: task.make_env())
        if env.status == "crash":
            rec.add(row, "crash", crash_class(env.exc), short(env.exc), text[:1500])
        elif env.status == "err":
            rec.refuse(row)
    return text


# ------------------------------------------------------------------------ CLI
def run_cli(argv: list[str]) -> tuple[str, int | None, str, str, BaseException | None]:
    out, err = io.StringIO(), io.StringIO()
    exc = None
    rc = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rc = stlopt.cli.main(argv)
        except BaseException as e:  # SystemExit included: main must return
            if isinstance(e, KeyboardInterrupt):
                raise
            exc = e
    return " ".join(argv), rc, out.getvalue(), err.getvalue(), exc


BAD_EVAL_ARGS: tuple[tuple[str, ...], ...] = (
    ("--metric", "nosuch"), ("--metric", ""), ("--at", "nan"), ("--at", "-1"), ("--at", "abc"),
    ("--at", "inf"), ("--at", "1e300"), ("--at", "0.0001"), ("--param", "k=-1"), ("--param", "k"),
    ("--param", "nu=abc"), ("--param", "=3"), ("--metric", "lse", "--param", "k=nan"),
    ("--metric", "smooth", "--param", "k1=2", "--param", "k_or=2"), ("--bounds", "x=1"),
    ("--bounds", "x=1:0"), ("--bounds", "q=0:1"), ("--bounds", "x=nan:1"), ("--resample", "0"),
    ("--resample", "-1"), ("--resample", "nan"), ("--resample", "1e-9"),
    ("--time-column", "nosuch"),
    ("--out", "/nonexistent/dir/x.csv", "--at", "all"), ("--out", "x.csv"), ("--metric", "avg"),
    ("--metric", "agm"), ("--metric", "all", "--param", "zzz=1"), ("--nosuch",), ("--at",),
)


def check_cli(case: Case, rec: Recorder, workdir: Path, toml_text: str | None) -> None:
    if case.batch or case.T < 2:
        return
    rnd = random.Random(f"cli:{case.seed_extra}")
    spec = workdir / "case.stl"
    text = case.text
    if not text:
        try:
            text = stlopt.to_text(case.formula)
        except stlopt.Error:
            return
    spec.write_text(text)
    header, rows = clean_csv(case, "t")
    data = workdir / "case.csv"
    data.write_text(csv_text(header, rows))
    spec_arg = str(spec) if rnd.random() < 0.7 or "\n" in text else text
    bounds: list[str] = []
    if case.bounds and rnd.random() < 0.7:
        for c, (lo, hi) in case.bounds.items():
            bounds += ["--bounds", f"{c}={lo!r}:{hi!r}"]
    base = ["eval", spec_arg, str(data)]
    variants = [[*base, "--metric", "all", "--json", *bounds]]
    pick = rnd.random()
    if pick < 0.3:
        variants.append([*base, "--metric", rnd.choice(METRICS), "--at", "all", "--json",
                         *bounds])
    elif pick < 0.45:
        variants.append([*base, "--metric", "all", "--at", "all", "--out",
                         str(workdir / "sig.csv"), *bounds])
    elif pick < 0.6:
        k = rnd.randrange(case.T)
        variants.append([*base, "--metric", "all", "--at", repr(case.t0 + k * case.dt), *bounds])
    elif pick < 0.7:
        variants.append([*base, "--metric", "all", *bounds])
    else:
        variants.append([*base, *rnd.choice(BAD_EVAL_ARGS), rnd.choice(("--json", "-v", "x"))
                         if rnd.random() < 0.3 else "--json"])
    if toml_text is not None and rnd.random() < 0.3:
        task_path = workdir / "case.toml"
        task_path.write_text(toml_text)
        cost: float | None = 0.0
        try:  # simulate only what runs fast (a mutated duration could ask for 1e7 steps)
            t = task_from_toml(toml_text)
            s = ENVIRONMENTS[t.environment].resolve_settings(t.env_settings.get(t.environment,
                                                                                {}))
            cost = s["duration"] * s.get("sim_rate", 1e9) if t.environment == "planar" else None
        except stlopt.Error:
            pass  # refused: simulate must refuse it too
        if cost is not None and cost <= 2e4:
            variants.append(["simulate", str(task_path), "--nominal", "--json"])
    for argv in variants:
        row = "cli"
        rec.run(row)
        shown, rc, out, err, exc = run_cli(argv)
        if exc is not None:
            rec.add(row, "crash", f"{crash_class(exc)} escaped main", short(exc),
                    f"stlopt {shown}\n# spec file: {text!r}")
            continue
        if rc not in (0, 1, 2):
            rec.add(row, "mismatch", f"exit code {rc}", err[-300:], f"stlopt {shown}")
            continue
        if rc != 0:
            rec.refuse(row)
            if "Traceback" in err:
                rec.add(row, "mismatch", "a traceback on stderr", err[-300:], f"stlopt {shown}")
        if "--json" in argv:
            try:
                doc = json.loads(out)
            except ValueError:
                rec.add(row, "mismatch", "--json output is not JSON", out[:300], f"stlopt {shown}")
                continue
            if rc == 0 and argv[0] == "eval" and "--at" not in argv and argv.count("all") == 1:
                compare_cli(case, rec, doc, data, shown, bounds)


def compare_cli(case: Case, rec: Recorder, doc: dict, data: Path, shown: str,
                bounds: list[str]) -> None:
    b = {}
    for i in range(1, len(bounds), 2):
        c, _, rng = bounds[i].partition("=")
        lo, _, hi = rng.partition(":")
        b[c] = (float(lo), float(hi))
    try:
        tr = stlopt.Trace.from_csv(data, bounds=b)
        phi = stlopt.parse(case.text) if case.text else case.formula
    except stlopt.Error:
        return
    for m, entry in doc.get("metrics", {}).items():
        got = entry.get("robustness")
        out = call(lambda m=m: stlopt.robustness(phi, tr, m))
        if got is None:
            if out.status == "ok":
                rec.add("cli", "mismatch", f"{m}: n/a in the CLI but the API scores it",
                        entry.get("n/a", ""), f"stlopt {shown}")
            continue
        if out.status != "ok":
            rec.add("cli", "mismatch", f"{m}: the CLI scores what the API refuses",
                    short(out.exc) if out.exc else "", f"stlopt {shown}")
            continue
        want = float(out.value)
        if isinstance(got, str):
            got = float(got)
        if not same_values(got, want):
            rec.add("cli", "mismatch", f"{m}: CLI value != API value", f"{got!r} vs {want!r}",
                    f"stlopt {shown}")
    sat = call(lambda: stlopt.satisfied(phi, tr))
    if sat.status == "ok" and bool(sat.value) != doc.get("satisfied"):
        rec.add("cli", "mismatch", "satisfied differs from the API", "", f"stlopt {shown}")


GLOBAL_CLI: tuple[tuple[str, ...], ...] = (
    (), ("nosuch",), ("eval",), ("eval", "x > 0"), ("--json",), ("eval", "--json"),
    ("eval", "nofile.stl", "nofile.csv"), ("eval", "x > 0", "nofile.csv", "--json"),
    ("eval", "x >", "nofile.csv"), ("eval", ".", "."), ("summary", "nosuch.db"),
    ("summary", "nosuch.db", "--json"), ("report", "nosuch.db", "-o", "/nonexistent/r"),
    ("properties", "--samples", "-1"), ("properties", "--samples", "x"),
    ("properties", "--metric", "nosuch", "--samples", "1"), ("simulate", "nosuch.toml"),
    ("simulate", "nosuch.toml", "--nominal", "--params", "d1=1"),
    ("optimize", "nosuch.toml"), ("optimize", str(PAPER_TOML), "--budget", "0"),
    ("optimize", str(PAPER_TOML), "--budget", "-3", "--json"),
    ("optimize", str(PAPER_TOML), "--optimizer", "nosuch"),
    ("optimize", str(PAPER_TOML), "--metric", "nosuch"), ("study", "nosuch.toml"),
    ("study", str(PAPER_TOML), "--workers", "0"), ("simulate", str(PAPER_TOML), "--params", "zz=1"),
    ("simulate", str(PAPER_TOML), "--params", "d1=100"), ("demo", "--nosuch"),
)


def check_cli_global(rec: Recorder) -> None:
    """Bad command lines that end before any work, once per run."""
    for argv in GLOBAL_CLI:
        rec.run("cli")
        shown, rc, out, err, exc = run_cli(list(argv))
        if exc is not None:
            rec.add("cli", "crash", f"{crash_class(exc)} escaped main", short(exc),
                    f"stlopt {shown}")
        elif rc not in (0, 1, 2):
            rec.add("cli", "mismatch", f"exit code {rc}", err[-300:], f"stlopt {shown}")
        elif rc == 0:
            rec.add("cli", "mismatch", "a bad command line exits 0", out[-200:], f"stlopt {shown}")
        else:
            rec.refuse("cli")
        if exc is None and "--json" in argv:
            try:
                json.loads(out)
            except ValueError:
                rec.add("cli", "mismatch", "--json output is not JSON", out[:300],
                        f"stlopt {shown}")


# ================================================================== one case
HUGE = 1e100


def huge_constants(f: Formula) -> bool:
    return any(isinstance(n, Const) and abs(n.value) > HUGE for p in predicates(f)
               for side in (p.lhs, p.rhs) for n in expr_nodes(side))


def tag(case: Case, rec: Recorder, start: int = 0) -> None:
    """Mark the evaluation findings of formulas with constants beyond 1e100 (values near
    the float range: overflow is a different question from the metric's definition)."""
    huge, div = huge_constants(case.formula), has_division(case.formula)
    for g in rec.findings[start:]:
        if huge and g.row.startswith(("numpy ", "torch ", "sign ", "satisfied")) \
                and g.row != "torch float32/16":
            g.cls += f" [|constant| > {HUGE:g}]"
        if div and g.kind == "nangrad":
            g.cls += " [division in a predicate]"


def has_division(f: Formula) -> bool:
    return any(isinstance(n, BinOp) and n.op == "/" for p in predicates(f)
               for side in (p.lhs, p.rhs) for n in expr_nodes(side))


def run_case(case: Case, rec: Recorder, workdir: Path, base_toml: str, *,
             cli: bool, use_torch: bool) -> None:
    check_parse(case, rec)
    check_printer(case, rec)
    res = check_numpy(case, rec)
    if use_torch:
        check_torch(case, rec, res)
        check_torch_low_precision(case, rec)
    tag(case, rec)
    check_csv(case, rec, workdir)
    toml_text = check_toml(case, rec, base_toml)
    if cli:
        check_cli(case, rec, workdir, toml_text)


ROW_CHECKS: dict[str, Callable[[Case, Recorder], Any]] = {}


def row_check(row: str) -> Callable[[Case, Recorder], Any] | None:
    """The check to re-run while shrinking a finding of ``row`` (None: not shrinkable)."""
    if row.startswith(("numpy ", "sign ", "satisfied")):
        return check_numpy
    if row == "torch float32/16":
        return check_torch_low_precision
    if row.startswith("torch "):
        def t(case: Case, rec: Recorder) -> None:
            res = check_numpy(case, Recorder())
            check_torch(case, rec, res)
        return t
    if row == "printer round trip":
        return check_printer
    return None


# ================================================================== shrinking
def formula_shrinks(f: Formula) -> Iterator[Formula]:
    """Smaller formulas: a sub-formula in its place, an n-ary node with a child less,
    simpler intervals and predicates."""
    for c in sub_formulas(f):
        yield c
    if isinstance(f, (And, Or)) and len(f.children) > 2:
        for i in range(len(f.children)):
            yield type(f)(f.children[:i] + f.children[i + 1:])
    if isinstance(f, (Always, Eventually, Until, Release)):
        i = f.interval
        for j in (Interval(0.0, 0.0), Interval(i.a, i.a), Interval(0.0, i.b),
                  Interval(i.b, i.b)):
            if j != i:
                yield replace(f, interval=j)
    if isinstance(f, Predicate):
        for side in ("lhs", "rhs"):
            e = getattr(f, side)
            for s in expr_shrinks(e):
                yield replace(f, **{side: s})
        for op in (">", ">="):
            if op != f.op:
                yield replace(f, op=op)
    # recurse: shrink one child in place
    if isinstance(f, (Not, Always, Eventually)):
        for c in formula_shrinks(f.child):
            yield replace(f, child=c)
    elif isinstance(f, (And, Or)):
        for i, ch in enumerate(f.children):
            for c in formula_shrinks(ch):
                yield type(f)((*f.children[:i], c, *f.children[i + 1:]))
    elif isinstance(f, (Until, Release)):
        for c in formula_shrinks(f.left):
            yield replace(f, left=c)
        for c in formula_shrinks(f.right):
            yield replace(f, right=c)


def expr_shrinks(e: Expr) -> Iterator[Expr]:
    if isinstance(e, Const):
        if e.value not in (0.0, 1.0):
            yield Const(0.0)
            yield Const(1.0)
        return
    if isinstance(e, Var):
        return
    if isinstance(e, (Neg, Abs)):
        yield e.operand
        for s in expr_shrinks(e.operand):
            yield type(e)(s)
        return
    yield e.left
    yield e.right
    for s in expr_shrinks(e.left):
        yield replace(e, left=s)
    for s in expr_shrinks(e.right):
        yield replace(e, right=s)


def trace_shrinks(case: Case) -> Iterator[dict[str, np.ndarray]]:
    ch = case.channels
    T = case.T
    if case.batch:
        yield {k: v[(0,) * len(case.batch)] for k, v in ch.items()}
    used = channels_of(case.formula)
    extra = [k for k in ch if k not in used]
    if extra and len(ch) > 1:
        yield {k: v for k, v in ch.items() if k in used} or ch
    for n in sorted({T // 2, T - T // 4, T - 1, T - 2}, reverse=False):
        if 1 <= n < T:
            yield {k: v[..., :n] for k, v in ch.items()}
            yield {k: v[..., T - n:] for k, v in ch.items()}
    for k, v in ch.items():
        r = np.round(v, 1)
        if not np.array_equal(r, v):
            yield {**ch, k: r}
        z = np.where(np.abs(v) < 1e-3, 0.0, np.round(v))
        if not np.array_equal(z, v):
            yield {**ch, k: z}


def shrink(case: Case, finding: Finding, budget: float = 6.0) -> Case:
    check = row_check(finding.row)
    if check is None:
        return case
    deadline = time.perf_counter() + budget

    def still(c: Case) -> bool:
        rec = Recorder()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                check(c, rec)
            tag(c, rec)
        except Exception:
            return False
        return any(g.row == finding.row and g.kind == finding.kind and g.cls == finding.cls
                   for g in rec.findings)

    best = case
    improved = True
    while improved and time.perf_counter() < deadline:
        improved = False
        cands: list[Case] = [replace(best, formula=g, text="") for g in formula_shrinks(
            best.formula)]
        cands += [replace(best, channels=ch, bounds=_bounds_for(best, ch))
                  for ch in trace_shrinks(best)]
        for c in cands:
            if time.perf_counter() > deadline:
                break
            if c.size() < best.size() and still(c):
                best = c
                improved = True
                break
    if best is not case:
        best = replace(best, text=_text_or_empty(best.formula))
    return best


def _bounds_for(case: Case, ch: dict[str, np.ndarray]) -> dict[str, tuple[float, float]] | None:
    if case.bounds is None:
        return None
    return {k: v for k, v in case.bounds.items() if k in ch}


def _text_or_empty(f: Formula) -> str:
    try:
        return stlopt.to_text(f)
    except Exception:
        return ""


def minimal_repro(case: Case, finding: Finding) -> tuple[Case | None, str]:
    """The shrunk case and its reproducer, in the form the finding's check gave it
    (None and the finding's own reproducer if ``case`` does not show the finding)."""
    check = row_check(finding.row)
    if check is None:
        return None, finding.repro
    small = shrink(case, finding)
    rec = Recorder()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check(small, rec)
    tag(small, rec)
    for g in rec.findings:
        if g.row == finding.row and g.kind == finding.kind and g.cls == finding.cls:
            return small, g.repro or finding.repro
    return None, finding.repro


# ============================================================== tally, merge
@dataclass
class Tally:
    runs: dict[str, int] = field(default_factory=dict)
    refused: dict[str, int] = field(default_factory=dict)
    counts: dict[tuple[str, str], int] = field(default_factory=dict)  # (row, kind)
    classes: dict[tuple[str, str, str], int] = field(default_factory=dict)
    examples: dict[tuple[str, str, str], list[tuple[int, str, str]]] = field(
        default_factory=dict)  # (case index, detail, repro)
    cases: int = 0
    attempted: int = 0
    seconds: float = 0.0

    def absorb(self, rec: Recorder, index: int, k: int) -> None:
        for row, n in rec.runs.items():
            self.runs[row] = self.runs.get(row, 0) + n
        for row, n in rec.refused.items():
            self.refused[row] = self.refused.get(row, 0) + n
        seen: set[tuple[str, str, str]] = set()
        for g in rec.findings:
            key = (g.row, g.kind, g.cls)
            self.counts[(g.row, g.kind)] = self.counts.get((g.row, g.kind), 0) + 1
            self.classes[key] = self.classes.get(key, 0) + 1
            ex = self.examples.setdefault(key, [])
            if key not in seen and len(ex) < k:
                ex.append((index, g.detail, g.repro))
            seen.add(key)

    def merge(self, other: Tally, k: int) -> None:
        for name in ("runs", "refused", "counts", "classes"):
            mine, theirs = getattr(self, name), getattr(other, name)
            for key, n in theirs.items():
                mine[key] = mine.get(key, 0) + n
        for key, ex in other.examples.items():
            mine = self.examples.setdefault(key, [])
            mine.extend(ex)
            mine.sort(key=lambda e: e[0])
            del mine[k:]
        self.cases += other.cases
        self.attempted += other.attempted
        self.seconds += other.seconds


_WORKER: dict[str, Any] = {}


def _init_worker(seed: int, k: int, cli_every: int, use_torch: bool,
                 mem_gb: float = 3.0) -> None:
    if mem_gb > 0:  # an input that asks for gigabytes is a MemoryError, not the OOM killer
        import resource

        limit = int(mem_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    if torch is not None:
        torch.set_num_threads(1)
    _WORKER.update(seed=seed, k=k, cli_every=cli_every, use_torch=use_torch,
                   dir=Path(tempfile.mkdtemp(prefix="stlopt-fuzz-")),
                   toml=PAPER_TOML.read_text())


def _run_chunk(indices: list[int]) -> Tally:
    w = _WORKER
    tally = Tally()
    start = time.perf_counter()
    for i in indices:
        rec = Recorder()
        tally.attempted += 1
        try:
            case = make_case(w["seed"], i)
        except Exception as exc:  # the generator's own fault: reported, not hidden
            rec.add("generator", "crash", crash_class(exc), short(exc))
            tally.absorb(rec, i, w["k"])
            continue
        cli = w["cli_every"] > 0 and i % w["cli_every"] == 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                run_case(case, rec, w["dir"], w["toml"], cli=cli, use_torch=w["use_torch"])
            except Exception as exc:
                rec.add("fuzz harness", "crash", crash_class(exc),
                        short(exc) + " | " + traceback.format_exc(limit=-3).replace("\n", " | "))
        tally.absorb(rec, i, w["k"])
        tally.cases += 1
    tally.seconds = time.perf_counter() - start
    return tally


# ===================================================================== report
def table(headers: list[str], rows: list[list[Any]]) -> str:
    widths = [max(len(str(h)), *(len(str(r[j])) for r in rows)) for j, h in enumerate(headers)]
    line = "| " + " | ".join(str(h).ljust(w) for h, w in zip(headers, widths, strict=True)) + " |"
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = ["| " + " | ".join(str(c).rjust(w) if j else str(c).ljust(w)
                              for j, (c, w) in enumerate(zip(r, widths, strict=True))) + " |"
            for r in rows]
    return "\n".join([line, sep, *body])


SHRINK_TOTAL = 180.0  # seconds of shrinking per report, at most (then examples as found)

ROW_ORDER = ("generator", "fuzz harness", "trace", "parse (generated text)", "printer round trip",
             "satisfied", *(f"numpy {m}" for m in METRICS), *(f"sign {m}" for m in METRICS),
             *(f"torch {m}" for m in METRICS), "torch float32/16", "csv clean", "csv mutated",
             "toml task reader", "toml -> planar env", "cli")


def report(tally: Tally, *, seed: int, wall: float, k: int, shrink_examples: bool,
           started: float) -> str:
    rows_seen = set(tally.runs) | {r for r, _ in tally.counts}
    rows = [r for r in ROW_ORDER if r in rows_seen] + sorted(rows_seen - set(ROW_ORDER))
    head = ["check", "runs", "crashes", "NaN values", "NaN grads", "sign disagr.",
            "mismatches", "undocumented refusals", "stlopt.Error (expected)", "info"]
    body = []
    for r in rows:
        info = sum(tally.counts.get((r, kind), 0) for kind in INFO_KINDS)
        body.append([r, tally.runs.get(r, 0), *(tally.counts.get((r, kind), 0) for kind in KINDS),
                     tally.refused.get(r, 0), info])
    total = sum(tally.counts.get((r, kind), 0) for r in rows for kind in KINDS)
    out = [f"stlopt fuzz: {tally.cases} cases, seed {seed}, {wall:.1f} s wall "
           f"({tally.seconds:.1f} s in the checks, {wall / max(tally.cases, 1) * 1e3:.1f} ms "
           f"per case)", "", table(head, body), "",
           f"failures (every column but the last two): {total}"]
    if tally.classes:
        out += ["", "## classes (row | kind | class: count), first examples, minimal reproducer"]
    shrunk: dict[tuple[int, str, str], Case] = {}
    keys = sorted(tally.classes, key=lambda key: (key[1] in INFO_KINDS, ROW_ORDER.index(key[0])
                                                  if key[0] in ROW_ORDER else 99, key))
    for key in keys:
        row, kind, cls = key
        out.append(f"\n### {row} | {kind} | {cls}: {tally.classes[key]}")
        examples = tally.examples.get(key, [])
        if kind in INFO_KINDS:
            examples = examples[:1]
        for index, detail, _ in examples:
            out.append(f"- case {index}: {detail}")
        if examples and kind not in INFO_KINDS:
            index, detail, rep = examples[0]
            how = ""
            if shrink_examples and index >= 0 and row_check(row) is not None \
                    and time.perf_counter() - started - wall < SHRINK_TOTAL:
                start = shrunk.get((index, kind, cls)) or make_case(seed, index)
                finding = Finding(row, kind, cls, detail, rep)
                try:
                    small, rep = minimal_repro(start, finding)
                    if small is None and start.index >= 0:  # the cached start did not show it
                        small, rep = minimal_repro(make_case(seed, index), finding)
                    if small is not None:
                        shrunk[(index, kind, cls)] = small
                        how = ", shrunk"
                except Exception as exc:  # shrinking is best effort
                    rep += f"\n# (shrinking failed: {short(exc)})"
            if rep:
                out.append(f"  reproducer (case {index}{how}):\n"
                           + "\n".join("    " + line for line in rep.split("\n")))
    out.append(f"\ntotal wall time {time.perf_counter() - started:.1f} s (report included)")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--formulas", type=int, default=100_000, help="cases (default 100000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--report-examples", type=int, default=3, metavar="K",
                    help="examples shown per class (default 3)")
    ap.add_argument("--cli-every", type=int, default=10, metavar="N",
                    help="run the CLI checks on every N-th case (0: never; default 10)")
    ap.add_argument("--start", type=int, default=0, help="first case index")
    ap.add_argument("--only", type=int, default=None, metavar="INDEX",
                    help="run one case and show every finding")
    ap.add_argument("--no-torch", action="store_true")
    ap.add_argument("--no-shrink", action="store_true", help="report examples as found")
    ap.add_argument("--chunk", type=int, default=25, help="cases per work unit")
    ap.add_argument("--mem-limit", type=float, default=3.0, metavar="GB",
                    help="address-space limit per process (0: none; default 3)")
    args = ap.parse_args(argv)
    use_torch = torch is not None and not args.no_torch
    started = time.perf_counter()
    if args.only is not None:
        _init_worker(args.seed, 1000, 1, use_torch, args.mem_limit)
        case = make_case(args.seed, args.only)
        print(f"text: {case.text!r}\nformula: {case.formula!r}\nT={case.T} dt={case.dt!r} "
              f"t0={case.t0!r} batch={case.batch} agm={case.agm_mode} bounds={case.bounds}\n"
              f"params={case.params}")
        rec = Recorder()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run_case(case, rec, _WORKER["dir"], _WORKER["toml"], cli=True, use_torch=use_torch)
        for g in rec.findings:
            print(f"\n[{g.row} | {g.kind} | {g.cls}] {g.detail}\n{g.repro}")
        print(f"\nruns: {rec.runs}\nrefused: {rec.refused}")
        return 0
    from tqdm import tqdm

    indices = list(range(args.start, args.start + args.formulas))
    chunks = [indices[i:i + args.chunk] for i in range(0, len(indices), args.chunk)]
    total = Tally()
    k = args.report_examples
    bar = tqdm(total=len(indices), unit="case", file=sys.stderr, smoothing=0.05)
    if args.jobs <= 1:
        _init_worker(args.seed, k, args.cli_every, use_torch, args.mem_limit)
        results: Any = map(_run_chunk, chunks)
    else:
        ctx = multiprocessing.get_context("spawn")
        pool = ctx.Pool(args.jobs, initializer=_init_worker,
                        initargs=(args.seed, k, args.cli_every, use_torch, args.mem_limit))
        results = pool.imap_unordered(_run_chunk, chunks)
    for part in results:
        total.merge(part, k)
        bar.update(part.attempted)
        failures = sum(n for (_, kind), n in total.counts.items() if kind in KINDS)
        bar.set_postfix(failures=failures, refresh=False)
    bar.close()
    if args.jobs > 1:
        pool.close()
        pool.join()
    if args.cli_every > 0:  # the fixed bad command lines, once
        rec = Recorder()
        check_cli_global(rec)
        total.absorb(rec, -1, k)
    wall = time.perf_counter() - started
    print(report(total, seed=args.seed, wall=wall, k=k, shrink_examples=not args.no_shrink,
                 started=started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
