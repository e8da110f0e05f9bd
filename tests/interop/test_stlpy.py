"""stlpy's formulas in stlopt: the same space robustness as stlpy's own, on random formulas
and traces, on stlpy's benchmark specifications, and back through `to_stlpy`."""

import numpy as np
import pytest

import stlopt
from stlopt.interop.stlpy import InteropError, from_stlpy, to_stlpy
from stlopt.stl import ast as A
from stlopt.stl.transforms import horizon

stl = pytest.importorskip("stlpy.STL", reason="stlpy is not installed (pip install "
                          "'stlopt[stlpy]'): the differential test against it is skipped")
bench = pytest.importorskip("stlpy.benchmarks", reason="stlpy is not installed")

D = 3
NAMES = ("p", "q", "r")


def random_stlpy(rng: np.random.Generator, depth: int):
    """A random stlpy formula over a 3-row signal: every constructor stlpy has."""
    if depth == 0 or rng.random() < 0.25:
        if rng.random() < 0.2:
            c, w = rng.normal(size=2)
            i = int(rng.integers(D))
            return stl.NonlinearPredicate(lambda y: w * y[i] ** 2 - abs(y[(i + 1) % D]) + c, D)
        a = np.zeros(D)
        k = rng.integers(1, D + 1)
        a[rng.choice(D, size=k, replace=False)] = rng.choice([1.0, -1.0, 0.5, -2.0], size=k)
        p = stl.LinearPredicate(a, rng.normal())
        return p.negation() if rng.random() < 0.3 else p
    op = rng.integers(5)
    left = random_stlpy(rng, depth - 1)
    t1 = int(rng.integers(0, 3))
    t2 = t1 + int(rng.integers(0, 4))
    if op == 0:
        return left & random_stlpy(rng, depth - 1)
    if op == 1:
        return left | random_stlpy(rng, depth - 1)
    if op == 2:
        return left.always(t1, t2)
    if op == 3:
        return left.eventually(t1, t2)
    return left.until(random_stlpy(rng, depth - 1), t1, t2)


def stlpy_horizon(f) -> int:
    if f.is_predicate():
        return 0
    return max(t + stlpy_horizon(s) for s, t in zip(f.subformula_list, f.timesteps,
                                                    strict=True))


def trace_of(y: np.ndarray, dt: float = 1.0, names=NAMES) -> stlopt.Trace:
    return stlopt.Trace.from_arrays(dt=dt, **{n: y[i] for i, n in enumerate(names)})


def check_same(spec, rng, *, names=None, dt=1.0, simplify=False, n=5):
    f = from_stlpy(spec, names, dt=dt)
    if simplify:
        spec.simplify()
    # stlopt's horizon of an until is b + the larger of its sides' (stlpy's reads phi one
    # step less), so the trace covers stlopt's
    assert horizon(f) >= stlpy_horizon(spec) * dt - 1e-9
    H = round(horizon(f) / dt)
    for _ in range(n):
        y = rng.normal(scale=3.0, size=(spec.d, H + 1 + int(rng.integers(0, 3))))
        want = float(spec.robustness(y, 0)[0])
        got = float(stlopt.robustness(f, trace_of(y, dt, names or
                                                  [f"y{i}" for i in range(spec.d)])))
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(300))
def test_random_formulas_match_stlpy_robustness(seed):
    rng = np.random.default_rng(seed)
    check_same(random_stlpy(rng, 3), rng, names=NAMES)


@pytest.mark.parametrize("seed", range(40))
def test_simplified_trees_translate_to_the_same_robustness(seed):
    # simplify() merges nested nodes and their step offsets: the run grouping reads them back
    rng = np.random.default_rng(1000 + seed)
    spec = random_stlpy(rng, 3)
    if isinstance(spec, stl.STLTree):
        spec.simplify()
    check_same(spec, rng, names=NAMES)


def scenarios():
    return {
        "reach-avoid": bench.ReachAvoid((7, 8, 8, 9), (3, 5, 4, 6), 10),
        "either-or": bench.EitherOr((7, 8, 8, 9), (1, 2, 6, 7), (7, 8, 4.5, 5.5), (3, 5, 4, 6),
                                    20, 5),
        "narrow-passage": bench.NarrowPassage(25),
        "multitarget": bench.RandomMultitarget(1, 5, 2, 25, seed=0),
        "door-puzzle": bench.DoorPuzzle(25, 2),
        "stepping-stones": bench.SteppingStones(15, 15, seed=1),
        "nonlinear-reach-avoid": bench.NonlinearReachAvoid((7.5, 8.5), 0.75, (3.5, 5), 1.5, 15),
    }


