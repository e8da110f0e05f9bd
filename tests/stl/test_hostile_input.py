"""Hostile input to the parser: every fault is a `SpecError` that says what and where."""

import math
import sys
import warnings

import numpy as np
import pytest
import torch

import stlopt
from stlopt.stl import And, Const, Not, Predicate, Var, parse
from stlopt.stl.ast import MAX_DEPTH, Always, Interval
from stlopt.stl.printer import number
from stlopt.stl.transforms import depth, flatten, horizon, nnf


def _message(text, **kw):
    with pytest.raises(stlopt.SpecError) as info:
        parse(text, **kw)
    return str(info.value)


# ---------------------------------------------------------------- 1: division by zero
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0/0 > 0", "spec:1:2: division by zero: the divisor is the constant 0\n"
                    "  0/0 > 0\n   ^"),
        ("x/0 > 0", "spec:1:2: division by zero: the divisor is the constant 0\n"
                    "  x/0 > 0\n   ^"),
        ("x > y / -0.0", "spec:1:7: division by zero: the divisor is the constant 0\n"
                         "  x > y / -0.0\n        ^"),
        ("x/(1-1) > 0", "spec:1:2: division by zero: the divisor is (1 - 1), which is the "
                        "constant 0\n  x/(1-1) > 0\n   ^"),
        ("G[0,1] x / (2 * abs(3 - 3)) > 1",
         "spec:1:10: division by zero: the divisor is (2 * abs(3 - 3)), which is the constant 0"
         "\n  G[0,1] x / (2 * abs(3 - 3)) > 1\n           ^"),
    ],
)
def test_division_by_a_constant_zero(text, message):
    assert _message(text) == message


def test_division_by_zero_is_a_spec_error_in_robustness_too():
    tr = stlopt.Trace.from_arrays(dt=1.0, x=[1.0, 2.0])
    with pytest.raises(stlopt.SpecError, match="division by zero"):
        stlopt.robustness("0/0 > 0", tr)  # was ZeroDivisionError


def test_division_by_a_channel_or_a_nonzero_constant_parses():
    assert parse("x / (1 - 2) > 0") is not None
    assert parse("0 / x > 0") is not None
    assert parse("x / (y - y) > 0") is not None  # not constant: the evaluator reports it


# ---------------------------------------------------------------- 2: non-finite numbers
@pytest.mark.parametrize(
    ("text", "column", "reason"),
    [
        ("x > 1e309", 5, "the number 1e309 is too large: numbers must be finite "
                         "(at most about 1.8e308)"),
        ("x*1e309 > 0", 3, "the number 1e309 is too large"),
        ("x > -1e400", 6, "the number 1e400 is too large"),
        ("F[0, 1e309] x > 0", 6, "the number 1e309 is too large"),
        ("1e308*10 > x", 6, "the constant expression 1e+308 * 10 is inf: numbers must be "
                            "finite (at most about 1.8e308)"),
        ("x > 1e308 + 1e308", 11, "the constant expression 1e+308 + 1e+308 is inf"),
        ("x > -(1e200 * 1e200)", 13, "the constant expression 1e+200 * 1e+200 is inf"),
        ("x > 1e308 / 1e-10", 11, "the constant expression 1e+308 / 1e-10 is inf"),
        ("x > abs(-1e308 - 1e308)", 16, "the constant expression -1e+308 - 1e+308 is -inf"),
        ("x > 1e-400", 5, "the number 1e-400 is too small: it would read as 0"),
    ],
)
def test_non_finite_numbers_are_refused_at_their_position(text, column, reason):
    with pytest.raises(stlopt.SpecError) as info:
        parse(text)
    err = info.value
    assert (err.line, err.column) == (1, column)
    assert err.reason.startswith(reason), err.reason


def test_extreme_finite_numbers_still_parse_and_print():
    for text in ("x > 1.7976931348623157e+308", "x > 5e-324", "x > 0e999", "x > 1e308 * x"):
        f = parse(text)
        assert parse(str(f)) == f


def test_printer_refuses_non_finite_with_an_stlopt_error():
    with pytest.raises(stlopt.SpecError, match="non-finite number inf"):
        number(math.inf)
    with pytest.raises(stlopt.SpecError, match="non-finite"):
        str(Predicate(Var("x"), ">", Const(math.nan)))


def test_hand_built_non_finite_formula_is_refused_by_robustness():
    tr = stlopt.Trace.from_arrays(dt=1.0, x=[1.0, 2.0])
    with pytest.raises(stlopt.SpecError, match="the constant inf is not finite"):
        stlopt.robustness(Predicate(Var("x"), ">", Const(math.inf)), tr)
    with pytest.raises(stlopt.SpecError, match="not an interval"):
        stlopt.robustness(Always(Interval(0.0, math.inf), Predicate(Var("x"), ">", Const(0.0))),
                          tr)


