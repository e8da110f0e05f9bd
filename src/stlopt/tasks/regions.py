"""Boxes and time windows read off a specification, for drawing.

A region is an ``F[a, b]`` (or ``G[a, b]``) whose operand is a conjunction of
comparisons of a channel with a constant (``0.6 < x < 0.7 & 0.15 < y < 0.25``):
that is what the paper's figures draw as a patch with its time window. Anything
else in the formula is simply not drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..stl.ast import Always, And, Const, Eventually, Formula, Predicate, Var
from ..stl.transforms import children

__all__ = ["Region", "regions"]


@dataclass(frozen=True)
class Region:
    label: str
    box: dict[str, tuple[float, float]]  # channel -> (lo, hi)
    window: tuple[float, float]  # seconds
    kind: str  # "eventually" or "always"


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


def regions(f: Formula) -> list[Region]:
    """Every drawable region, labelled A, B, C, ... in reading order."""
    found: list[Region] = []

    def walk(g: Formula) -> None:
        if isinstance(g, (Eventually, Always)):
            box = _box(g.child)
            if box:
                label = chr(ord("A") + len(found)) if len(found) < 26 else f"R{len(found)}"
                kind = "eventually" if isinstance(g, Eventually) else "always"
                found.append(Region(label, box, (g.interval.a, g.interval.b), kind))
                return
        for c in children(g):
            walk(c)

    walk(f)
    return found
