"""Dense-time space robustness (`stlopt.semantics.dense`) on channels with their own stamps.

Hand-computed values for both readings, then two differential tests against the discrete
evaluator on a fine uniform grid (a brute-force reference that shares no code with the
dense recursion):

- ``hold``: with every stamp and interval bound on a binary grid of step q (exact in
  float), the step functions' breakpoints all lie on the grid of step q/2, where the
  sampled evaluation is exact: the values must be equal.
- ``linear``: every robustness signal of an affine formula is L-Lipschitz when its
  predicates are, and each temporal operator's window max on a grid of step h misses the
  continuous sup by at most L h / 2, so the grid value is within ``n_temporal * L * h / 2``
  of the exact one; the test checks that bound at every grid point for h down to 1/1024 s,
  so the reference converges to the dense value.
"""

from __future__ import annotations

import random
import re

import numpy as np
import pytest

import stlopt
from stlopt.errors import EvaluationError, HorizonError, UnknownChannelError
from stlopt.semantics.dense import dense_robustness, dense_signal
from stlopt.stl.transforms import horizon

Q = 0.125  # interval bounds and (hold) stamps are multiples of Q: exact binary fractions


# ------------------------------------------------------------------ hand-computed
def test_hold_values_by_hand():
    # x is 1 on [0, .3), -2 on [.3, 1), 3 on [1, 1.7), 0 on [1.7, 2.5]
    ch = {"x": (np.array([0, 0.3, 1.0, 1.7]), np.array([1.0, -2, 3, 0]))}
    f = stlopt.parse("F[0,1] x > 0")
    assert dense_robustness(f, ch, end=2.5) == 3.0  # [0, 1] meets the step at 1.0
    assert dense_robustness(f, ch, end=2.5, at=0.7) == 3.0
    assert dense_robustness(f, ch, end=2.5, at=1.5) == 3.0  # [1.5, 2.5]: 3 then 0
    assert dense_robustness(f, ch, end=2.5, at=0.69) == 3.0  # [0.69, 1.69] holds -2 and 3
    g = dense_signal(stlopt.parse("G[0,1] x > 0"), ch, end=2.5)
    assert g.end == 1.5
    # G[0,1]: -2 while the window holds [.3, 1); from t = 1 on, [1, 2] holds 3 and 0
    times = np.array([0, 0.29, 0.3, 0.69, 0.7, 0.99, 1.0, 1.5])
    np.testing.assert_array_equal(g.at(times), [-2, -2, -2, -2, -2, -2, 0, 0])
    # a window that starts exactly where a step ends no longer sees it (right-continuous)
    h = dense_signal(stlopt.parse("F[0.3,0.5] x < 0"), ch, end=2.5)  # -x: -1, 2, -3, 0
    np.testing.assert_array_equal(h.at(np.array([0.0, 0.5, 0.69, 0.7, 1.0])),
                                  [2, 2, 2, -3, -3])


def test_linear_values_by_hand():
    ch = {"x": (np.array([0.0, 1, 2]), np.array([0.0, 2, 0]))}  # a tent, peak 2 at t = 1
    r = lambda text, **kw: dense_robustness(stlopt.parse(text), ch,  # noqa: E731
                                            interpolation="linear", **kw)
    assert r("F[0,0.5] x > 1") == 0.0  # x(0.5) = 1
    assert r("G[0.5,1.5] x > 0") == 1.0  # the ends of the window, 1 and 1
    assert r("F[0,2] x > 1") == 1.0  # the window spans the whole log: the vertex counts
    assert r("F[0.25,1.75] x > 1") == 1.0
    assert r("F[0,0.5] x > 1", at=0.75) == 1.0  # the peak is inside [0.75, 1.25]
    assert r("G[0,0.5] x > 1", at=0.75) == pytest.approx(0.5)  # min at 0.75: 1.5 - 1
    assert r("abs(x - 1) < 0.5", at=0.5) == 0.5
    # two channels on their own stamps: y - x crosses zero at t = 2/3
    ch2 = {"x": (np.array([0.0, 1, 2]), np.array([0.0, 2, 0])),
           "y": (np.array([0.0, 0.5, 2.0]), np.array([1.0, 1, 1]))}
    sig = dense_signal(stlopt.parse("x > y | y > x + 0.5"), ch2, interpolation="linear")
    # max(x - y, y - x - 0.5): at t = 1/2 both are 0 (x - y = 0 there, y - x - .5 = -.5)
    assert sig.at(0.5) == pytest.approx(0.0, abs=1e-12)
    v = sig.at(np.linspace(0, 2, 81))
    xv, yv = np.interp(np.linspace(0, 2, 81), *ch2["x"]), 1.0
    np.testing.assert_allclose(v, np.maximum(xv - yv, yv - xv - 0.5), atol=1e-12)


