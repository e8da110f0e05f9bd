"""Boxes and time windows read off a specification, for drawing.

A region is a conjunction of comparisons of channels with constants (``0.6 < x < 0.7
& 0.15 < y < 0.25``) under a temporal operator: ``F[a, b] box`` is a region to reach
during ``[a, b]`` (kind "eventually"), and so is ``F[a, b] G[0, c] box``, reached and
held (kind "always"); ``G[a, b] box`` outside any ``F`` is a constraint to stay inside
(kind "stay", an arena, not a target), ``G[a, b] !box`` (also written ``!F[a, b] box``)
a region to avoid, and ``!B U[a, b] A`` reaches A during ``[a, b]`` and avoids B until
then (``B U A`` stays in B until then). Boxes joined by ``&`` / ``|`` under one temporal
operator are read one by one (``F[0, 25] (G1 | G2)``: two targets, either will do;
``G[0, 25] (!O1 & !O2)``: two regions to avoid). A round region, ``(x - a) * (x - a) +
(y - b) * (y - b) < r * r`` however its square is written, is a disc (``Region.disc``;
``box`` is its bounding box). Windows of nested operators are absolute (``G[0, 20] F[0, 5]
box`` matters during ``[0, 25]``). A region takes the name of the definition it was
written as (``GOAL := ...; F[5, 9] GOAL`` is region GOAL), else a letter in reading
order. Anything else in the formula is simply not drawn.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SpecError
from ..stl.ast import (
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
    Formula,
    Neg,
    Not,
    Or,
    Predicate,
    Until,
    Var,
    children,
)
from ..stl.transforms import channels as formula_channels
from ..stl.transforms import predicates

__all__ = ["Region", "regions", "definitions", "plane"]


@dataclass(frozen=True)
class Region:
    label: str
    box: dict[str, tuple[float, float]]  # channel -> (lo, hi); +-inf where unbounded
    window: tuple[float, float]  # seconds, from the start of the trace
    kind: str  # "eventually", "always" (to reach; "always": and hold), "stay" or "avoid"
    disc: tuple[str, str, float, float, float] | None = None  # (cx, cy, a, b, r): round

    @property
    def avoid(self) -> bool:
        return self.kind == "avoid"

    @property
    def reach(self) -> bool:
        """A target (``F box``, ``F G box``), not a region to stay in or to avoid."""
        return self.kind in ("eventually", "always")

    @property
    def stay(self) -> bool:
        """A constraint to stay inside (``G box`` under no ``F``): an arena."""
        return self.kind == "stay"

    def bounds(self, channel: str) -> tuple[float, float] | None:
        """The region's finite (lo, hi) on ``channel``, None where it does not bound it
        on both sides."""
        lo_hi = self.box.get(channel)
        if lo_hi is None or not all(math.isfinite(v) for v in lo_hi):
            return None
        return lo_hi

    @property
    def drawn_channels(self) -> tuple[str, ...]:
        """The channels the region bounds on both sides: a box figures can draw needs
        two of them."""
        return tuple(c for c in self.box if self.bounds(c) is not None)

    def outside(self, samples: Any) -> np.ndarray:
        """Each sample's distance outside the region (0 inside), in the channels' units:
        ``samples[channel]`` is an array of the channel's values."""
        if self.disc is not None:
            cx, cy, a, b, r = self.disc
            x, y = np.asarray(samples[cx], dtype=float), np.asarray(samples[cy], dtype=float)
            return np.maximum(0.0, np.hypot(x - a, y - b) - r)
        d2 = 0.0
        for ch, (lo, hi) in self.box.items():
            v = np.asarray(samples[ch], dtype=float)
            d2 = d2 + np.maximum(0.0, np.maximum(lo - v, v - hi)) ** 2
        return np.sqrt(d2)

    def describe(self) -> str:
        """``GOAL [5, 9] s`` (``avoid O [0, 20] s`` for a region to avoid)."""
        text = f"{self.label} [{self.window[0]:g}, {self.window[1]:g}] s"
        return f"avoid {text}" if self.avoid else f"stay in {text}" if self.stay else text


_Shape = tuple[dict[str, tuple[float, float]], tuple[str, str, float, float, float] | None]


