"""The STL specification language: AST, parser, printer and transforms."""

from .ast import (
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
from .parser import parse
from .printer import to_text
from .transforms import channels, flatten, horizon, nnf, predicates

__all__ = [
    "Abs", "And", "Always", "BinOp", "Const", "Eventually", "Expr", "Formula", "Interval",
    "Neg", "Not", "Or", "Predicate", "Release", "Until", "Var",
    "parse", "to_text", "channels", "flatten", "horizon", "nnf", "predicates",
]
