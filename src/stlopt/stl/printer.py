"""`Formula` to text that parses back to the same formula.

Parentheses are printed exactly where the grammar's precedence needs them, plus
around a nested ``And`` inside an ``And`` (and ``Or`` in ``Or``): the parser keeps
such explicit grouping as its own node, so printing it must keep it too.
"""

from __future__ import annotations

import math

from ..errors import SpecError
from .ast import (
    MAX_DEPTH,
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
from .transforms import depth

__all__ = ["to_text", "number"]

# formula precedence: or 1 < and 2 < until/release 3 < prefix 4 < predicate 5
_OR, _AND, _BIN, _PREFIX, _ATOM = 1, 2, 3, 4, 5


def number(value: float) -> str:
    """Shortest text that reads back as exactly ``value``."""
    value = float(value)
    if not math.isfinite(value):
        raise SpecError(f"cannot print the non-finite number {value} in a specification")
    if value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    return repr(value)


def to_text(node: Formula | Expr) -> str:
    """The text of ``node`` (a `SpecError` if it nests deeper than `MAX_DEPTH`, which
    `parse` would refuse and this recursive printer could not print safely)."""
    try:
        d = depth(node)
    except TypeError as exc:
        raise SpecError(f"cannot print {exc}") from None
    if d > MAX_DEPTH:
        raise SpecError(f"cannot print a formula nested {d} levels deep (deeper than "
                        f"{MAX_DEPTH} levels, which parse refuses)")
    if isinstance(node, (Var, Const, BinOp, Neg, Abs)):
        return _expr(node, 0)
    return _formula(node, 0)


def _interval(i: Interval) -> str:
    return f"[{number(i.a)}, {number(i.b)}]"


def _level(f: Formula) -> int:
    if isinstance(f, Or):
        return _OR
    if isinstance(f, And):
        return _AND
    if isinstance(f, (Until, Release, Since, Trigger)):
        return _BIN
    if isinstance(f, (Not, Always, Eventually, Once, Historically, Prev)):
        return _PREFIX
    return _ATOM


def _formula(f: Formula, need: int) -> str:
    if isinstance(f, Predicate):
        text = f"{_expr(f.lhs, 0)} {f.op} {_expr(f.rhs, 0)}"
    elif isinstance(f, (And, Or)):
        sep = " & " if isinstance(f, And) else " | "
        own = _level(f)
        # a same-kind child is explicit grouping: force parentheses with own + 1
        text = sep.join(
            _formula(c, own + 1 if type(c) is type(f) else own) for c in f.children
        )
    elif isinstance(f, Not):
        text = "!" + _formula(f.child, _PREFIX)
    elif isinstance(f, Always):
        text = f"G{_interval(f.interval)} " + _formula(f.child, _PREFIX)
    elif isinstance(f, Eventually):
        text = f"F{_interval(f.interval)} " + _formula(f.child, _PREFIX)
    elif isinstance(f, (Once, Historically)):
        op = "O" if isinstance(f, Once) else "H"
        text = f"{op}{_interval(f.interval)} " + _formula(f.child, _PREFIX)
    elif isinstance(f, Prev):
        text = ("prev " if f.weak else "sprev ") + _formula(f.child, _PREFIX)
    elif isinstance(f, (Until, Release, Since, Trigger)):
        op = _BINARY_SYMBOL[type(f)]
        # right-associative: the left operand must be prefix-level, the right may chain
        text = (f"{_formula(f.left, _PREFIX)} {op}{_interval(f.interval)} "
                f"{_formula(f.right, _BIN)}")
    else:
        raise TypeError(f"not a formula node: {f!r}")
    return f"({text})" if _level(f) < need else text


_BINARY_SYMBOL = {Until: "U", Release: "R", Since: "S", Trigger: "trigger"}


# expression precedence: + - 1 < * / 2 < unary 3 < atom 4
def _expr(e: Expr, need: int) -> str:
    if isinstance(e, Var):
        return e.name
    if isinstance(e, Const):
        text = number(e.value)
        return f"({text})" if e.value < 0 and need >= 3 else text
    if isinstance(e, Abs):
        return f"abs({_expr(e.operand, 0)})"
    if isinstance(e, Neg):
        text = "-" + _expr(e.operand, 3)
        return f"({text})" if need > 3 else text
    if isinstance(e, BinOp):
        own = 1 if e.op in "+-" else 2
        text = f"{_expr(e.left, own)} {e.op} {_expr(e.right, own + 1)}"
        return f"({text})" if own < need else text
    raise TypeError(f"not an expression node: {e!r}")