def test_hold_uses_log_end_and_channel_rates():
    # y is sampled at 4 Hz, x at 2 Hz: x > y with each held
    ch = {"x": (np.array([0.0, 0.5, 1.0]), np.array([1.0, 3, 2])),
          "y": (np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.25]), np.array([0.0, 2, 2, 4, 1, 1]))}
    sig = dense_signal(stlopt.parse("x > y"), ch)
    assert sig.end == 1.25  # the log ends at its last stamp on any channel
    np.testing.assert_array_equal(sig.at(np.array([0, 0.25, 0.5, 0.75, 1.0, 1.25])),
                                  [1, -1, 1, -1, 1, 1])
    assert dense_robustness(stlopt.parse("G[0,1.25] x > y"), ch) == -1.0


# ------------------------------------------------------------------ random formulas
_PREDICATES = ["x > {c}", "y < {c}", "x - y >= {c}", "abs(x - y) < {c}", "2 * x + y > {c}",
               "-x <= {c}", "x + 0.5 * y < {c}"]
_LIPSCHITZ = 3.0  # no predicate has channel coefficients summing to more than 3


def _random_formula(rng: random.Random, depth: int) -> str:
    if depth == 0 or rng.random() < 0.25:
        return "(" + rng.choice(_PREDICATES).format(c=round(rng.uniform(-1.5, 1.5), 2)) + ")"
    kind = rng.choice(["!", "&", "|", "G", "F", "G", "F"])
    if kind == "!":
        return f"!{_random_formula(rng, depth - 1)}"
    if kind in "&|":
        kids = [_random_formula(rng, depth - 1) for _ in range(rng.randint(2, 3))]
        return "(" + f" {kind} ".join(kids) + ")"
    a = rng.randint(0, 3)
    b = a + rng.randint(0, 3)
    return f"({kind}[{a * Q},{b * Q}] {_random_formula(rng, depth - 1)})"


def _temporal_count(text: str) -> int:
    return text.count("G[") + text.count("F[")


def _grid_signal(f, grid: np.ndarray, values: dict[str, np.ndarray], h: float) -> np.ndarray:
    trace = stlopt.Trace.from_arrays(dt=h, **values)
    return np.asarray(stlopt.robustness(f, trace, "space", at="all").values)[: grid.size]


@pytest.mark.parametrize("seed", range(4))
def test_hold_equals_grid_evaluation(seed):
    rng = random.Random(seed)
    nrng = np.random.default_rng(seed)
    n = 40
    for _ in range(25):
        text = _random_formula(rng, 3)
        f = stlopt.parse(text)
        ch = {}
        for name in ("x", "y"):
            idx = np.sort(nrng.choice(np.arange(1, n), size=int(nrng.integers(3, 25)),
                                      replace=False))
            start = int(nrng.integers(0, 3))
            idx = np.concatenate([[start], idx[idx > start]])
            ch[name] = (idx * Q, np.round(nrng.normal(0, 1, idx.size), 1))
        end = n * Q
        sig = dense_signal(f, ch, end=end)
        h = Q / 2
        lo = max(t[0] for t, _ in ch.values())
        grid = lo + h * np.arange(round((end - lo) / h) + 1)
        values = {k: v[np.searchsorted(t, grid, side="right") - 1] for k, (t, v) in ch.items()}
        ref = _grid_signal(f, grid, values, h)
        keep = grid <= end - horizon(f)
        assert keep.any()
        np.testing.assert_allclose(sig.at(grid[keep]), ref[keep], rtol=0, atol=1e-12,
                                   err_msg=text)


