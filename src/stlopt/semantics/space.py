"""Space robustness and the Boolean semantics.

Space: Donzé & Maler 2010; Fainekos & Pappas 2009. AND = min, OR = max, negation
= -. Claims (seed paper Table I): sound and scale-invariant; not weakly smooth, not
convergent under gradient ascent, not shadow-lifting.

Boolean satisfaction reuses the same recursion on +1 / -1 predicate values: min/max
of signs is exactly conjunction/disjunction, and an empty window's identity
(+inf for always, -inf for eventually) is exactly true/false. Only the predicate
differs, and there strictness matters: ``x > 0`` is false at ``x = 0``, ``x >= 0`` true.
"""

from __future__ import annotations

from typing import Any

from .base import MinMaxSemantics, PredicateContext

__all__ = ["Space", "Boolean"]


class Space(MinMaxSemantics):
    name = "space"


class Boolean(MinMaxSemantics):
    name = "boolean"

    def predicate(self, xp: Any, value: Any, ctx: PredicateContext) -> Any:
        holds = value > 0 if ctx.predicate.op in (">", "<") else value >= 0
        return xp.where(holds, 1.0, -1.0)
