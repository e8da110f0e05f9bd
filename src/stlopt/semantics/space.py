"""Space robustness (Donzé & Maler 2010; Fainekos & Pappas 2009).

AND = min, OR = max, negation = -. Claims (seed paper Table I): sound and
scale-invariant; not weakly smooth, not convergent under gradient ascent, not
shadow-lifting.
"""

from __future__ import annotations

from .base import MinMaxSemantics

__all__ = ["Space"]


class Space(MinMaxSemantics):
    name = "space"