@pytest.mark.parametrize("seed", range(3))
def test_linear_within_grid_error_and_converges(seed):
    rng = random.Random(100 + seed)
    nrng = np.random.default_rng(100 + seed)
    checked = 0
    for _ in range(15):
        text = _random_formula(rng, 3)
        f = stlopt.parse(text)
        ch = {}
        for name in ("x", "y"):  # irregular stamps, not on any grid
            t = np.concatenate([[nrng.uniform(0, 0.1)],
                                np.sort(nrng.uniform(0.1, 4.9, int(nrng.integers(4, 30)))),
                                [nrng.uniform(4.9, 5.0)]])
            ch[name] = (t, nrng.normal(0, 1, t.size))
        slope = max(np.abs(np.diff(v) / np.diff(t)).max() for t, v in ch.values())
        sig = dense_signal(f, ch, interpolation="linear")
        lo = max(t[0] for t, _ in ch.values())
        hi = min(t[-1] for t, _ in ch.values())
        errors = []
        for k in (3, 5, 7, 10):
            h = Q / 2 ** k
            grid = lo + h * np.arange(int(np.floor((hi - lo) / h)) + 1)
            values = {c: np.interp(grid, t, v) for c, (t, v) in ch.items()}
            ref = _grid_signal(f, grid, values, h)
            keep = grid <= hi - horizon(f)
            err = np.abs(sig.at(grid[keep]) - ref[keep])
            bound = _temporal_count(text) * _LIPSCHITZ * slope * h / 2 + 1e-9
            assert err.max() <= bound, (text, h, err.max(), bound)
            errors.append(err.max())
            checked += int(keep.sum())
        assert errors[-1] <= max(errors[0], 1e-9)
    assert checked > 1000


def test_linear_matches_grid_when_affine_on_a_fine_grid_exactly():
    # a formula without temporal operators is exact at every grid point (no window error)
    ch = {"x": (np.array([0.0, 0.3, 1.1]), np.array([0.0, 1.0, -1.0])),
          "y": (np.array([0.05, 0.7, 1.0]), np.array([0.5, 0.5, 2.0]))}
    f = stlopt.parse("(x > y | abs(x) < 0.2) & !(2 * x + y > 1.5)")
    sig = dense_signal(f, ch, interpolation="linear")
    grid = np.linspace(0.05, 1.0, 97)
    x, y = np.interp(grid, *ch["x"]), np.interp(grid, *ch["y"])
    ref = np.minimum(np.maximum(x - y, 0.2 - np.abs(x)), -(2 * x + y - 1.5))
    np.testing.assert_allclose(sig.at(grid), ref, atol=1e-12)


# ------------------------------------------------------------------ refusals
def test_refusals_name_the_problem():
    ch = {"x": (np.array([0.0, 1, 2]), np.array([0.0, 2, 0])),
          "y": (np.array([0.0, 2]), np.array([1.0, 1]))}
    with pytest.raises(EvaluationError, match=r"not affine.*x \* y"):
        dense_robustness(stlopt.parse("x * y > 0"), ch, interpolation="linear")
    assert dense_robustness(stlopt.parse("x * y > 0"), ch) == 0.0  # hold: exact anyway
    with pytest.raises(EvaluationError, match="until"):
        dense_robustness(stlopt.parse("x > 0 U[0,1] y > 0"), ch)
    for text in ("O[0, 1] x > 0", "prev x > 0", "x > 0 S[0, 1] y > 0"):  # named for what it is
        with pytest.raises(EvaluationError, match="past-time operators"):
            dense_robustness(stlopt.parse(text), ch)
    with pytest.raises(UnknownChannelError, match="'z'"):
        dense_robustness(stlopt.parse("z > 0"), ch)
    with pytest.raises(HorizonError, match=r"ends at 2 s.*up to 3 s"):
        dense_robustness(stlopt.parse("F[0,3] x > 0"), ch)
    with pytest.raises(HorizonError):
        dense_signal(stlopt.parse("F[0,3] x > 0"), ch)
    bad = {"x": (np.array([0.0, 1, 1]), np.array([0.0, 2, 0]))}
    with pytest.raises(EvaluationError, match=r"'x'.*not strictly increasing at sample 2"):
        dense_robustness(stlopt.parse("x > 0"), bad)
    with pytest.raises(EvaluationError, match="'hold' or 'linear'"):
        dense_robustness(stlopt.parse("x > 0"), ch, interpolation="cubic")
    with pytest.raises(EvaluationError, match="before the log's first time"):
        dense_robustness(stlopt.parse("x > 0"), ch, at=-1.0)


# ------------------------------------------------------------------ RTAMT
def _to_rtamt(text: str) -> str:
    """Our random formulas' text in RTAMT's syntax (intervals stay in seconds)."""
    for ours, theirs in (("G[", "always["), ("F[", "eventually["), ("&", "and"),
                         ("|", "or"), ("!", "not "), (",", ":"), ("-x", "(0 - x)")):
        text = text.replace(ours, theirs)
    return text


