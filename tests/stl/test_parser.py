import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import stlopt
from stlopt.properties.generate import random_formula
from stlopt.stl import And, Const, Eventually, Interval, Not, Or, Predicate, Until, Var, parse
from stlopt.stl.ast import Abs, BinOp, Neg, Release


def P(name, op, value):
    return Predicate(Var(name), op, Const(value))


def test_paper_spec_with_definitions():
    text = """A := 0.6 < x < 0.7 & 0.15 < y < 0.25;   # region A
              B := 0.35 < x < 0.45 & -0.05 < y < 0.05;
              F[3,4] A & F[8:10] B"""
    f = parse(text)
    region_a = And((Predicate(Const(0.6), "<", Var("x")), P("x", "<", 0.7),
                    Predicate(Const(0.15), "<", Var("y")), P("y", "<", 0.25)))
    assert isinstance(f, And) and len(f.children) == 2
    assert f.children[0] == Eventually(Interval(3.0, 4.0), region_a)
    assert f.children[1].interval == Interval(8.0, 10.0)
    assert stlopt.horizon(f) == 10.0


def test_keywords_and_symbols_are_equivalent():
    a = parse("always[0,1] (x > 0) and eventually[0:2] not (y <= 1) or z >= 2 implies x < 1")
    b = parse("G[0,1] x > 0 & F[0,2] !(y <= 1) | z >= 2 -> x < 1")
    assert a == b
    # '->' desugars into '!a | b'
    assert parse("x > 0 -> y > 0") == Or((Not(P("x", ">", 0)), P("y", ">", 0)))


def test_precedence_and_chains():
    f = parse("x > 0 & y > 0 | z > 0 & x > 1 & y > 1")
    assert isinstance(f, Or) and [len(c.children) for c in f.children] == [2, 3]
    # until binds tighter than and, and is right-associative
    g = parse("x > 0 & x > 1 U[0,1] y > 0 U[0,2] z > 0")
    assert isinstance(g.children[1], Until) and isinstance(g.children[1].right, Until)
    # parentheses keep their own node: the non-associative metrics need it
    assert parse("(x > 0 & y > 0) & z > 0") == And((And((P("x", ">", 0), P("y", ">", 0))),
                                                   P("z", ">", 0)))


def test_arithmetic():
    f = parse("abs(x - 2 * y) / 4 + -1.5e-1 >= -z")
    assert f == Predicate(
        BinOp("+", BinOp("/", Abs(BinOp("-", Var("x"), BinOp("*", Const(2.0), Var("y")))),
                         Const(4.0)), Const(-0.15)), ">=", Neg(Var("z")))


def test_release_and_nnf():
    f = parse("!(x > 0 U[0,3] y >= 1)")
    assert stlopt.nnf(f) == Release(Interval(0, 3), P("x", "<=", 0), P("y", "<", 1))
    assert stlopt.nnf(parse("!G[0,1] !(x > 0 | y > 0)")) == Eventually(
        Interval(0, 1), Or((P("x", ">", 0), P("y", ">", 0))))


def test_external_defs():
    f = parse("F[0,1] A & B", defs={"A": "x > 1", "B": P("y", "<", 2)})
    assert f == And((Eventually(Interval(0, 1), P("x", ">", 1)), P("y", "<", 2)))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("F[3,4) x > 0",
         "spec:1:6: unexpected ')'; expected one of ']', ',', ':'\n  F[3,4) x > 0\n       ^"),
        ("F[4,3] x > 0",
         "spec:1:2: reversed interval [4, 3]: the lower bound must not exceed the upper\n"
         "  F[4,3] x > 0\n   ^"),
        ("G[-1,2] x > 0",
         "spec:1:3: negative interval bound -1: time bounds must be >= 0\n  G[-1,2] x > 0\n    ^"),
        ("x > 0 &",
         "spec:1:8: unexpected end of the specification; expected one of '!', 'G', 'F', "
         "'O', 'H', 'prev', 'sprev', 'abs', '+', '-', '(', a number, a name\n  x > 0 &\n"
         "         ^"),
        ("A & x > 0",
         "spec:1:1: undefined name 'A'; a bare name in a formula must be a definition "
         "(NAME := ...;). To test a channel, compare it: A > 0\n  A & x > 0\n  ^"),
        ("Region := x > 0;\nRegoin",
         "spec:2:1: undefined name 'Regoin'; did you mean 'Region'?\n  Regoin\n  ^"),
        ("Ax := x > 0;\nAy", "spec:2:1: undefined name 'Ay'; defined names are Ax\n  Ay\n  ^"),
        ("A := x > 0;\nA := y > 0; A",
         "spec:2:1: duplicate definition of 'A' (already defined earlier in the text)\n"
         "  A := y > 0; A\n  ^"),
        ("A := B;\nB := F[0,1] A;\nA",
         "spec:2:13: recursive definition: A -> B -> A\n  B := F[0,1] A;\n              ^"),
        ("x + 1", "spec:1:1: expected a formula, found an arithmetic expression (compare it, "
                  "e.g. '... > 0')\n  x + 1\n  ^"),
        ("(x > 0) > 1", "spec:1:2: expected an arithmetic expression, found a comparison "
                        "(formulas cannot be compared or used in arithmetic)\n  (x > 0) > 1\n   ^"),
        ("x $ 1", "spec:1:3: unexpected character '$'\n  x $ 1\n    ^"),
        ("F x > 0", "spec:1:3: unexpected 'x'; expected '['\n  F x > 0\n    ^"),
        ("   ", "the specification is empty"),
    ],
)
def test_errors_carry_position_and_caret(text, message):
    with pytest.raises(stlopt.SpecError) as info:
        parse(text)
    assert str(info.value) == message
    assert isinstance(info.value, ValueError)


def test_error_attributes():
    with pytest.raises(stlopt.SpecError) as info:
        parse("F[0,1] x > 0 &\n  G[2,1] y > 0", source="task.stl")
    err = info.value
    assert (err.line, err.column, err.source_line) == (2, 4, "  G[2,1] y > 0")
    assert str(err).startswith("task.stl:2:4: reversed interval")


def test_bad_external_def_names_it():
    with pytest.raises(stlopt.SpecError, match=r"^in definition 'A': defs\['A'\]:1:4: "):
        parse("A", defs={"A": "x >"})


@settings(max_examples=300, deadline=None)
@given(st.randoms(use_true_random=False))
def test_print_parse_round_trip(rnd: random.Random):
    f = random_formula(rnd, depth=4, dt=0.25)
    text = stlopt.to_text(f)
    assert parse(text) == f, text
    assert str(f) == text