def _shape(f: Formula) -> _Shape | None:
    """A box (a conjunction of channel-constant comparisons) or a disc, else None."""
    disc = _disc(f)
    if disc is not None:
        cx, cy, a, b, r = disc
        return {cx: (a - r, a + r), cy: (b - r, b + r)}, disc
    box = _box(f)
    return None if box is None else (box, None)


def _value(e: Any, at: dict[str, float]) -> float:
    if isinstance(e, Const):
        return float(e.value)
    if isinstance(e, Var):
        return at[e.name]
    if isinstance(e, Neg):
        return -_value(e.operand, at)
    if isinstance(e, Abs):
        return abs(_value(e.operand, at))
    if isinstance(e, BinOp):
        a, b = _value(e.left, at), _value(e.right, at)
        return a + b if e.op == "+" else a - b if e.op == "-" else a * b if e.op == "*" \
            else a / b
    raise TypeError(type(e).__name__)


def _disc(f: Formula) -> tuple[str, str, float, float, float] | None:
    """``q(x, y) < c`` with q = (x - a)^2 + (y - b)^2 however written (read off q's
    values at a few points, then checked at others), c > 0: the disc of radius sqrt(c)."""
    if not isinstance(f, Predicate) or f.op not in ("<", "<=", ">", ">="):
        return None
    if isinstance(f.rhs, Const) and f.op in ("<", "<="):
        q, c = f.lhs, float(f.rhs.value)
    elif isinstance(f.lhs, Const) and f.op in (">", ">="):
        q, c = f.rhs, float(f.lhs.value)
    else:
        return None
    names = sorted(formula_channels(Predicate(q, "<", Const(0.0))))
    if len(names) != 2 or c <= 0:
        return None
    cx, cy = names
    try:
        q0 = _value(q, {cx: 0.0, cy: 0.0})
        a = (1.0 - (_value(q, {cx: 1.0, cy: 0.0}) - q0)) / 2
        b = (1.0 - (_value(q, {cx: 0.0, cy: 1.0}) - q0)) / 2
        for x, y in ((0.3, -1.7), (2.9, 4.1), (-5.3, 0.7), (a + 11.0, b - 13.0)):
            want = (x - a) ** 2 + (y - b) ** 2
            got = _value(q, {cx: x, cy: y})
            if not (math.isfinite(got) and abs(got - want) <= 1e-9 * max(1.0, want)):
                return None
    except (TypeError, ZeroDivisionError, OverflowError):
        return None
    return cx, cy, a, b, math.sqrt(c)


def _box(f: Formula) -> dict[str, tuple[float, float]] | None:
    preds = f.children if isinstance(f, And) else (f,)
    box: dict[str, list[float]] = {}
    for p in preds:
        if not isinstance(p, Predicate):
            return None
        if isinstance(p.lhs, Var) and isinstance(p.rhs, Const):
            ch, c, upper = p.lhs.name, p.rhs.value, p.op in ("<", "<=")
        elif isinstance(p.lhs, Const) and isinstance(p.rhs, Var):
            ch, c, upper = p.rhs.name, p.lhs.value, p.op in (">", ">=")
        else:
            return None
        lo_hi = box.setdefault(ch, [-math.inf, math.inf])
        if upper:
            lo_hi[1] = min(lo_hi[1], c)
        else:
            lo_hi[0] = max(lo_hi[0], c)
    return {k: (v[0], v[1]) for k, v in box.items()}


def _operands(f: Formula, negated: bool = False) -> list[tuple[Formula, bool]]:
    """The operands of ``f``'s boolean structure (through ``&``, ``|`` and ``!``) that
    are a box or a disc or no boolean connective at all, each with whether it is
    negated: under one temporal operator, each is read (or walked) on its own."""
    while isinstance(f, Not):
        f, negated = f.child, not negated
    if _shape(f) is not None or not isinstance(f, (And, Or)):
        return [(f, negated)]
    return [o for c in f.children for o in _operands(c, negated)]


def _strip_not(f: Formula) -> tuple[Formula, bool]:
    negated = False
    while isinstance(f, Not):
        f, negated = f.child, not negated
    return f, negated


_COMMENT = re.compile(r"#[^\n]*")
_DEFINITION = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*:=")