def test_hold_matches_rtamt_dense_time():
    """RTAMT's dense-time offline monitor reads samples as piecewise constant (on the tent
    0, 2, 0 its ``always[0.5,1.5] x > 0`` is 0, the held value, not the linear 1), so it is
    the reference for ``hold``: equal at every breakpoint of its output and between them,
    up to where our domain ends (RTAMT clips windows at the log's end, we stop at
    ``end - horizon``)."""
    rtamt = pytest.importorskip("rtamt")
    rng = random.Random(7)
    nrng = np.random.default_rng(7)
    n, compared = 40, 0
    for _ in range(60):
        text = _random_formula(rng, 3)
        f = stlopt.parse(text)
        ch = {}
        for name in ("x", "y"):
            idx = np.sort(nrng.choice(np.arange(1, n), size=int(nrng.integers(3, 25)),
                                      replace=False))
            idx = np.concatenate([[0], idx, [n]])
            ch[name] = (idx * Q, np.round(nrng.normal(0, 1, idx.size), 1))
        spec = rtamt.StlDenseTimeOfflineSpecification()
        spec.declare_var("x", "float")
        spec.declare_var("y", "float")
        spec.spec = _to_rtamt(text)
        spec.parse()
        out = spec.evaluate(*[[c, [[float(a), float(b)] for a, b in zip(*ch[c], strict=True)]]
                              for c in ("x", "y")])
        ts = np.array([p[0] for p in out], dtype=float)
        vs = np.array([p[1] for p in out], dtype=float)
        probe = np.unique(np.concatenate([ts, (ts[:-1] + ts[1:]) / 2]))
        probe = probe[probe <= n * Q - horizon(f)]
        theirs = vs[np.searchsorted(ts, probe, side="right") - 1]
        ours = dense_signal(f, ch).at(probe)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9, err_msg=text)
        compared += probe.size
    assert compared > 500


def _tenths(m: re.Match) -> str:
    """An interval of multiples of Q as the same multiples of 0.1 s."""
    a, b = (round(float(m[i]) / Q) for i in (1, 2))
    return f"[{a * 0.1:g},{b * 0.1:g}]"


@pytest.mark.parametrize("seed", range(4))
def test_hold_at_decimal_stamps_equals_grid_evaluation(seed):
    """Stamps and bounds in tenths, which binary floats round: an event ``s - b`` lands an
    ulp away from a stamp, and the value at the stamp itself must still be the one the
    discrete evaluator (tolerance 1e-9 dt) gives on the grid of the stamps."""
    rng = random.Random(50 + seed)
    nrng = np.random.default_rng(50 + seed)
    n, q = 40, 0.1
    for _ in range(25):
        text = re.sub(r"\[(\d+\.\d+),(\d+\.\d+)\]", _tenths, _random_formula(rng, 3))
        f = stlopt.parse(text)
        ch = {}
        for name in ("x", "y"):
            idx = np.sort(nrng.choice(np.arange(1, n), size=int(nrng.integers(3, 25)),
                                      replace=False))
            idx = np.concatenate([[0], idx])
            ch[name] = (idx * q, np.round(nrng.normal(0, 1, idx.size), 1))
        end = n * q
        sig = dense_signal(f, ch, end=end)
        grid = q * np.arange(n + 1)
        values = {k: v[np.searchsorted(t, grid + 1e-9, side="right") - 1]
                  for k, (t, v) in ch.items()}
        ref = _grid_signal(f, grid, values, q)
        keep = grid <= end - horizon(f) + 1e-9
        np.testing.assert_allclose(sig.at(grid[keep]), ref[keep], rtol=0, atol=1e-12,
                                   err_msg=text)


# ------------------------------------------------------------------ mixed readings
def _mixed_channels(nrng, n=40):
    """x linear on irregular stamps; y held, on stamps that are multiples of Q."""
    tx = np.concatenate([[0.0], np.sort(nrng.uniform(0.05, n * Q - 0.05,
                                                     int(nrng.integers(5, 30)))), [n * Q]])
    idx = np.sort(nrng.choice(np.arange(1, n), size=int(nrng.integers(3, 20)), replace=False))
    ty = np.concatenate([[0], idx]) * Q
    return {"x": (tx, nrng.normal(0, 1, tx.size)),
            "y": (ty, np.round(nrng.normal(0, 1, ty.size), 1))}


