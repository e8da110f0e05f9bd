"""The Boolean semantics: whether a trace satisfies a formula (`stlopt.satisfied`).

It reuses the space recursion on +1 / -1 predicate values: min/max of signs is
exactly conjunction/disjunction, and an empty window's identity (+inf for always,
-inf for eventually) is exactly true/false. Only the predicate differs, and there
strictness matters: ``x > 0`` is false at ``x = 0``, ``x >= 0`` true. Runs judge
success by this, never by a metric's sign.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .base import MinMaxSemantics, PredicateContext

if TYPE_CHECKING:
    from .backend import Array, Namespace

__all__ = ["Boolean"]


class Boolean(MinMaxSemantics):
    name = "boolean"

    def predicate(self, xp: Namespace, value: Array, ctx: PredicateContext) -> Array:
        holds = value > 0 if ctx.predicate.op in (">", "<") else value >= 0
        return xp.where(holds, 1.0, -1.0)
