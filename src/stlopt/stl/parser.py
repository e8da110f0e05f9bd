"""Text to `Formula`: the lark LALR parser plus a typed pass.

The grammar deliberately does not know which items are formulas and which are
arithmetic (``(x)`` could be either until the parser sees what follows), so the
typed pass below decides, substitutes named definitions, desugars ``->`` and chained
comparisons, and reports every misuse as a `SpecError` with line, column and caret.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from functools import cache
from importlib import resources

import lark

from ..errors import SpecError, did_you_mean
from .ast import (
    ARITH_OPS,
    COMPARISONS,
    FORMULA_TYPES,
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
from .printer import to_text
from .transforms import depth

__all__ = ["parse"]

_FORMULA_TYPES = FORMULA_TYPES
_EXPR_TYPES = (Var, Const, BinOp, Neg, Abs)
# characters no specification text holds anywhere, comments included: control
# characters other than tab, newline, carriage return and form feed; surrogates (bytes
# that did not decode, under errors="surrogateescape"); U+FFFD (errors="replace")
_BINARY = re.compile("[\x00-\x08\x0b\x0e-\x1f\x7f-\x9f\ud800-\udfff\ufffd]")
_CHECKED: dict[int, Formula] = {}  # formulas built in code that passed _check_formula
_DEPTH_RULE = ("every operator, comparison and abs() inside another is one level, a "
               "definition counts its levels where it is used")

_READABLE = {
    "IMPLIES": "'->'",
    "OR": "'|'",
    "AND": "'&'",
    "NOT": "'!'",
    "ALWAYS": "'G'",
    "EVENTUALLY": "'F'",
    "UNTIL": "'U'",
    "RELEASE": "'R'",
    "ONCE": "'O'",
    "HISTORICALLY": "'H'",
    "SINCE": "'S'",
    "TRIGGER": "'trigger'",
    "PREV": "'prev'",
    "SPREV": "'sprev'",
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
    text: str | bytes | Formula,
    *,
    defs: Mapping[str, str | Formula] | None = None,
    source: str = "spec",
) -> Formula:
    """Parse STL text into a `Formula` (a `Formula` is checked and returned unchanged).

    ``defs`` supplies named definitions from outside the text (strings are parsed);
    definitions in the text (``A := ...;``) may refer to them and to each other in any
    order. ``source`` names the text in error messages (a file name, say). ``bytes``
    must be UTF-8 (a leading byte-order mark is dropped, from ``str`` too).

    Every fault is a `SpecError`: text that is not a specification (binary data: NUL
    bytes, control characters, undecodable bytes), numbers that are not finite or
    constant expressions that fold to a non-finite value or divide by zero, and
    nesting deeper than `MAX_DEPTH` levels (`stlopt.stl.transforms.depth`).
    """
    if isinstance(text, (bytes, bytearray, memoryview)):
        text = _decode(bytes(text), source)
    if not isinstance(text, str):
        if isinstance(text, _FORMULA_TYPES):
            if defs:
                raise SpecError("defs= only applies when parsing text, not to a Formula")
            if _CHECKED.get(id(text)) is not text:  # robustness() parses its formula each call
                _check_formula(text)
                if len(_CHECKED) >= 256:
                    _CHECKED.clear()
                _CHECKED[id(text)] = text  # a strong reference: the id stays this formula's
            return text
        if isinstance(text, _EXPR_TYPES):
            raise SpecError(f"parse() takes a formula; {to_text(text)!r} is an arithmetic "
                            f"expression ({type(text).__name__}): compare it, e.g. '... > 0'")
        raise SpecError("parse() takes specification text (str or UTF-8 bytes) or a "
                        f"Formula, got {type(text).__name__}")
    if defs is not None and not isinstance(defs, Mapping):
        raise SpecError(f"defs= takes a mapping of names to definitions, got "
                        f"{type(defs).__name__}")
    text = text.removeprefix("\ufeff")
    _check_characters(text, source)
    if not text.strip():
        raise SpecError("the specification is empty", source=source)
    try:
        tree = _lark().parse(text)
    except lark.exceptions.UnexpectedInput as exc:
        raise _syntax_error(exc, text, source) from None
    return _Typer(text, source, defs or {}).run(tree)


def _decode(data: bytes, source: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line, column = _line_column(data[:exc.start].decode("utf-8"), exc.start)
        raise SpecError(
            f"the specification is not UTF-8 text: byte 0x{data[exc.start]:02x} cannot be "
            "decoded (a binary file?)", text=data.decode("utf-8", "replace"), line=line,
            column=column, source=source,
        ) from None


def _line_column(text: str, index: int) -> tuple[int, int]:
    """1-based line and column of ``text[index]`` (lines end at "\\n", as lark counts)."""
    head = text[:index]
    return head.count("\n") + 1, index - (head.rfind("\n") + 1) + 1


def _check_characters(text: str, source: str) -> None:
    bad = _BINARY.search(text)
    if bad is None:
        return
    ch = bad.group()
    code = ord(ch)
    if ch == "\x00":
        what = "a NUL byte"
    elif 0xDC80 <= code <= 0xDCFF:
        what = f"an undecodable byte 0x{code - 0xDC00:02x} (not UTF-8?)"
    elif 0xD800 <= code <= 0xDFFF:
        what = f"an unpaired surrogate U+{code:04X}"
    elif ch == "\ufffd":
        what = "U+FFFD, the mark a decoder leaves for bytes that are not UTF-8"
    else:
        what = f"the control character U+{code:04X}"
    line, column = _line_column(text, bad.start())
    raise SpecError(f"the specification contains {what}; is it a binary file?", text=text,
                    line=line, column=column, source=source)


def _real_interval(i: Interval) -> bool:
    if not all(isinstance(v, numbers.Real) for v in (i.a, i.b)):
        return True  # not ours to judge (a tensor, say): the evaluator reads it
    return math.isfinite(i.a) and math.isfinite(i.b) and 0 <= i.a <= i.b


def _check_formula(f: Formula) -> None:
    """A `Formula` built in code: node types, finite constants, intervals and depth."""
    stack: list[tuple[object, bool]] = [(f, True)]
    seen: set[int] = set()
    while stack:
        n, want_formula = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        kinds = _FORMULA_TYPES if want_formula else _EXPR_TYPES
        if not isinstance(n, kinds):
            want = "a formula" if want_formula else "an arithmetic expression"
            raise SpecError(f"malformed Formula: {n!r} stands where {want} node belongs")
        if isinstance(n, Const):
            if isinstance(n.value, numbers.Real) and not math.isfinite(n.value):
                raise SpecError(f"malformed Formula: the constant {n.value!r} is not finite")
        elif isinstance(n, Var):
            if not isinstance(n.name, str):
                raise SpecError(f"malformed Formula: the channel name {n.name!r} is not a str")
        elif isinstance(n, (BinOp, Neg, Abs, Predicate)):
            ops = ARITH_OPS if isinstance(n, BinOp) else COMPARISONS
            if isinstance(n, (BinOp, Predicate)) and n.op not in ops:
                raise SpecError(f"malformed Formula: {type(n).__name__} has the operator "
                                f"{n.op!r}, not one of {', '.join(ops)}")
            subs = (n.operand,) if isinstance(n, (Neg, Abs)) else (
                (n.left, n.right) if isinstance(n, BinOp) else (n.lhs, n.rhs))
            stack.extend((c, False) for c in subs)
        elif isinstance(n, (And, Or)):
            if not isinstance(n.children, tuple) or not n.children:
                raise SpecError(f"malformed Formula: {type(n).__name__} needs a non-empty "
                                f"tuple of children, got {n.children!r}")
            stack.extend((c, True) for c in n.children)
        elif isinstance(n, Prev):
            if not isinstance(n.weak, bool):
                raise SpecError(f"malformed Formula: Prev's weak= is {n.weak!r}, not a bool")
            stack.append((n.child, True))
        else:
            if not isinstance(n, Not):
                i = n.interval
                if not isinstance(i, Interval) or not _real_interval(i):
                    raise SpecError(f"malformed Formula: {i!r} is not an interval [a, b] "
                                    "with finite 0 <= a <= b")
            subs = (n.child,) if isinstance(n, (Not, Always, Eventually, Once, Historically)) \
                else (n.left, n.right)
            stack.extend((c, True) for c in subs)
    d = depth(f)
    if d > MAX_DEPTH:
        raise SpecError(f"the formula nests {d} levels deep, deeper than {MAX_DEPTH} levels "
                        f"({_DEPTH_RULE})")


def _syntax_error(exc: lark.exceptions.UnexpectedInput, text: str, source: str) -> SpecError:
    line, column = exc.line, exc.column
    if isinstance(exc, lark.exceptions.UnexpectedCharacters):
        ch = text[exc.pos_in_stream]
        hint = ""
        if ord(ch) > 127:
            hint = (f" (U+{ord(ch):04X}): outside comments a specification is ASCII: names "
                    "are letters, digits and _, numbers are 0-9")
        return SpecError(
            f"unexpected character {ch!r}{hint}", text=text, line=line,
            column=column, source=source,
        )
    order = list(_READABLE)
    names = sorted(getattr(exc, "expected", ()), key=lambda n: (n not in _READABLE,
                                                                 order.index(n) if n in _READABLE
                                                                 else 0, n))
    expected = tuple(_READABLE.get(name, name) for name in names)
    if isinstance(exc, lark.exceptions.UnexpectedEOF) or line in (None, -1):
        lines = text.rstrip().split("\n")
        line, column = len(lines), len(lines[-1]) + 1
        return SpecError("unexpected end of the specification", text=text, line=line,
                         column=column, expected=expected, source=source)
    token = exc.token  # type: ignore[attr-defined]
    if token.type == "$END":
        lines = text.rstrip().split("\n")
        return SpecError("unexpected end of the specification", text=text, line=len(lines),
                         column=len(lines[-1]) + 1, expected=expected, source=source)
    return SpecError(f"unexpected {str(token)!r}", text=text, line=line, column=column,
                     expected=expected, source=source)


class _Typer:
    """The typed pass over lark's untyped tree (see the module docstring).

    ``level`` counts the AST levels above the node being typed (`transforms.depth`'s
    count, definitions expanded where they are used): each construct adds its levels
    before it types its operands, so nesting past `MAX_DEPTH` is refused at the first
    operator too deep, before this recursive pass (or any later one) can run out of
    stack. Parentheses and unary signs are unwrapped in loops and cost no recursion.
    Constant subexpressions are evaluated alongside, to refuse a division by a
    constant zero and a constant that folds to a non-finite value.
    """

    def __init__(self, text: str, source: str, external: Mapping[str, str | Formula]) -> None:
        self.text = text
        self.source = source
        self.external = dict(external)
        self.local: dict[str, lark.Tree] = {}
        self.local_tokens: dict[str, lark.Token] = {}
        self.resolved: dict[str, Formula] = {}
        self.depths: dict[str, int] = {}
        self.resolving: list[str] = []
        self.level = 0

    # --------------------------------------------------------------- helpers
    def error(self, message: str, where: lark.Tree | lark.Token, **kw: object) -> SpecError:
        line, column = _position(where)
        return SpecError(message, text=self.text, line=line, column=column,
                         source=self.source, **kw)  # type: ignore[arg-type]

    @contextmanager
    def down(self, levels: int, where: lark.Tree | lark.Token) -> Iterator[None]:
        """Type the operands of a construct of ``levels`` AST levels at ``where``."""
        if self.level + levels > MAX_DEPTH:
            inside = f" (in definition {self.resolving[-1]!r})" if self.resolving else ""
            raise self.error(f"nesting deeper than {MAX_DEPTH} levels{inside}; "
                             f"{_DEPTH_RULE}", where)
        self.level += levels
        try:
            yield
        finally:
            self.level -= levels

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
        if name not in self.resolved:
            self.resolved[name] = self.resolve(name, tok)
            self.depths[name] = depth(self.resolved[name])
        d = self.depths[name]
        if self.level + d > MAX_DEPTH:
            raise self.error(f"nesting deeper than {MAX_DEPTH} levels: {name!r} ({d} levels) "
                             f"is used {self.level} levels deep; {_DEPTH_RULE}", tok)
        return self.resolved[name]

    def resolve(self, name: str, tok: lark.Token) -> Formula:
        if name in self.resolving:
            cycle = " -> ".join([*self.resolving[self.resolving.index(name):], name])
            raise self.error(f"recursive definition: {cycle}", tok)
        if name in self.local:
            if len(self.resolving) >= MAX_DEPTH:  # a chain of plain aliases adds no level
                raise self.error(f"nesting deeper than {MAX_DEPTH} levels: definitions used "
                                 f"inside definitions ({' -> '.join(self.resolving[:3])} -> "
                                 f"...) more than {MAX_DEPTH} deep", tok)
            self.resolving.append(name)
            value = self.formula(self.local[name])
            self.resolving.pop()
            return value
        if name in self.external:
            ext = self.external[name]
            if not isinstance(ext, (str, bytes, *_FORMULA_TYPES)):
                raise self.error(f"defs[{name!r}] must be specification text or a Formula, "
                                 f"got {type(ext).__name__}", tok)
            try:
                return parse(ext, source=f"defs[{name!r}]")
            except SpecError as exc:
                raise SpecError(f"in definition {name!r}: {exc}") from None
        known = sorted({*self.local, *self.external})
        hint = did_you_mean(name, known).replace(" (", "; ").rstrip(")")
        if not known:
            hint = ("; a bare name in a formula must be a definition (NAME := ...;)."
                    f" To test a channel, compare it: {name} > 0")
        elif not hint:
            hint = f"; defined names are {', '.join(known)}"
        raise self.error(f"undefined name {name!r}{hint}", tok)

    def number(self, tok: lark.Token) -> float:
        value = float(tok)
        if not math.isfinite(value):
            raise self.error(f"the number {tok!s} is too large: numbers must be finite "
                             "(at most about 1.8e308)", tok)
        mantissa = str(tok).lower().partition("e")[0]
        if value == 0 and mantissa.strip("0.") != "":
            raise self.error(f"the number {tok!s} is too small: it would read as 0 "
                             "(the smallest is about 5e-324)", tok)
        return value

    def interval(self, tree: lark.Tree) -> Interval:
        lsqb, lo, _, hi, _ = tree.children
        a, b = self.bound(lo), self.bound(hi)
        if not a <= b:
            raise self.error(f"reversed interval [{_num(a)}, {_num(b)}]: the lower bound "
                             "must not exceed the upper", lsqb)
        return Interval(a, b)

    def bound(self, tree: lark.Tree) -> float:
        value = self.number(tree.children[-1])
        if len(tree.children) == 2:
            value = -value
        if value < 0:
            raise self.error(f"negative interval bound {_num(value)}: time bounds must be >= 0",
                             tree)
        return value

    # --------------------------------------------------------------- formulas
    def formula(self, t: lark.Tree | lark.Token) -> Formula:
        while isinstance(t, lark.Tree) and t.data == "paren":
            t = t.children[1]
        if isinstance(t, lark.Token):
            if t.type == "NAME":
                return self.reference(t)
            raise self.error("expected a formula, found a number", t)
        kind = t.data
        kids = t.children
        if kind == "name":
            return self.reference(kids[0])
        if kind == "compare":
            return self.comparison(t)
        if kind in _ARITH_NODES:
            raise self.error(
                "expected a formula, found an arithmetic expression (compare it, e.g. '... > 0')",
                t,
            )
        if kind == "not_":
            with self.down(1, kids[0]):
                return Not(self.formula(kids[1]))
        if kind in ("and_", "or_"):
            with self.down(1, kids[1]):
                return self.chain(t)
        if kind == "implies":
            with self.down(1, kids[1]):  # Or(Not(a), b)
                with self.down(1, kids[1]):
                    left = Not(self.formula(kids[0]))
                return Or((left, self.formula(kids[2])))
        if kind in ("always", "eventually"):
            node = Always if kind == "always" else Eventually
            with self.down(1, kids[0]):
                return node(self.interval(kids[1]), self.formula(kids[2]))
        if kind in ("once", "historically"):
            node = Once if kind == "once" else Historically
            with self.down(1, kids[0]):
                return node(self.interval(kids[1]), self.formula(kids[2]))
        if kind in ("prev", "sprev"):
            with self.down(1, kids[0]):
                return Prev(self.formula(kids[1]), weak=kind == "prev")
        if kind in ("until", "release", "since", "trigger"):
            node = {"until": Until, "release": Release, "since": Since,
                    "trigger": Trigger}[kind]
            with self.down(1, kids[1]):
                return node(self.interval(kids[2]), self.formula(kids[0]),
                            self.formula(kids[3]))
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
            if kind == "and_" and isinstance(item, lark.Tree) and item.data == "compare":
                child = self.comparison(item, merged=True)
                children.extend(child.children if isinstance(child, And) else (child,))
            else:
                children.append(self.formula(item))
        return And(tuple(children)) if kind == "and_" else Or(tuple(children))

    def comparison(self, t: lark.Tree, *, merged: bool = False) -> Formula:
        kids = t.children
        ops = [str(k) for k in kids[1::2]]
        # a chain is And(Predicate, ...): two levels, one when it merges into an And
        with self.down(1 if merged or len(ops) == 1 else 2, kids[1]):
            operands = [self.expr(k)[0] for k in kids[0::2]]
        preds = [Predicate(operands[i], op, operands[i + 1]) for i, op in enumerate(ops)]
        return preds[0] if len(preds) == 1 else And(tuple(preds))

    # --------------------------------------------------------------- arithmetic
    def expr(self, t: lark.Tree | lark.Token) -> tuple[Expr, float | None]:
        """The expression and, if it reads no channel, its value."""
        negs: list[lark.Token] = []
        while isinstance(t, lark.Tree) and t.data in ("paren", "pos", "neg"):
            if t.data == "neg":
                negs.append(t.children[0])
            t = t.children[1]
        if isinstance(t, lark.Token):  # pragma: no cover - names/numbers are always wrapped
            raise self.error("expected an arithmetic expression", t)
        if t.data == "number":
            value = self.number(t.children[0])
            for _ in negs:
                value = -value
            return Const(value), value
        if not negs:
            return self.core(t)
        # point at the first minus past the limit
        with self.down(len(negs), negs[min(max(MAX_DEPTH - self.level, 0), len(negs) - 1)]):
            node, value = self.core(t)
        for _ in negs:
            node = Neg(node)
            value = None if value is None else -value
        return node, value

    def core(self, t: lark.Tree) -> tuple[Expr, float | None]:
        kind = t.data
        kids = t.children
        if kind == "name":
            return Var(str(kids[0])), None
        if kind == "abs_":
            with self.down(1, kids[0]):
                inner, value = self.expr(kids[2])
            return Abs(inner), None if value is None else abs(value)
        if kind == "binop":
            op_tok = kids[1]
            op = str(op_tok)
            with self.down(1, op_tok):
                (left, a), (right, b) = self.expr(kids[0]), self.expr(kids[2])
            node = BinOp(op, left, right)
            if op == "/" and b == 0:
                what = ("the constant 0" if isinstance(right, Const)
                        else f"({to_text(right)}), which is the constant 0")
                raise self.error(f"division by zero: the divisor is {what}", op_tok)
            if a is None or b is None:
                return node, None
            value = {"+": a + b, "-": a - b, "*": a * b}[op] if op != "/" else a / b
            if not math.isfinite(value):
                raise self.error(f"the constant expression {to_text(node)} is {value}: numbers "
                                 "must be finite (at most about 1.8e308)", op_tok)
            return node, value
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
