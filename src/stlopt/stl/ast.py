"""The STL abstract syntax tree: frozen, hashable dataclasses.

Nodes know nothing about metrics; the evaluator is the only code that walks them
for semantics. Derived syntax (``->``, chained comparisons, named definitions) is
rewritten into this small core by the parser, so every consumer handles only these
node types. ``And`` / ``Or`` are n-ary on purpose: AGM, NEW and the Boltzmann mean
are not associative, so ``a & b & c`` must stay one node with three children.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

__all__ = [
    "Expr",
    "Var",
    "Const",
    "BinOp",
    "Neg",
    "Abs",
    "Formula",
    "Predicate",
    "Not",
    "And",
    "Or",
    "Interval",
    "Always",
    "Eventually",
    "Until",
    "Release",
    "Once",
    "Historically",
    "Since",
    "Trigger",
    "Prev",
    "FORMULA_TYPES",
    "FUTURE",
    "PAST",
    "COMPARISONS",
    "ARITH_OPS",
    "MAX_DEPTH",
    "children",
    "with_children",
    "map_children",
    "fold",
]

COMPARISONS = (">", ">=", "<", "<=")
ARITH_OPS = ("+", "-", "*", "/")

#: The deepest nesting `parse` accepts (`stlopt.stl.transforms.depth`: every operator,
#: comparison and ``abs`` inside another is one level; channels and numbers are none).
#: The evaluator, the printer and the transforms recurse once per level, up to four
#: Python frames each (the evaluator on an n-ary ``And`` under the time metric): 100
#: levels take at most ~400 of Python's 1000 frames and leave the rest to the caller.
MAX_DEPTH = 100


class _Node:
    """Shared behaviour: every node prints as spec text that parses back to it."""

    __slots__ = ()

    def __str__(self) -> str:
        from .printer import to_text

        return to_text(self)  # type: ignore[arg-type]


# ---------------------------------------------------------------- expressions
@dataclass(frozen=True, slots=True)
class Var(_Node):
    """A channel of the trace."""

    name: str


@dataclass(frozen=True, slots=True)
class Const(_Node):
    value: float


@dataclass(frozen=True, slots=True)
class BinOp(_Node):
    op: str  # one of ARITH_OPS
    left: Expr
    right: Expr


@dataclass(frozen=True, slots=True)
class Neg(_Node):
    operand: Expr


@dataclass(frozen=True, slots=True)
class Abs(_Node):
    operand: Expr


Expr = Var | Const | BinOp | Neg | Abs


# ---------------------------------------------------------------- formulas
@dataclass(frozen=True, slots=True)
class Predicate(_Node):
    """``lhs op rhs``; robustness ``lhs - rhs`` for > and >=, ``rhs - lhs`` for < and <=."""

    lhs: Expr
    op: str  # one of COMPARISONS
    rhs: Expr


@dataclass(frozen=True, slots=True)
class Interval:
    """A closed time interval ``[a, b]`` in seconds, ``0 <= a <= b``."""

    a: float
    b: float


@dataclass(frozen=True, slots=True)
class Not(_Node):
    child: Formula


@dataclass(frozen=True, slots=True)
class And(_Node):
    children: tuple[Formula, ...]


@dataclass(frozen=True, slots=True)
class Or(_Node):
    children: tuple[Formula, ...]


@dataclass(frozen=True, slots=True)
class Always(_Node):
    interval: Interval
    child: Formula


@dataclass(frozen=True, slots=True)
class Eventually(_Node):
    interval: Interval
    child: Formula


@dataclass(frozen=True, slots=True)
class Until(_Node):
    """Strict until: ``psi`` at some k' in the window, ``phi`` on every sample of ``[k, k')``."""

    interval: Interval
    left: Formula
    right: Formula


@dataclass(frozen=True, slots=True)
class Release(_Node):
    """The dual of until: ``phi R psi == !(!phi U !psi)``."""

    interval: Interval
    left: Formula
    right: Formula


# ---------------------------------------------------------------- past time
# The mirror images of the future operators: they read samples before the evaluation
# time (docs/semantics.md, past-time operators), so their values are known online at once.
@dataclass(frozen=True, slots=True)
class Once(_Node):
    """``O[a, b] phi``: ``phi`` at some sample between ``b`` and ``a`` seconds ago."""

    interval: Interval
    child: Formula


@dataclass(frozen=True, slots=True)
class Historically(_Node):
    """``H[a, b] phi``: ``phi`` at every sample between ``b`` and ``a`` seconds ago."""

    interval: Interval
    child: Formula


@dataclass(frozen=True, slots=True)
class Since(_Node):
    """Strict since: ``psi`` at some k' = k - j, j in the window, ``phi`` on every sample of
    ``(k', k]`` (the mirror of `Until`; RTAMT's ``since``)."""

    interval: Interval
    left: Formula
    right: Formula


@dataclass(frozen=True, slots=True)
class Trigger(_Node):
    """The dual of since: ``phi trigger psi == !(!phi S !psi)`` (the negation normal form
    of a negated since needs it, as a negated until needs `Release`)."""

    interval: Interval
    left: Formula
    right: Formula


@dataclass(frozen=True, slots=True)
class Prev(_Node):
    """``prev phi``: ``phi`` at the previous sample. At the first sample there is none:
    the weak form (``prev``, RTAMT's) holds there (the AND identity, +inf in space
    robustness), the strong form (``sprev``, its negation dual) fails (-inf)."""

    child: Formula
    weak: bool = True


Formula = (Predicate | Not | And | Or | Always | Eventually | Until | Release | Once
           | Historically | Since | Trigger | Prev)
FORMULA_TYPES = (Predicate, Not, And, Or, Always, Eventually, Until, Release, Once,
                 Historically, Since, Trigger, Prev)
#: operators that read ahead of the evaluation time, and those that read behind it
FUTURE = (Always, Eventually, Until, Release)
PAST = (Once, Historically, Since, Trigger, Prev)


T = TypeVar("T")


# ---------------------------------------------------------------- traversal
# Functions, not methods: And / Or already have a field called ``children``. Every
# walker over formulas (transforms, the audit's rewrites, tests) goes through these
# instead of its own chain of isinstance checks.
def children(f: Formula) -> tuple[Formula, ...]:
    """The sub-formulas of ``f`` in order (a predicate has none)."""
    if isinstance(f, Predicate):
        return ()
    if isinstance(f, (Not, Always, Eventually, Once, Historically, Prev)):
        return (f.child,)
    if isinstance(f, (And, Or)):
        return f.children
    return (f.left, f.right)


def with_children(f: Formula, new: tuple[Formula, ...]) -> Formula:
    """``f`` with its sub-formulas replaced by ``new`` (same operator and interval)."""
    if isinstance(f, Predicate):
        return f
    if isinstance(f, Not):
        return Not(new[0])
    if isinstance(f, (And, Or)):
        return type(f)(tuple(new))
    if isinstance(f, Prev):
        return Prev(new[0], f.weak)
    if isinstance(f, (Always, Eventually, Once, Historically)):
        return type(f)(f.interval, new[0])
    return type(f)(f.interval, new[0], new[1])


def map_children(f: Formula, fn: Callable[[Formula], Formula]) -> Formula:
    """``f`` with ``fn`` applied to each sub-formula (one level: ``fn`` recurses itself)."""
    return with_children(f, tuple(fn(c) for c in children(f)))


def fold(f: Formula, fn: Callable[[Formula, tuple[T, ...]], T]) -> T:
    """Bottom-up: ``fn(node, results of its children)``, iteratively (no recursion
    limit), each shared sub-formula once."""
    done: dict[int, T] = {}
    stack: list[tuple[Formula, bool]] = [(f, False)]
    while stack:
        node, expanded = stack.pop()
        if id(node) in done:
            continue
        kids = children(node)
        if expanded or not kids:
            done[id(node)] = fn(node, tuple(done[id(c)] for c in kids))
        else:
            stack.append((node, True))
            stack.extend((c, False) for c in reversed(kids) if id(c) not in done)
    return done[id(f)]
