"""Structural rewrites and queries on formulas.

`flatten` merges nested same-kind ``And``/``Or`` into one n-ary node (the parser
already does this for unparenthesised chains); `nnf` pushes negations onto the
predicates, which the smooth metric needs for soundness; `horizon` is the span of
future time a formula reads (docs/semantics.md section 1.4); `depth` is the nesting that
`parse` limits to `MAX_DEPTH` (the recursive walks here and in the evaluator rely on it);
`branches` lists the ways a formula can hold by its disjunctions' choices (what an
optimiser explores one by one).
"""

from __future__ import annotations

from functools import singledispatch

from .ast import (
    FORMULA_TYPES,
    FUTURE,
    PAST,
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
    Expr,
    Formula,
    Historically,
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
    children,
    fold,
    map_children,
    with_children,
)

__all__ = ["flatten", "nnf", "branches", "horizon", "channels", "predicates", "negate_predicate",
           "children", "with_children", "map_children", "fold", "is_temporal", "is_past",
           "has_past", "depth"]

_FLIP = {">": "<=", ">=": "<", "<": ">=", "<=": ">"}


def _subnodes(n: Formula | Expr) -> tuple[Formula | Expr, ...]:
    if isinstance(n, (Var, Const)):
        return ()
    if isinstance(n, BinOp):
        return (n.left, n.right)
    if isinstance(n, (Neg, Abs)):
        return (n.operand,)
    if isinstance(n, Predicate):
        return (n.lhs, n.rhs)
    if isinstance(n, FORMULA_TYPES):
        return children(n)
    raise TypeError(f"not a formula or expression node: {n!r}")


def depth(node: Formula | Expr) -> int:
    """Nesting depth: the most operators on a path from ``node`` down to a channel or number.

    Every formula operator, comparison, arithmetic operator, unary minus and ``abs``
    counts one level; ``Var`` and ``Const`` count none (``x > 0`` is 1, ``!(x + 1 > 0)``
    is 3). Iterative, and linear in the distinct nodes (shared subformulas, e.g. a
    definition used twice, are counted once), so it is safe on any input.
    """
    memo: dict[int, int] = {}
    stack: list[tuple[Formula | Expr, bool]] = [(node, False)]
    while stack:
        n, expanded = stack.pop()
        if id(n) in memo:
            continue
        subs = _subnodes(n)
        if not subs:
            memo[id(n)] = 0
        elif expanded:
            memo[id(n)] = 1 + max(memo[id(c)] for c in subs)
        else:
            stack.append((n, True))
            stack.extend((c, False) for c in subs if id(c) not in memo)
    return memo[id(node)]


def is_temporal(f: Formula) -> bool:
    """A future-time operator (it reads ahead: `horizon`)."""
    return isinstance(f, FUTURE)


def is_past(f: Formula) -> bool:
    """A past-time operator (it reads behind the evaluation time)."""
    return isinstance(f, PAST)


def has_past(f: Formula) -> bool:
    """Whether any past-time operator occurs in ``f``."""
    return fold(f, lambda g, below: is_past(g) or any(below))


def flatten(f: Formula) -> Formula:
    """Merge every nested same-kind ``And``/``Or`` into its parent (the associative view)."""
    if isinstance(f, (And, Or)):
        kind = type(f)
        merged: list[Formula] = []
        for c in f.children:
            c = flatten(c)
            merged.extend(c.children if isinstance(c, kind) else (c,))
        return kind(tuple(merged))
    return map_children(f, flatten)


def negate_predicate(p: Predicate) -> Predicate:
    """``!(e1 > e2)`` is ``e1 <= e2``: same robustness magnitude, flipped sign and strictness."""
    return Predicate(p.lhs, _FLIP[p.op], p.rhs)


_DUAL = {Always: Eventually, Eventually: Always, Once: Historically, Historically: Once,
         Until: Release, Release: Until, Since: Trigger, Trigger: Since}