@pytest.mark.parametrize("kind", ["hold", "linear"])
def test_mixed_engine_on_one_reading_equals_that_reading(kind):
    """The jump-aware engine, given channels all read one way, gives that reading's
    signal (it is run directly here: dense_signal picks the one-reading engine)."""
    from stlopt.semantics.dense import _jclip, _MixedDense, _to_jumpy

    rng = random.Random(11)
    nrng = np.random.default_rng(11)
    for _ in range(30):
        text = _random_formula(rng, 3)
        f = stlopt.parse(text)
        ch = _mixed_channels(nrng)
        ref = dense_signal(f, ch, interpolation=kind)
        end = max(t[-1] for t, _ in ch.values())
        jumpy = {k: _to_jumpy(t, v, kind, end) for k, (t, v) in ch.items()}
        names = sorted(stlopt.stl.transforms.channels(f))
        lo = max(jumpy[k].start for k in names)
        hi = min(jumpy[k].end for k in names)
        sigs = {k: _jclip(jumpy[k], lo, hi) for k in names}
        got = _MixedDense(sigs).run(f)
        probe = np.unique(np.concatenate([ref.t, np.linspace(ref.start, ref.end, 301)]))
        np.testing.assert_allclose(got.at(probe), ref.at(probe), rtol=0, atol=1e-9,
                                   err_msg=text)


@pytest.mark.parametrize("seed", range(3))
def test_mixed_within_grid_error_and_converges(seed):
    """x linear, y held: the signals jump (where y does) and are linear between; a grid of
    step h that holds every jump misses the sup by at most L h per temporal operator (a
    left limit is approached from the grid point before the jump)."""
    rng = random.Random(200 + seed)
    nrng = np.random.default_rng(200 + seed)
    checked = 0
    for _ in range(15):
        text = _random_formula(rng, 3)
        f = stlopt.parse(text)
        ch = _mixed_channels(nrng)
        kinds = {"x": "linear", "y": "hold"}
        sig = dense_signal(f, ch, interpolation=kinds)
        tx, vx = ch["x"]
        slope = np.abs(np.diff(vx) / np.diff(tx)).max()
        hi = tx[-1]  # y is held to the log's end, x ends at its last stamp: n Q
        for k in (2, 4, 6, 9):
            h = Q / 2 ** k
            grid = h * np.arange(round(hi / h) + 1)
            ty, vy = ch["y"]
            values = {"x": np.interp(grid, tx, vx),
                      "y": vy[np.searchsorted(ty, grid, side="right") - 1]}
            ref = _grid_signal(f, grid, values, h)
            keep = grid <= hi - horizon(f)
            err = np.abs(sig.at(grid[keep]) - ref[keep])
            bound = _temporal_count(text) * _LIPSCHITZ * slope * h + 1e-9
            assert err.max() <= bound, (text, h, err.max(), bound)
            checked += int(keep.sum())
    assert checked > 1000


def test_mixed_by_hand_and_refusals():
    # speed linear 0 -> 2 over [0, 1]; gear held: 1 on [0, .5), 3 from .5
    ch = {"speed": (np.array([0.0, 1.0]), np.array([0.0, 2.0])),
          "gear": (np.array([0.0, 0.5]), np.array([1.0, 3.0]))}
    kinds = {"speed": "linear", "gear": "hold"}
    r = lambda text, **kw: dense_robustness(stlopt.parse(text), ch,  # noqa: E731
                                            interpolation=kinds, **kw)
    assert r("speed - gear > 0", at=0.25) == pytest.approx(-0.5)  # 0.5 - 1
    assert r("speed - gear > 0", at=0.5) == pytest.approx(-2.0)  # the jump: 1 - 3
    # sup over [0, 0.5] of speed - gear: the left limit at 0.5 is 1 - 1 = 0, never reached
    # (at 0.5 itself it is -2): a supremum, approached from inside the window
    assert r("F[0,0.5] speed - gear > 0") == pytest.approx(0.0)
    assert r("F[0,0.4] speed - gear > 0") == pytest.approx(-0.2)  # 0.8 - 1, no jump inside
    # speed - gear + 3 is 2 -> 3 on [0, .5) and 1 at the jump: the minimum is attained
    assert r("G[0,0.5] speed > gear - 3") == pytest.approx(1.0)
    sig = dense_signal(stlopt.parse("speed - gear > 0"), ch, interpolation=kinds)
    assert sig.kind == "mixed" and list(sig.t) == [0.0, 0.5, 1.0]
    assert list(sig.vl) == [-1.0, 0.0, -1.0] and list(sig.v) == [-1.0, -2.0, -1.0]
    with pytest.raises(EvaluationError, match=r"no reading for channel.*'gear'"):
        dense_robustness(stlopt.parse("speed > gear"), ch, interpolation={"speed": "hold"})
    with pytest.raises(EvaluationError, match="not affine"):
        dense_robustness(stlopt.parse("speed * gear > 0"), ch, interpolation=kinds)
    with pytest.raises(EvaluationError, match="'cubic' for channel 'gear'"):
        dense_robustness(stlopt.parse("speed > gear"), ch,
                         interpolation={"speed": "linear", "gear": "cubic"})