@pytest.mark.parametrize("name", list(scenarios()))
@pytest.mark.parametrize("simplify", [False, True])
def test_benchmark_specifications_match(name, simplify):
    rng = np.random.default_rng(7)
    spec = scenarios()[name].GetSpecification()
    spec_copy = scenarios()[name].GetSpecification()
    f = from_stlpy(spec)
    if simplify and isinstance(spec_copy, stl.STLTree):
        spec_copy.simplify()
        f = from_stlpy(spec_copy)
    H = round(horizon(f))
    for _ in range(4):
        # positions around the scenario's field, so that both signs of robustness occur
        y = rng.uniform(0, 12, size=(spec.d, H + 1))
        want = float(spec_copy.robustness(y, 0)[0])
        got = float(stlopt.robustness(f, trace_of(y, names=[f"y{i}" for i in range(spec.d)])))
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_reach_avoid_by_hand():
    # goal x in [7, 8], y in [8, 9]; obstacle x in [3, 5], y in [4, 6]; T = 10
    spec = bench.ReachAvoid((7, 8, 8, 9), (3, 5, 4, 6), 10).GetSpecification()
    f = from_stlpy(spec, ["x", "y", "vx", "vy", "ux", "uy"])
    assert f == stlopt.parse("G[0, 10] (((x >= 5 | x <= 3) | y >= 6) | y <= 4) & "
                             "F[0, 10] (((x >= 7 & x <= 8) & y >= 8) & y <= 9)")
    y = np.zeros((6, 11))
    y[0] = np.linspace(1, 7.6, 11)
    y[1] = np.linspace(2, 8.7, 11)
    # F goal: only the last sample (7.6, 8.7) is inside, margins 0.6, 0.4, 0.7, 0.3 -> 0.3
    want = float(spec.robustness(y, 0)[0])
    tr = stlopt.Trace.from_arrays(dt=1.0, x=y[0], y=y[1], vx=y[2], vy=y[3], ux=y[4], uy=y[5])
    assert float(stlopt.robustness(f, tr)) == pytest.approx(want)
    assert float(stlopt.robustness(f.children[1], tr)) == pytest.approx(0.3)


def test_until_from_step_zero_is_one_until_node():
    a = stl.LinearPredicate([1.0, 0.0], 1.0)
    b = stl.LinearPredicate([0.0, 1.0], 2.0)
    f = from_stlpy(a.until(b, 0, 4), ["u", "v"])
    assert f == A.Until(A.Interval(0.0, 4.0), stlopt.parse("u >= 1"), stlopt.parse("v >= 2"))
    # from step 2 on, stlpy's left side starts at 2: kept as its conjunctions, not a U
    g = from_stlpy(a.until(b, 2, 4), ["u", "v"])
    assert not isinstance(g, A.Until)
    check_same(a.until(b, 2, 4), np.random.default_rng(0), names=["u", "v"])


def test_dt_scales_steps_to_seconds():
    p = stl.LinearPredicate([1.0], 0.5)
    f = from_stlpy(p.eventually(2, 5).always(0, 3), ["x"], dt=0.1)
    assert f == stlopt.parse("G[0, 0.3] F[0.2, 0.5] x >= 0.5")
    check_same(p.eventually(2, 5).always(0, 3), np.random.default_rng(3), names=["x"], dt=0.1)


def test_nonlinear_predicate_is_traced_into_an_expression():
    circle = bench.common.inside_circle_formula((1.0, 2.0), 0.5, 0, 1, 2)
    f = from_stlpy(circle.negation(), ["x", "y"])
    assert f == stlopt.parse("-(0.25 - (x - 1) * (x - 1) - (y - 2) * (y - 2)) >= 0")