# ---------------------------------------------------------------- 3: nesting depth
def _deep_texts(d):
    """Specifications of exactly ``d`` levels, one per way of nesting."""
    k = (d - 2) // 2
    return {
        "not": "!" * (d - 1) + "x > 0",
        "and-groups": "(" * (d - 1) + "x > 0" + " & x > 0)" * (d - 1),
        "or-and": "".join(f"x > 0 {'&' if i % 2 else '|'} (" for i in range(d - 1))
                  + "x > 0" + ")" * (d - 1),
        "always": "G[0,0.1] " * (d - 1) + "x > 0",
        "until-right": "x > 0 U[0,0.1] " * (d - 1) + "x > 0",
        "until-left": "(" * (d - 1) + "x > 0" + " U[0,0.1] x > 0)" * (d - 1),
        "release": "x > 0 R[0,0.1] " * (d - 1) + "x > 0",
        "implies": "x > 0 -> " * (d - 2) + "x > 0",
        "sum": "x" + " + x" * (d - 1) + " > 0",
        "minus": "-" * (d - 1) + "x > 0",
        "abs": "abs(" * (d - 1) + "x" + ")" * (d - 1) + " > 0",
        "mixed": "!G[0,0.1] " * k + "x" + " * 1" * (d - 1 - 2 * k) + " > 0",
        "chained": "!" * (d - 2) + "0 < x < 2",
        "definitions": "A1 := x > 0;" + "".join(f"A{i} := !A{i - 1};" for i in range(2, d + 1))
                       + f"A{d}",
    }


def _with_stack_used(frames, fn):
    """Run ``fn`` below ``frames`` extra Python frames (a deep caller)."""
    if frames == 0:
        return fn()
    return _with_stack_used(frames - 1, fn)