def nnf(f: Formula, *, negated: bool = False) -> Formula:
    """Negation normal form: no ``Not`` left; a negated predicate flips its comparison.

    ``!(a U b)`` becomes ``!a R !b`` and ``!G`` becomes ``F!`` (past time: ``!(a S b)``
    is ``!a trigger !b``, ``!H`` is ``O!``, ``!prev`` is ``sprev !``), so every formula
    has one.
    The robustness of a flipped predicate is the negated robustness of the original
    under every metric, and its Boolean truth is the negated truth, strictness included.
    """
    if isinstance(f, Predicate):
        return negate_predicate(f) if negated else f
    if isinstance(f, Not):
        return nnf(f.child, negated=not negated)
    if isinstance(f, (And, Or)):
        kind = type(f)
        if negated:
            kind = Or if kind is And else And
        return kind(tuple(nnf(c, negated=negated) for c in f.children))
    if isinstance(f, Prev):  # no previous sample: weak holds, strong fails (duals)
        return Prev(nnf(f.child, negated=negated), f.weak != negated)
    if isinstance(f, (Always, Eventually, Once, Historically)):
        kind = type(f)
        if negated:
            kind = _DUAL[kind]
        return kind(f.interval, nnf(f.child, negated=negated))
    kind = type(f)
    if negated:
        kind = _DUAL[kind]
    return kind(f.interval, nnf(f.left, negated=negated), nnf(f.right, negated=negated))


def branches(f: Formula, *, limit: int = 8) -> list[Formula]:
    """The formulas ``f`` holds by, one per choice of a disjunct at every ``Or`` reached
    from the root through ``And``, ``Or`` and ``F`` only: ``(F A | F B) & F C`` gives
    ``F A & F C`` and ``F B & F C``. Each implies ``f``, and ``f``'s space robustness
    is the greatest of theirs (``&`` and ``F`` distribute over ``|``), so a search stuck
    on one choice (a branch an obstacle blocks) can try another as a problem of its
    own. An ``Or`` under ``G`` or until is not a choice: it may choose differently at
    each time. ``[f]`` where there is no choice, or more than ``limit``."""
    def alternatives(g: Formula) -> list[Formula]:
        if isinstance(g, Or):
            return [a for c in g.children for a in alternatives(c)]
        if isinstance(g, And):
            out: list[tuple[Formula, ...]] = [()]
            for c in g.children:
                out = [(*head, a) for head in out for a in alternatives(c)]
                if len(out) > limit:
                    return [g]
            return [flatten(And(combo)) for combo in out]
        if isinstance(g, Eventually):
            return [Eventually(g.interval, a) for a in alternatives(g.child)]
        return [g]

    found = alternatives(nnf(f))
    return found if 1 < len(found) <= limit else [f]


def horizon(f: Formula) -> float:
    """Seconds of future a formula reads beyond the evaluation time (docs/semantics.md
    section 1.4); past-time operators add none of their own."""
    def step(g: Formula, below: tuple[float, ...]) -> float:
        own = g.interval.b if is_temporal(g) else 0.0
        return own + max(below, default=0.0)

    return fold(f, step)


@singledispatch
def _expr_channels(e: Expr) -> set[str]:  # pragma: no cover - dispatch fallback
    raise TypeError(e)


@_expr_channels.register
def _(e: Var) -> set[str]:
    return {e.name}


@_expr_channels.register
def _(e: Const) -> set[str]:
    return set()


@_expr_channels.register
def _(e: BinOp) -> set[str]:
    return _expr_channels(e.left) | _expr_channels(e.right)


@_expr_channels.register(Neg)
@_expr_channels.register(Abs)
def _(e: Neg | Abs) -> set[str]:
    return _expr_channels(e.operand)


def predicates(f: Formula) -> list[Predicate]:
    """Every predicate, left to right (duplicates kept)."""
    return fold(f, lambda g, below: [g] if isinstance(g, Predicate) else
                [p for ps in below for p in ps])


def channels(f: Formula | Expr) -> set[str]:
    """The channel names a formula or expression reads."""
    if isinstance(f, (Var, Const, BinOp, Neg, Abs)):
        return _expr_channels(f)
    return set().union(*(_expr_channels(p.lhs) | _expr_channels(p.rhs) for p in predicates(f)))