def definitions(spec: str) -> dict[str, Formula]:
    """The named definitions of specification text (``NAME := ...;``), each parsed to
    the formula it stands for; ``{}`` for text that does not parse."""
    from ..stl import parse

    parts = _COMMENT.sub("", spec).split(";")
    defs = [p for p in parts if _DEFINITION.match(p)]
    if not defs:
        return {}
    head = ";".join(defs) + ";"
    out: dict[str, Formula] = {}
    for part in defs:
        name = _DEFINITION.match(part).group(1)  # type: ignore[union-attr]
        try:
            out[name] = parse(f"{head} {name}")
        except (SpecError, RecursionError):
            return {}
    return out


def regions(f: Formula, spec: str | None = None) -> list[Region]:
    """Every drawable region in reading order. ``spec``, the specification's text,
    names regions after their definitions; the others are lettered A, B, C, ..."""
    named = definitions(spec) if spec else {}
    found: list[tuple[str | None, _Shape, tuple[float, float], str]] = []

    def name_of(*nodes: Formula) -> str | None:
        return next((n for node in nodes for n, d in named.items() if d == node), None)

    def add(nodes: tuple[Formula, ...], box: _Shape, window: tuple[float, float],
            kind: str) -> None:
        found.append((name_of(*nodes), box, window, kind))

    # ``reached``: under an F (or U's right side), where a G over a box holds a target
    # once reached; elsewhere it is a constraint to stay inside
    def walk(g: Formula, negated: bool, offset: tuple[float, float],
             reached: bool = False) -> None:
        if isinstance(g, Not):
            walk(g.child, not negated, offset, reached)
            return
        if isinstance(g, (Eventually, Always)):
            window = (offset[0] + g.interval.a, offset[1] + g.interval.b)
            eventually = isinstance(g, Eventually) != negated  # !F = G!, !G = F!
            for inner, inner_negated in _operands(g.child, negated):  # absolute negation
                box = _shape(inner)
                if box is None:
                    walk(inner, inner_negated, window, reached or eventually)
                elif not inner_negated:
                    add((inner, g), box, window,
                        "eventually" if eventually else "always" if reached else "stay")
                elif not eventually:  # G !box: avoid it throughout the window
                    add((inner, g), box, window, "avoid")
            return
        if isinstance(g, Until) and not negated:
            window = (offset[0] + g.interval.a, offset[1] + g.interval.b)
            left, left_negated = _strip_not(g.left)
            right, right_negated = _strip_not(g.right)
            lbox, rbox = _shape(left), _shape(right)
            if lbox:  # !B U A: B avoided until A; B U A: B kept until A
                add((left,), lbox, (offset[0], window[1]), "avoid" if left_negated else "stay")
            else:
                walk(g.left, negated, (offset[0], window[1]), reached)
            if rbox and not right_negated:
                add((right,), rbox, window, "eventually")
            elif not rbox:
                walk(g.right, negated, window, True)
            return
        for c in children(g):
            walk(c, negated, offset, reached)

    walk(f, False, (0.0, 0.0))
    taken = {n for n, *_ in found if n is not None}
    letters = (chr(ord("A") + i) for i in range(26))
    out = []
    for i, (name, (box, disc), window, kind) in enumerate(found):
        if name is None:
            name = next((c for c in letters if c not in taken), f"R{i + 1}")
        out.append(Region(name, box, window, kind, disc))
    return out


def plane(f: Formula, regs: Sequence[Region] | None = None) -> tuple[str, str] | None:
    """The two channels a figure draws paths in: the pair the most regions bound on
    both sides (the first seen on a tie), else the first two channels the
    specification reads; None when it reads fewer than two."""
    regs = regions(f) if regs is None else regs
    counts: dict[tuple[str, str], int] = {}
    for reg in regs:
        chans = reg.drawn_channels
        for i, a in enumerate(chans):
            for b in chans[i + 1:]:
                counts[(a, b)] = counts.get((a, b), 0) + 1
    if counts:
        return max(counts, key=lambda pair: counts[pair])  # max keeps the first of equals
    seen: list[str] = []
    for p in predicates(f):
        seen += [c for c in sorted(formula_channels(p)) if c not in seen]
    return (seen[0], seen[1]) if len(seen) >= 2 else None
