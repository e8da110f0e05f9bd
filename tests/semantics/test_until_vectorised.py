"""Until and release with the offsets as an axis (few outputs: a value at one time)
against the offset loop they replace there, the reference kept for this test.

Generic aggregators (lse, smooth, agm): `base._until_offsets_axis` (prefix scan of the
inner states, tree of the outer) against `base._until_offsets_loop`, for until (inner
AND, outer OR, ``left`` padded with +inf) and the release dual (inner OR, outer AND,
-inf). The two group the same combinations differently, so values agree up to
rounding: relative and absolute 1e-12 (the worst seen was ~1e-14), infinities and
their signs exactly.

NEW: `new_windows._until_offsets_axis` (triangular matrix of the inner windows, by
the unguarded form where ``left`` is finite, else the guarded one; one reduction for
the terms, one for the outer OR) against `new_windows._until_offsets_loop`
(b calls of `window_and`); release is NEW's ``!(!phi U !psi)``, through the same until.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from stlopt.semantics import base
from stlopt.semantics.agm import AGM
from stlopt.semantics.backend import namespace
from stlopt.semantics.base import _until_offsets_axis, _until_offsets_loop
from stlopt.semantics.kernels import new_windows
from stlopt.semantics.lse import LSE
from stlopt.semantics.new import NEW, _and_axis
from stlopt.semantics.smooth import Smooth

RTOL = ATOL = 1e-12
METRICS = {"lse": LSE(10.0), "lse-k0.5": LSE(0.5), "smooth": Smooth(10.0, 10.0),
           "smooth-k2-3": Smooth(2.0, 3.0), "agm": AGM()}
BS = [0, 1, 2, 3, 5, 8, 16, 17, 64, 255, 300]


def _operators(sem, dual):
    """(inner, outer, left fill) of until, or of the release dual."""
    return (sem.disj, sem.conj, -math.inf) if dual else (sem.conj, sem.disj, math.inf)


def _inputs(rng, metric, shape, n, a, b, short):
    """``left`` from output 0 over n + b samples, ``right`` from offset a, both
    ``short`` samples shorter (the trace's end inside the window: clipped offsets);
    AGM's values in [-1, 1] with exact zeros (its branch conditions at 0)."""
    left = rng.uniform(-1.0, 1.0, (*shape, max(n + b - short, 1)))
    right = rng.uniform(-1.0, 1.0, (*shape, max(n + b - a - short, 1)))
    if metric == "agm":
        left[left > 0.7] = 0.0
        right[right > 0.7] = 0.0
    else:
        left, right = 3.0 * left, 3.0 * right
    return left, right


def _assert_close(got, ref, where):
    assert got.shape == ref.shape, f"{where}: shape {got.shape}, loop {ref.shape}"
    fin = np.isfinite(ref)
    assert np.array_equal(np.isfinite(got), fin) and np.array_equal(got[~fin], ref[~fin]), (
        f"{where}: infinities differ: {got} vs loop {ref}")
    np.testing.assert_allclose(got, ref, rtol=RTOL, atol=ATOL, err_msg=where)


@pytest.mark.parametrize("dual", [False, True], ids=["until", "release"])
@pytest.mark.parametrize("metric", list(METRICS))
def test_offsets_axis_equals_loop(metric, dual):
    sem = METRICS[metric]
    inner, outer, fill = _operators(sem, dual)
    rng = np.random.default_rng(abs(hash((metric, dual))) % 2**32)
    for shape in ((), (3,)):
        for n in (1, 2, 7):
            for b in BS:
                for a in sorted({0, min(1, b), b // 3} | ({b} if b < 20 else set())):
                    for short in (0, 3) if b < 20 or n == 7 else (0,):
                        left, right = _inputs(rng, metric, shape, n, a, b, short)
                        where = f"{metric} {'release' if dual else 'until'} {shape=} {n=} " \
                                f"{a=} {b=} {short=}"
                        got = _until_offsets_axis(inner, outer, left, right, a, b, n, fill)
                        assert got is not None, f"{where}: the offsets axis was not taken"
                        ref = _until_offsets_loop(np, inner, outer, left, right, a, b, n, fill)
                        _assert_close(got, ref, where)


@pytest.mark.parametrize("metric", ["lse", "smooth", "agm"])
def test_infinite_inputs(metric):
    """+-inf among the children's values (clipped windows of nested operators): the
    same values and infinities as the loop."""
    sem = METRICS[metric]
    rng = np.random.default_rng(7)
    for dual in (False, True):
        inner, outer, fill = _operators(sem, dual)
        for b in (1, 5, 40):
            for n in (1, 3):
                left, right = _inputs(rng, metric, (), n, 0, b, 0)
                left[rng.random(left.shape) < 0.2] = math.inf
                left[rng.random(left.shape) < 0.1] = -math.inf
                right[rng.random(right.shape) < 0.2] = -math.inf
                right[rng.random(right.shape) < 0.1] = math.inf
                got = _until_offsets_axis(inner, outer, left, right, 0, b, n, fill)
                ref = _until_offsets_loop(np, inner, outer, left, right, 0, b, n, fill)
                _assert_close(got, ref, f"{metric} {dual=} {b=} {n=}")


def test_hand_computed_lse_until():
    """LSE, k = 1, a = 0, b = 2, one output: OR over j of AND(right[j], AND(left[0..j-1]))
    with AND = -log sum exp(-r), OR = log sum exp(r), by hand."""
    sem = LSE(1.0)
    left, right = np.array([1.0, 2.0, 0.5]), np.array([-1.0, 0.0, 3.0])

    def soft_and(*r):
        return -math.log(sum(math.exp(-x) for x in r))

    terms = [right[0], soft_and(right[1], left[0]),
             soft_and(right[2], soft_and(left[0], left[1]))]
    expected = math.log(sum(math.exp(t) for t in terms))
    got = sem.until(np, left, right, 0, 2, 1)
    assert got.shape == (1,)
    assert got[0] == pytest.approx(expected, rel=1e-14)


def test_routes_taken():
    """Few outputs take the axis, many the loop (budget); torch and NaN the loop."""
    sem = METRICS["lse"]
    x = np.zeros(1200)
    assert _until_offsets_axis(sem.conj, sem.disj, x, x, 0, 1000, 1, math.inf) is not None
    n = base._OFFSETS_AXIS_BUDGET // 100 + 1  # n (b + 1) just over the budget
    y = np.zeros(n + 100)
    assert _until_offsets_axis(sem.conj, sem.disj, y, y, 0, 99, n, math.inf) is None
    nan = x.copy()
    nan[3] = math.nan
    assert _until_offsets_axis(sem.conj, sem.disj, nan, x, 0, 10, 1, math.inf) is None
    t = torch.zeros(20, dtype=torch.float64)
    assert _until_offsets_axis(sem.conj, sem.disj, t, t, 0, 10, 1, math.inf) is None


@pytest.mark.parametrize("metric", ["lse", "smooth", "agm"])
def test_semantics_hooks_and_torch(metric):
    """`Semantics.until` / `release` (the evaluator's calls) on NumPy equal the loop;
    the same inputs as float64 tensors (the loop's route) give the same values."""
    sem = METRICS[metric]
    rng = np.random.default_rng(3)
    for a, b, n in ((0, 50, 1), (5, 80, 2), (0, 0, 1)):
        left, right = _inputs(rng, metric, (3,), n, a, b, 0)
        for hook in (sem.until, sem.release):
            got = hook(np, left, right, a, b, n)
            tl, tr = torch.tensor(left), torch.tensor(right)
            via_torch = hook(namespace(tl, tr), tl, tr, a, b, n)
            assert isinstance(via_torch, torch.Tensor)
            _assert_close(got, via_torch.numpy(), f"{metric} {hook.__name__} {a=} {b=} {n=}")
    inner, outer, fill = _operators(sem, False)
    left, right = _inputs(rng, metric, (), 1, 0, 30, 0)
    ref = _until_offsets_loop(np, inner, outer, left, right, 0, 30, 1, fill)
    _assert_close(sem.until(np, left, right, 0, 30, 1), ref, f"{metric} until hook")


@pytest.mark.parametrize("nu", [1.0, 0.3, 5.0])
def test_new_offsets_axis_equals_loop(nu):
    rng = np.random.default_rng(int(nu * 10))
    for shape in ((), (3,)):
        for n in (1, 2, 7):
            for b in BS:
                for a in sorted({0, min(1, b), b // 3} | ({b} if b < 20 else set())):
                    for short in (0, 3) if b < 20 or n == 7 else (0,):
                        left, right = _inputs(rng, "new", shape, n, a, b, short)
                        where = f"new {nu=} {shape=} {n=} {a=} {b=} {short=}"
                        got = new_windows._until_offsets_axis(left, right, a, b, n, nu, _and_axis)
                        assert got is not None, f"{where}: the offsets axis was not taken"
                        ref = new_windows._until_offsets_loop(np, left, right, a, b, n, nu,
                                                              _and_axis)
                        _assert_close(got, ref, where)


def test_new_infinite_inputs_and_zeros():
    """+-inf (clipped windows of nested operators) and exact zeros (NEW's AND is 0 at a
    zero minimum) in the children's values, and ``left`` shorter than the windows."""
    rng = np.random.default_rng(11)
    for b in (1, 6, 50):
        for n in (1, 3):
            for short in (0, 4):
                left, right = _inputs(rng, "new", (), n, 0, b, short)
                left[rng.random(left.shape) < 0.15] = math.inf
                left[rng.random(left.shape) < 0.05] = -math.inf
                left[rng.random(left.shape) < 0.1] = 0.0
                right[rng.random(right.shape) < 0.15] = -math.inf
                right[rng.random(right.shape) < 0.05] = math.inf
                right[rng.random(right.shape) < 0.1] = 0.0
                got = new_windows._until_offsets_axis(left, right, 0, b, n, 1.0, _and_axis)
                ref = new_windows._until_offsets_loop(np, left, right, 0, b, n, 1.0, _and_axis)
                _assert_close(got, ref, f"new {b=} {n=} {short=}")


def test_new_subnormal_minimum():
    """A window minimum so small that nu / r overflows: the unguarded form of finite
    windows hands those rows to the guarded one (with +inf's finite stand-in)."""
    left = np.array([3e-310, 0.5, 2.0, 1e-320, 0.25, 1.5, 0.75, 1.0])
    right = np.array([0.1, -0.2, 0.3, 0.05, -0.4, 0.6, 0.2, 0.9])
    for a, b, n in ((0, 6, 2), (1, 7, 1), (0, 3, 5)):
        got = new_windows._until_offsets_axis(left, right[a:], a, b, n, 1.0, _and_axis)
        ref = new_windows._until_offsets_loop(np, left, right[a:], a, b, n, 1.0, _and_axis)
        _assert_close(got, ref, f"new subnormal {a=} {b=} {n=}")


def test_new_routes_and_hooks():
    """The budget, torch and NaN send NEW's until to the loop; `NEW.until` / `release`
    (the evaluator's calls) give the loop's values on NumPy and on torch."""
    sem = NEW(1.0)
    x = np.linspace(-1.0, 1.0, 1200)
    assert new_windows._until_offsets_axis(x, x, 0, 1000, 1, 1.0, _and_axis) is not None
    side = math.isqrt(new_windows._UNTIL_AXIS_MAX // 2) + 1  # 2 side^2 over the budget
    assert new_windows._until_offsets_axis(x, x, 0, side, 2, 1.0, _and_axis) is None
    nan = x.copy()
    nan[5] = math.nan
    assert new_windows._until_offsets_axis(nan, x, 0, 10, 1, 1.0, _and_axis) is None
    t = torch.tensor(x)
    assert new_windows._until_offsets_axis(t, t, 0, 10, 1, 1.0, _and_axis) is None
    rng = np.random.default_rng(5)
    for a, b, n in ((0, 60, 1), (4, 90, 2), (0, 0, 1)):
        left, right = _inputs(rng, "new", (3,), n, a, b, 0)
        ref = new_windows._until_offsets_loop(np, left, right, a, b, n, 1.0, _and_axis)
        _assert_close(sem.until(np, left, right, a, b, n), ref, f"NEW.until {a=} {b=} {n=}")
        tl, tr = torch.tensor(left), torch.tensor(right)
        _assert_close(sem.until(namespace(tl, tr), tl, tr, a, b, n).numpy(), ref,
                      f"NEW.until torch {a=} {b=} {n=}")
        ref_r = -new_windows._until_offsets_loop(np, -left, -right, a, b, n, 1.0, _and_axis)
        _assert_close(sem.release(np, left, right, a, b, n), ref_r, f"NEW.release {a=} {b=}")
