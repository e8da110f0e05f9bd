"""`branches`: the choices by which a formula holds, each a formula of its own, and the
space robustness of the whole as the greatest of theirs."""

import numpy as np

import stlopt
from stlopt.stl import parse
from stlopt.stl.transforms import branches
from stlopt.trace import Trace


def test_a_choice_under_and_and_f_is_split_and_others_are_not():
    f = parse("(F[0, 2] x > 1 | F[0, 2] y > 1) & F[1, 3] x < 0")
    assert [str(b) for b in branches(f)] == ["F[0, 2] x > 1 & F[1, 3] x < 0",
                                             "F[0, 2] y > 1 & F[1, 3] x < 0"]
    # F distributes over |
    assert [str(b) for b in branches(parse("F[0, 2] (x > 1 | y > 1)"))] == [
        "F[0, 2] x > 1", "F[0, 2] y > 1"]
    # under G the choice may differ at each time: no split
    g = parse("G[0, 2] (x > 1 | y > 1)")
    assert branches(g) == [g]
    # a negated conjunction is a choice (negation normal form)
    assert [str(b) for b in branches(parse("!(x > 1 & y > 1)"))] == ["x <= 1", "y <= 1"]
    # more choices than the limit: the formula whole
    many = parse(" & ".join(f"(F[0, 1] x > {i} | F[0, 1] y > {i})" for i in range(4)))
    assert len(branches(many, limit=16)) == 16 and branches(many) == [many]


def test_the_whole_is_the_greatest_branch_under_space_robustness():
    f = parse("(F[0, 2] G[0, 1] x > 0.5 | F[0, 2] G[0, 1] y > 0.5) & F[1, 3] (x < 0 | y < 0)"
              " & G[0, 3] x < 2")
    rng = np.random.default_rng(0)
    tr = Trace.from_arrays(dt=0.25, x=rng.normal(size=(50, 17)), y=rng.normal(size=(50, 17)))
    parts = branches(f)
    assert len(parts) == 4
    whole = np.asarray(stlopt.robustness(f, tr, "space"))
    each = np.stack([np.asarray(stlopt.robustness(b, tr, "space")) for b in parts])
    np.testing.assert_allclose(whole, each.max(axis=0), rtol=0, atol=1e-12)