def test_untranslatable_nodes_are_named():
    sq = stl.NonlinearPredicate(lambda y: np.sqrt(y[0]), 1, name="root")
    with pytest.raises(InteropError, match=r"spec\.subformula_list\[1\] \(NonlinearPredicate "
                                           r"'root'\).*operation"):
        from_stlpy(stl.LinearPredicate([1.0], 0.0) & sq)
    branch = stl.NonlinearPredicate(lambda y: y[0] if y[0] > 0 else -y[0], 1)
    with pytest.raises(InteropError, match="NonlinearPredicate"):
        from_stlpy(branch.always(0, 2))

    other = stl.STLFormula.__new__(type("Custom", (stl.STLFormula,), {
        k: (lambda *a: None) for k in stl.STLFormula.__abstractmethods__}))
    other.d, other.name = 1, "mine"
    with pytest.raises(InteropError, match=r"spec\.subformula_list\[0\] \(Custom 'mine'\): "
                                           "stlopt cannot translate"):
        from_stlpy(stl.STLTree([other], "and", [0]))
    with pytest.raises(InteropError, match="expected an stlpy formula"):
        from_stlpy("G[0, 1] x > 0")
    with pytest.raises(InteropError, match="2 rows, 1 names"):
        from_stlpy(stl.LinearPredicate([1.0, 1.0], 0.0), ["x"])
    with pytest.raises(InteropError, match="dt"):
        from_stlpy(stl.LinearPredicate([1.0], 0.0), dt=0)


def random_stlopt(rng: np.random.Generator, depth: int) -> str:
    if depth == 0 or rng.random() < 0.25:
        ch = rng.choice(NAMES)
        if rng.random() < 0.2:
            return f"{ch} * {rng.choice(NAMES)} - abs({ch}) > {rng.normal():.3f}"
        other = rng.choice(NAMES)
        return f"{rng.normal():.3f} * {ch} + {other} / 2 {rng.choice(['>', '<', '>=', '<='])} " \
               f"{rng.normal():.3f}"
    a = int(rng.integers(0, 3))
    b = a + int(rng.integers(0, 3))
    left = random_stlopt(rng, depth - 1)
    op = rng.integers(6)
    if op == 0:
        return f"({left}) & ({random_stlopt(rng, depth - 1)})"
    if op == 1:
        return f"({left}) | ({random_stlopt(rng, depth - 1)})"
    if op == 2:
        return f"!({left})"
    if op == 3:
        return f"G[{a}, {b}] ({left})"
    if op == 4:
        return f"F[{a}, {b}] ({left})"
    return f"({left}) U[0, {b}] ({random_stlopt(rng, depth - 1)})"


@pytest.mark.parametrize("seed", range(100))
def test_to_stlpy_keeps_space_robustness(seed):
    rng = np.random.default_rng(seed)
    f = stlopt.parse(random_stlopt(rng, 3))
    spec = to_stlpy(f, NAMES)
    H = round(horizon(f))
    y = rng.normal(size=(3, H + 2))
    want = float(stlopt.robustness(f, trace_of(y)))
    assert float(spec.robustness(y, 0)[0]) == pytest.approx(want, rel=1e-12, abs=1e-12)
    # and back: the same robustness again
    assert float(stlopt.robustness(from_stlpy(spec, NAMES), trace_of(y))) == \
        pytest.approx(want, rel=1e-12, abs=1e-12)


def test_to_stlpy_linear_predicates_are_linear():
    spec = to_stlpy("2 * x - y / 4 + 1 < 3", ["x", "y"])
    assert isinstance(spec, stl.LinearPredicate)
    # robustness 3 - (2x - y/4 + 1) = -2x + y/4 + 2 = a.y - b
    assert spec.a.ravel().tolist() == [-2.0, 0.25]
    assert spec.b.tolist() == [-2.0]


def test_to_stlpy_refuses_what_stlpy_lacks():
    with pytest.raises(InteropError, match="only R\\[0, b\\]"):
        to_stlpy("x > 0 R[1, 2] y > 0")
    with pytest.raises(InteropError, match="only U\\[0, b\\]"):
        to_stlpy("x > 0 U[1, 2] y > 0")
    with pytest.raises(InteropError, match="whole steps"):
        to_stlpy("F[0, 0.5] x > 0")
    with pytest.raises(InteropError, match="reads y"):
        to_stlpy("F[0, 1] x > y", ["x"])
