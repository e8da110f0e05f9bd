import random

import numpy as np

import stlopt
from stlopt.properties import audit, format_table
from stlopt.properties.audit import check_shadow, check_smooth, check_sound


def rngs(seed=0):
    return random.Random(seed), np.random.default_rng(seed)


def test_planted_lse_unsoundness_is_found():
    # docs/semantics.md section 5.3: OR(-0.1, -0.1) at k = 1 is +0.5931 although both
    # disjuncts are false
    tr = stlopt.Trace.from_arrays(dt=1.0, a=[-0.1], b=[-0.1])
    assert stlopt.robustness("a > 0 | b > 0", tr, "lse", k=1) > 0.59
    cell = check_sound("lse", 60, *rngs())
    assert not cell.verdict and cell.counterexamples > 0
    assert "positive on a violating trace" in cell.note and cell.worst


def test_planted_agm_discontinuity_is_found():
    # AGM's AND switches branch at 0: AND(eps, 0.5) ~ sqrt(1.5)-1 but AND(-eps, 0.5) ~ 0
    eps = 1e-9
    up = stlopt.Trace.from_arrays(dt=1.0, a=[eps], b=[0.5])
    down = stlopt.Trace.from_arrays(dt=1.0, a=[-eps], b=[0.5])
    gap = (stlopt.robustness("a > 0 & b > 0", up, "agm", scale=1.0)
           - stlopt.robustness("a > 0 & b > 0", down, "agm", scale=1.0))
    assert gap > 0.1
    cell = check_smooth("agm", 60, *rngs())
    assert not cell.verdict and "the value jumps" in cell.worst


def test_space_sound_and_scale_invariant_and_not_shadow_lifting():
    cells = {c.prop: c for c in audit(("space",), samples=60, seed=1,
                                      properties=("sound", "scale_invariant", "shadow_lifting"))}
    assert cells["sound"].verdict and cells["sound"].counterexamples == 0
    assert cells["sound"].tried >= 60
    assert cells["scale_invariant"].verdict and cells["scale_invariant"].tried == 60
    assert not cells["shadow_lifting"].verdict  # min ignores a raised non-minimal conjunct
    assert all(c.claimed == c.verdict for c in cells.values())


def test_lse_is_shadow_lifting_by_this_definition():
    # every argument of a log-sum-exp moves it: a measured disagreement with the paper
    cell = check_shadow("lse", 40, *rngs())
    assert cell.verdict and cell.counterexamples == 0


def test_table_marks_disagreements():
    cells = audit(("lse",), samples=20, properties=("scale_invariant",))
    text = format_table(cells, "md")
    assert "no / yes (!)" in text  # LSE is not scale-invariant for a fixed k
    assert format_table(cells, "json").startswith("[")


def test_avg_convergence_is_not_measured_and_says_so():
    """Before: avg's "converges" was set to False without a single trial and printed as
    a measured "no / no [0/0]"."""
    (cell,) = audit(("avg",), samples=20, properties=("converges",))
    assert cell.verdict is None and cell.tried == 0 and "not measured" in cell.note
    assert "n/a / no [0/0]" in format_table([cell], "md")
    assert "(!)" not in format_table([cell], "md").splitlines()[2]