@pytest.mark.parametrize("kind", list(_deep_texts(MAX_DEPTH)))
def test_nesting_up_to_the_limit_works_everywhere(kind):
    text = _deep_texts(MAX_DEPTH)[kind]
    f = parse(text)
    assert depth(f) == MAX_DEPTH
    tr = stlopt.Trace.from_arrays(dt=0.1, x=np.linspace(0.1, 1.0, 120), bounds={"x": (0, 2)})
    trt = stlopt.Trace.from_arrays(dt=0.1, x=torch.linspace(0.1, 1.0, 120, dtype=torch.float64),
                                   bounds={"x": (0, 2)})

    def everything():
        assert parse(str(f)) == f
        assert hash(f) == hash(parse(text)) and repr(f)
        nnf(f), flatten(f), horizon(f)
        for metric in stlopt.METRICS:
            for trace in (tr, trt):
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        stlopt.robustness(f, trace, metric, at="all")
                        stlopt.robustness(f, trace, metric)
                except stlopt.EvaluationError as exc:  # avg refuses nested temporal operators
                    assert metric == "avg", exc
        stlopt.satisfied(f, tr)

    # with a third of Python's stack already in use by the caller: the limit leaves room
    _with_stack_used(sys.getrecursionlimit() // 3, everything)


@pytest.mark.parametrize("kind", list(_deep_texts(MAX_DEPTH)))
def test_one_level_past_the_limit_is_refused(kind):
    with pytest.raises(stlopt.SpecError) as info:
        parse(_deep_texts(MAX_DEPTH + 1)[kind])
    assert f"nesting deeper than {MAX_DEPTH} levels" in str(info.value)
    assert info.value.line is not None and info.value.column is not None


def test_nesting_error_points_at_the_first_operator_too_deep():
    text = "!" * 150 + "x > 0"
    assert _message(text).startswith(
        f"spec:1:{MAX_DEPTH + 1}: nesting deeper than {MAX_DEPTH} levels; every operator, "
        "comparison and abs() inside another is one level, a definition counts its levels "
        "where it is used\n  ...!!!")
    assert _message("x > " + "-" * 150 + "x").startswith(f"spec:1:{4 + MAX_DEPTH}: nesting")


@pytest.mark.parametrize(
    "text",
    [
        "!" * 1000 + "x > 0",
        "G[0,1] " * 5000 + "x > 0",
        "x" + " + x" * 3000 + " > 0",
        "x > " + "-" * 3000 + "x",
        "abs(" * 2000 + "x" + ")" * 2000 + " > 0",
        "(" * 1000 + "x > 0" + " & x > 0)" * 1000,
        "x > 0 -> " * 2000 + "x > 0",
    ],
)
def test_very_deep_nesting_is_a_spec_error_not_a_recursion_error(text):
    with pytest.raises(stlopt.SpecError, match=f"nesting deeper than {MAX_DEPTH} levels"):
        parse(text)


def test_redundant_parentheses_and_signs_cost_no_depth():
    assert parse("(" * 5000 + "x > 0" + ")" * 5000) == parse("x > 0")
    assert parse("(" * 3000 + "x" + ")" * 3000 + " > " + "+" * 3000 + "-" * 3000 + "1") == \
        parse("x > 1")  # 3000 minus signs on a number: even, so +1


def test_a_definition_counts_its_depth_where_it_is_used():
    deep = "A := " + "!" * 59 + "x > 0;\n"  # 60 levels
    text = deep + "B := " + "G[0,1] " * 50 + "A;\nA & B"
    msg = _message(text)
    assert msg.startswith(f"spec:2:356: nesting deeper than {MAX_DEPTH} levels: 'A' "
                          "(60 levels) is used 51 levels deep;"), msg
    assert depth(parse(deep + "B := " + "G[0,1] " * 39 + "A;\nA & B")) == 100


def test_a_deep_definition_is_refused_inside_its_body_with_its_name():
    text = "A := " + "!" * 90 + "x > 0;\n" + "G[0,1] " * 20 + "A"
    msg = _message(text)
    assert msg.startswith(f"spec:1:86: nesting deeper than {MAX_DEPTH} levels "
                          "(in definition 'A');"), msg


def test_a_long_chain_of_aliases_is_refused_cleanly():
    text = "A0 := x > 0;\n" + "".join(f"A{i} := A{i - 1};\n" for i in range(1, 400)) + "A399"
    assert _message(text).startswith(
        f"spec:{MAX_DEPTH + 201}:9: nesting deeper than {MAX_DEPTH} levels: definitions used "
        f"inside definitions (A399 -> A398 -> A397 -> ...) more than {MAX_DEPTH} deep")


def test_deep_formulas_built_in_code_are_refused_not_overflowed():
    f = Predicate(Var("x"), ">", Const(0.0))
    for _ in range(5000):
        f = Not(f)
    assert depth(f) == 5001
    tr = stlopt.Trace.from_arrays(dt=1.0, x=[1.0, 2.0])
    with pytest.raises(stlopt.SpecError, match=r"nests 5001 levels deep, deeper than 100"):
        stlopt.robustness(f, tr)
    with pytest.raises(stlopt.SpecError, match="cannot print a formula nested 5001 levels"):
        str(f)
    with pytest.raises(stlopt.SpecError, match=r"^in definition 'D': the formula nests 5001"):
        parse("F[0,1] D", defs={"D": f})
    shallow = Not(Not(Predicate(Var("x"), ">", Const(0.0))))
    with pytest.raises(stlopt.SpecError, match=r"'D' \(3 levels\) is used 99 levels deep"):
        parse("!" * 99 + "D", defs={"D": shallow})


def test_depth_counts_shared_subformulas_once():
    f = Predicate(Var("x"), ">", Const(0.0))
    for _ in range(60):
        f = And((f, f))  # 2^60 paths, 61 distinct nodes
    assert depth(f) == 61


# ---------------------------------------------------------------- 4: input types
@pytest.mark.parametrize(
    ("value", "message"),
    [
        (None, "parse() takes specification text (str or UTF-8 bytes) or a Formula, got "
               "NoneType"),
        (3, "parse() takes specification text (str or UTF-8 bytes) or a Formula, got int"),
        (["x > 0"], "parse() takes specification text (str or UTF-8 bytes) or a Formula, got "
                    "list"),
        (Var("x"), "parse() takes a formula; 'x' is an arithmetic expression (Var): compare "
                   "it, e.g. '... > 0'"),
        (Not(Var("x")), "malformed Formula: Var(name='x') stands where a formula node belongs"),
        (And(()), "malformed Formula: And needs a non-empty tuple of children, got ()"),
        (Predicate(Var("x"), "=", Const(0.0)),
         "malformed Formula: Predicate has the operator '=', not one of >, >=, <, <="),
    ],
)
def test_parse_refuses_what_is_not_a_specification(value, message):
    assert _message(value) == message


def test_robustness_of_none_is_a_spec_error():
    tr = stlopt.Trace.from_arrays(dt=1.0, x=[1.0, 2.0])
    with pytest.raises(stlopt.SpecError, match="got NoneType"):
        stlopt.robustness(None, tr)


def test_bytes_are_utf8():
    assert parse(b"x > 0 # caf\xc3\xa9") == parse("x > 0")
    assert parse(bytearray(b"\xef\xbb\xbfx > 0")) == parse("x > 0")  # a byte-order mark
    assert parse("\ufeffx > 0") == parse("x > 0")
    assert _message(b"x > 0 &\ny > \xff1") == (
        "spec:2:5: the specification is not UTF-8 text: byte 0xff cannot be decoded (a binary "
        "file?)\n  y > ?1\n      ^")


def test_defs_must_be_a_mapping_of_text_or_formulas():
    assert _message("A", defs=["A"]) == "defs= takes a mapping of names to definitions, got list"
    assert _message("x > 0 & A", defs={"A": 3}) == (
        "spec:1:9: defs['A'] must be specification text or a Formula, got int\n"
        "  x > 0 & A\n          ^")
    assert _message(parse("x > 0"), defs={"A": "y > 0"}) == (
        "defs= only applies when parsing text, not to a Formula")


# ---------------------------------------------------------------- 5: ASCII only
@pytest.mark.parametrize(
    ("text", "column", "char"),
    [
        ("x > \u0663", 5, "'\u0663' (U+0663)"),  # ARABIC-INDIC DIGIT THREE: was read as 3
        ("x > 1\u0663", 6, "'\u0663' (U+0663)"),
        ("x > \uff13", 5, "'\uff13' (U+FF13)"),  # FULLWIDTH DIGIT THREE
        ("x > 0 & G[0, \u0661] y > 0", 14, "'\u0661' (U+0661)"),
        ("\u00e9 > 0", 1, "'\u00e9' (U+00E9)"),
        ("x\u00e9 > 0", 2, "'\u00e9' (U+00E9)"),
        ("x \u2264 1", 3, "'\u2264' (U+2264)"),
        ("x > 0\u00a0& y > 0", 6, "'\\xa0' (U+00A0)"),
    ],
)
def test_numbers_and_names_are_ascii(text, column, char):
    with pytest.raises(stlopt.SpecError) as info:
        parse(text)
    assert info.value.column == column
    assert info.value.reason == (f"unexpected character {char}: outside comments a "
                                 "specification is ASCII: names are letters, digits and _, "
                                 "numbers are 0-9")


def test_comments_may_hold_any_text():
    assert parse("x > 0.6  # r\u00e9gion A: 0,6 \u2264 x, \u0663 \u4e2d\u6587") == parse("x > 0.6")


# ---------------------------------------------------------------- 6: binary content
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x > 0\x00", "spec:1:6: the specification contains a NUL byte; is it a binary file?"
                      "\n  x > 0?\n       ^"),
        ("x > 0 # \x00 in a comment", "spec:1:9: the specification contains a NUL byte; is it "
                                      "a binary file?\n  x > 0 # ? in a comment\n          ^"),
        ("x > 0 &\n\x1b[2Jy > 0", "spec:2:1: the specification contains the control character "
                                  "U+001B; is it a binary file?\n  ?[2Jy > 0\n  ^"),
        ("x > 0 & y\udcff > 0", "spec:1:10: the specification contains an undecodable byte "
                                "0xff (not UTF-8?); is it a binary file?\n  x > 0 & y? > 0\n"
                                "           ^"),
        ("x > \ufffd0", "spec:1:5: the specification contains U+FFFD, the mark a decoder leaves "
                        "for bytes that are not UTF-8; is it a binary file?\n  x > ?0\n      ^"),
        ("x > 0\x85", "spec:1:6: the specification contains the control character U+0085; is it "
                      "a binary file?\n  x > 0?\n       ^"),
    ],
)
def test_binary_content_is_refused_cleanly(text, message):
    msg = _message(text)
    assert msg == message
    msg.encode("utf-8")  # printable anywhere: no surrogates


def test_a_binary_file_read_every_way_gives_a_clean_error():
    data = bytes(range(256)) * 4
    for text in (data, data.decode("latin-1"), data.decode("utf-8", "replace"),
                 data.decode("utf-8", "surrogateescape")):
        with pytest.raises(stlopt.SpecError) as info:
            parse(text)
        msg = str(info.value)
        msg.encode("utf-8")
        assert "binary file?" in msg
        assert all(c == "\n" or c.isprintable() for c in msg), msg


def test_caret_lines_are_counted_as_the_parser_counts_them():
    # a form feed is white space to the grammar but a line break to str.splitlines()
    err = _message("x > 0 &\x0c y > 0 &\n z >")
    assert err.endswith("\n   z >\n      ^"), err
    # a tab shows as one space, so the caret stays under its column; CRLF files too
    assert _message("x >\t$ 1") == ("spec:1:5: unexpected character '$'\n  x > $ 1\n      ^")
    assert _message("x > 0 &\r\ny $ 1\r\n").endswith("\n  y $ 1\n    ^")
