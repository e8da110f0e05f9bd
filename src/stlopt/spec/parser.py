"""Text to `Formula`: the lark LALR parser plus a typed pass.

The grammar deliberately does not know which items are formulas and which are
arithmetic (``(x)`` could be either until the parser sees what follows), so the
typed pass below decides, substitutes named definitions, desugars ``->`` and chained
comparisons, and reports every misuse as a `SpecError` with line, column and caret.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from functools import cache
from importlib import resources

import lark

from ..errors import SpecError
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

__all__ = ["parse"]

_READABLE = {
    "IMPLIES": "'->'",
    "OR": "'|'",
    "AND": "'&'",
    "NOT": "'!'",
    "ALWAYS": "'G'",
    "EVENTUALLY": "'F'",
    "UNTIL": "'U'",
    "RELEASE": "'R'",
    "ABS": "'abs'",
    "DEFINE": "':='",
    "CMP": "a comparison ('>', '>=', '<', '<=')",
    "ADD": "'+'",
    "SUB": "'-'",
    "MUL": "'*' or '/'",
    "LPAR": "'('",
    "RPAR": "')'",
    "LSQB": "'['",
    "RSQB": "']'",
    "COMMA": "','",
    "COLON": "':'",
    "SEMI": "';'",
    "NUMBER": "a number",
    "NAME": "a name",
    "$END": "the end of the specification",
}
_ARITH_NODES = {"binop", "neg", "pos", "number", "abs_"}


@cache
def _lark() -> lark.Lark:
    grammar = resources.files(__package__).joinpath("grammar.lark").read_text()
    return lark.Lark(grammar, parser="lalr", propagate_positions=True, maybe_placeholders=False)


def parse(
    text: str | Formula,
    *,
    defs: Mapping[str, str | Formula] | None = None,
    source: str = "spec",
) -> Formula:
    """Parse STL text into a `Formula` (a `Formula` is returned unchanged).

    ``defs`` supplies named definitions from outside the text (strings are parsed);
    definitions in the text (``A := ...;``) may refer to them and to each other in any
    order. ``source`` names the text in error messages (a file name, say).
    """
    if not isinstance(text, str):
        if defs:
            raise TypeError("defs= only applies when parsing text")
        return text
    if not text.strip():
        raise SpecError("the specification is empty", source=source)
    try:
        tree = _lark().parse(text)
    except lark.exceptions.UnexpectedInput as exc:
        raise _syntax_error(exc, text, source) from None
    return _Typer(text, source, defs or {}).run(tree)


def _syntax_error(exc: lark.exceptions.UnexpectedInput, text: str, source: str) -> SpecError:
    line, column = exc.line, exc.column
    if isinstance(exc, lark.exceptions.UnexpectedCharacters):
        return SpecError(
            f"unexpected character {text[exc.pos_in_stream]!r}", text=text, line=line,
            column=column, source=source,
        )
    order = list(_READABLE)
    names = sorted(getattr(exc, "expected", ()), key=lambda n: (n not in _READABLE,
                                                                 order.index(n) if n in _READABLE
                                                                 else 0, n))
    expected = tuple(_READABLE.get(name, name) for name in names)
    if isinstance(exc, lark.exceptions.UnexpectedEOF) or line in (None, -1):
        lines = text.rstrip().splitlines()
        line, column = len(lines), len(lines[-1]) + 1
        return SpecError("unexpected end of the specification", text=text, line=line,
                         column=column, expected=expected, source=source)
    token = exc.token  # type: ignore[attr-defined]
    if token.type == "$END":
        lines = text.rstrip().splitlines()
        return SpecError("unexpected end of the specification", text=text, line=len(lines),
                         column=len(lines[-1]) + 1, expected=expected, source=source)
    return SpecError(f"unexpected {str(token)!r}", text=text, line=line, column=column,
                     expected=expected, source=source)


class _Typer:
    """The typed pass over lark's untyped tree (see the module docstring)."""

    def __init__(self, text: str, source: str, external: Mapping[str, str | Formula]) -> None:
        self.text = text
        self.source = source
        self.external = dict(external)
        self.local: dict[str, lark.Tree] = {}
        self.local_tokens: dict[str, lark.Token] = {}
        self.resolved: dict[str, Formula] = {}
        self.resolving: list[str] = []

    # --------------------------------------------------------------- helpers
    def error(self, message: str, where: lark.Tree | lark.Token, **kw: object) -> SpecError:
        line, column = _position(where)
        return SpecError(message, text=self.text, line=line, column=column,
                         source=self.source, **kw)  # type: ignore[arg-type]

    def run(self, tree: lark.Tree) -> Formula:
        *definitions, main = [c for c in tree.children if isinstance(c, lark.Tree)]
        for d in definitions:
            name_tok, _, body, _ = d.children
            name = str(name_tok)
            if name in self.local or name in self.external:
                first = "earlier in the text" if name in self.local else "in defs="
                raise self.error(f"duplicate definition of {name!r} (already defined {first})",
                                 name_tok)
            self.local[name] = body
            self.local_tokens[name] = name_tok
        return self.formula(main)

    def reference(self, tok: lark.Token) -> Formula:
        name = str(tok)
        if name in self.resolved:
            return self.resolved[name]
        if name in self.resolving:
            cycle = " -> ".join([*self.resolving[self.resolving.index(name):], name])
            raise self.error(f"recursive definition: {cycle}", tok)
        if name in self.local:
            self.resolving.append(name)
            value = self.formula(self.local[name])
            self.resolving.pop()
        elif name in self.external:
            ext = self.external[name]
            try:
                value = parse(ext, source=f"defs[{name!r}]") if isinstance(ext, str) else ext
            except SpecError as exc:
                raise SpecError(f"in definition {name!r}: {exc}") from None
        else:
            known = sorted({*self.local, *self.external})
            hint = ""
            close = difflib.get_close_matches(name, known, n=1)
            if close:
                hint = f"; did you mean {close[0]!r}?"
            elif not known:
                hint = ("; a bare name in a formula must be a definition (NAME := ...;)."
                        f" To test a channel, compare it: {name} > 0")
            else:
                hint = f"; defined names are {', '.join(known)}"
            raise self.error(f"undefined name {name!r}{hint}", tok)
        self.resolved[name] = value
        return value

    def interval(self, tree: lark.Tree) -> Interval:
        lsqb, lo, _, hi, _ = tree.children
        a, b = self.bound(lo), self.bound(hi)
        if not a <= b:
            raise self.error(f"reversed interval [{_num(a)}, {_num(b)}]: the lower bound "
                             "must not exceed the upper", lsqb)
        return Interval(a, b)

    def bound(self, tree: lark.Tree) -> float:
        value = float(tree.children[-1])
        if len(tree.children) == 2:
            value = -value
        if value < 0:
            raise self.error(f"negative interval bound {_num(value)}: time bounds must be >= 0",
                             tree)
        if not math.isfinite(value):
            raise self.error("interval bounds must be finite", tree)
        return value

    # --------------------------------------------------------------- formulas
    def formula(self, t: lark.Tree | lark.Token) -> Formula:
        if isinstance(t, lark.Token):
            if t.type == "NAME":
                return self.reference(t)
            raise self.error("expected a formula, found a number", t)
        kind = t.data
        kids = t.children
        if kind == "name":
            return self.reference(kids[0])
        if kind == "paren":
            return self.formula(kids[1])
        if kind == "compare":
            return self.comparison(t)
        if kind in _ARITH_NODES:
            raise self.error(
                "expected a formula, found an arithmetic expression (compare it, e.g. '... > 0')",
                t,
            )
        if kind == "not_":
            return Not(self.formula(kids[1]))
        if kind in ("and_", "or_"):
            return self.chain(t)
        if kind == "implies":
            return Or((Not(self.formula(kids[0])), self.formula(kids[2])))
        if kind == "always":
            return Always(self.interval(kids[1]), self.formula(kids[2]))
        if kind == "eventually":
            return Eventually(self.interval(kids[1]), self.formula(kids[2]))
        if kind == "until":
            return Until(self.interval(kids[2]), self.formula(kids[0]), self.formula(kids[3]))
        if kind == "release":
            return Release(self.interval(kids[2]), self.formula(kids[0]), self.formula(kids[3]))
        raise self.error(f"unsupported construct {kind!r}", t)  # pragma: no cover

    def chain(self, t: lark.Tree) -> Formula:
        """One n-ary node for an unparenthesised chain ``a & b & c``.

        Parentheses and definitions keep their own node: for the non-associative
        metrics ``(a & b) & c`` is a different formula, and the user wrote it so. A
        chained comparison inside the chain contributes its inequalities directly, so
        ``0.6 < x < 0.7 & 0.1 < y < 0.2`` is one conjunction of four predicates.
        """
        kind = t.data
        items: list[lark.Tree | lark.Token] = []
        stack: list[lark.Tree | lark.Token] = [t]
        while stack:
            node = stack.pop()
            if isinstance(node, lark.Tree) and node.data == kind:
                stack.extend([node.children[2], node.children[0]])
            else:
                items.append(node)
        children: list[Formula] = []
        for item in items:
            child = self.formula(item)
            if (kind == "and_" and isinstance(item, lark.Tree) and item.data == "compare"
                    and isinstance(child, And)):
                children.extend(child.children)
            else:
                children.append(child)
        return And(tuple(children)) if kind == "and_" else Or(tuple(children))

    def comparison(self, t: lark.Tree) -> Formula:
        kids = t.children
        operands = [self.expr(k) for k in kids[0::2]]
        ops = [str(k) for k in kids[1::2]]
        preds = [Predicate(operands[i], op, operands[i + 1]) for i, op in enumerate(ops)]
        return preds[0] if len(preds) == 1 else And(tuple(preds))

    # --------------------------------------------------------------- arithmetic
    def expr(self, t: lark.Tree | lark.Token) -> Expr:
        if isinstance(t, lark.Token):  # pragma: no cover - names/numbers are always wrapped
            raise self.error("expected an arithmetic expression", t)
        kind = t.data
        kids = t.children
        if kind == "number":
            return Const(float(kids[0]))
        if kind == "name":
            return Var(str(kids[0]))
        if kind == "paren":
            return self.expr(kids[1])
        if kind == "neg":
            inner = self.expr(kids[1])
            return Const(-inner.value) if isinstance(inner, Const) else Neg(inner)
        if kind == "pos":
            return self.expr(kids[1])
        if kind == "abs_":
            return Abs(self.expr(kids[2]))
        if kind == "binop":
            return BinOp(str(kids[1]), self.expr(kids[0]), self.expr(kids[2]))
        what = "a comparison" if kind == "compare" else "a formula"
        raise self.error(
            f"expected an arithmetic expression, found {what} (formulas cannot be "
            "compared or used in arithmetic)", t,
        )


def _position(where: lark.Tree | lark.Token) -> tuple[int | None, int | None]:
    if isinstance(where, lark.Token):
        return where.line, where.column
    meta = where.meta
    if getattr(meta, "empty", True):
        for child in where.children:
            line, col = _position(child)
            if line is not None:
                return line, col
        return None, None
    return meta.line, meta.column


def _num(value: float) -> str:
    return repr(int(value)) if float(value).is_integer() else repr(value)
