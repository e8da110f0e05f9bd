"""stlopt formulas as RTAMT text and RTAMT's discrete-time offline signal: the one
driver of the differential tests against RTAMT (future-time in
tests/semantics/test_rtamt.py, past-time in tests/stl/test_past_time.py).

Intervals go over in samples (RTAMT runs at period 1). RTAMT has no bounded release
and no trigger, so they go over as the duals of until and since; ``sprev`` (strong
previous) as ``not prev not``."""

from __future__ import annotations

import numpy as np

from stlopt.properties.generate import CHANNELS
from stlopt.stl.ast import (
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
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

_WORDS = {Once: "once", Historically: "historically", Eventually: "eventually",
          Always: "always"}


def _expr(e) -> str:
    if isinstance(e, Var):
        return e.name
    if isinstance(e, Const):
        return f"({e.value!r})" if e.value >= 0 else f"(0 - {-e.value!r})"
    if isinstance(e, Neg):
        return f"(0 - {_expr(e.operand)})"
    if isinstance(e, Abs):
        return f"abs({_expr(e.operand)})"
    assert isinstance(e, BinOp)
    return f"({_expr(e.left)} {e.op} {_expr(e.right)})"


def to_rtamt(f: Formula, dt: float) -> str:
    def iv(i: Interval) -> str:
        return f"[{round(i.a / dt)}:{round(i.b / dt)}]"

    r = lambda g: to_rtamt(g, dt)  # noqa: E731
    if isinstance(f, Predicate):
        return f"({_expr(f.lhs)} {f.op} {_expr(f.rhs)})"
    if isinstance(f, Not):
        return f"(not {r(f.child)})"
    if isinstance(f, (And, Or)):
        sep = " and " if isinstance(f, And) else " or "
        return "(" + sep.join(r(c) for c in f.children) + ")"
    if isinstance(f, Prev):
        return f"(prev {r(f.child)})" if f.weak else f"(not (prev (not {r(f.child)})))"
    if type(f) in _WORDS:
        return f"({_WORDS[type(f)]}{iv(f.interval)} {r(f.child)})"
    if isinstance(f, (Release, Trigger)):  # the duals of until and since
        word = "until" if isinstance(f, Release) else "since"
        return f"(not ((not {r(f.left)}) {word}{iv(f.interval)} (not {r(f.right)})))"
    assert isinstance(f, (Since, Until)), type(f)
    word = "since" if isinstance(f, Since) else "until"
    return f"({r(f.left)} {word}{iv(f.interval)} {r(f.right)})"


def rtamt_signal(f: Formula, data: dict, dt: float) -> np.ndarray:
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for c in CHANNELS:
        spec.declare_var(c, "float")
    spec.spec = to_rtamt(f, dt)
    spec.parse()
    T = len(next(iter(data.values())))
    result = spec.evaluate({"time": list(range(T)), **{c: list(v) for c, v in data.items()}})
    return np.array([v for _, v in result], dtype=float)
