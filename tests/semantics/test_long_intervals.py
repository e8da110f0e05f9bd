"""Intervals far longer than the trace cost what the trace costs.

A window (or an until / release offset range) that reaches past the trace end is
clipped to the samples it has, so ``F[0, 1e7]`` on 1,601 samples is the window of
the whole trace: the same values as ``F[0, 20]`` (which already covers every
sample), in the same time and memory; at one time, a horizon past the trace end
stays a `HorizonError`. Before, the window's nominal width was allocated (0.5-0.85 GB
for ``F[0, 1e5]``, 15 GB asked for ``F[0, 1e7]``, a traceback for ``F[0, 1e300]``).
"""

from __future__ import annotations

import math
import time
import tracemalloc
import warnings

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness
from stlopt.semantics.agm import NormalizationWarning

T = 1601
DT = 0.01
KW = {"agm": {"scale": 2.0}}


def _trace(backend: str = "numpy", T: int = T) -> Trace:
    rng = np.random.default_rng(12)
    x = 0.6 + 0.3 * np.sin(np.arange(T) * 0.013) + 0.05 * rng.normal(size=T)
    y = 0.3 * np.cos(np.arange(T) * 0.007) + 0.05 * rng.normal(size=T)
    if backend == "torch":
        x, y = torch.tensor(x), torch.tensor(y)
    return Trace.from_arrays(dt=DT, x=x, y=y)


def _signal(spec: str, tr: Trace, metric: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NormalizationWarning)
        return robustness(spec, tr, metric, at="all", **KW.get(metric, {})).values


@pytest.mark.parametrize("metric", list(stlopt.METRICS))
def test_huge_window_allocates_what_the_trace_needs(metric):
    tr = _trace()
    _signal("F[0,20] x > 0.6", tr, metric)  # warm up (numba kernels, lazy imports)
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        got = _signal("F[0,1e7] x > 0.6", tr, metric)
        elapsed = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6, f"{metric}: {peak / 1e6:.0f} MB"
    assert elapsed < 20.0, f"{metric}: {elapsed:.1f} s"
    np.testing.assert_array_equal(got, _signal("F[0,20] x > 0.6", tr, metric))


@pytest.mark.parametrize("metric", list(stlopt.METRICS))
def test_window_beyond_the_trace_is_the_whole_trace(metric):
    """F[0, 1e300] (an offset count of 1e302) and G[0, 1e7], at='all', equal the
    windows that cover the whole trace; nested and n-ary too."""
    tr = _trace(T=400)
    pairs = [("F[0,1e300] x > 0.6", "F[0,4] x > 0.6"),
             ("G[0,1e7] y < 0.35", "G[0,4] y < 0.35"),
             ("G[2,1e7] y < 0.35 & F[0.5,1e9] x > 0.7 & y > -0.3",
              "G[2,4] y < 0.35 & F[0.5,4] x > 0.7 & y > -0.3")]
    if metric != "avg":
        pairs.append(("F[0,1e6] G[0,1e6] x > 0.4", "F[0,4] G[0,4] x > 0.4"))
    for long, whole in pairs:
        got = _signal(long, tr, metric)
        ref = _signal(whole, tr, metric)
        np.testing.assert_array_equal(got, ref, err_msg=f"{metric} {long}")
        assert np.isfinite(got[:300]).all()


@pytest.mark.parametrize("metric", [m for m in stlopt.METRICS if m != "avg"])
def test_until_and_release_beyond_the_trace(metric):
    """U[a, 1e7] / R[a, 1e7] loop over the offsets the trace holds only; an offset
    range that starts past the trace end is the identity everywhere."""
    T_ = 120 if metric == "new" else 400  # NEW's until is O(T b^2) by design
    tr = _trace(T=T_)
    span = f"{(T_ - 1) * DT:.2f}"
    for long, whole in [("x > 0.4 U[0,1e7] y > 0.2", f"x > 0.4 U[0,{span}] y > 0.2"),
                        ("x > 0.4 R[0.5,1e9] y < 0.2", f"x > 0.4 R[0.5,{span}] y < 0.2")]:
        got = _signal(long, tr, metric)
        ref = _signal(whole, tr, metric)
        np.testing.assert_array_equal(got, ref, err_msg=f"{metric} {long}")
    t0 = time.perf_counter()
    empty = _signal("x > 0.4 U[1e6,1e7] y > 0.2", tr, metric)
    assert time.perf_counter() - t0 < 5.0
    np.testing.assert_array_equal(empty, np.full(T_, -math.inf))
    np.testing.assert_array_equal(_signal("x > 0.4 R[1e6,1e7] y > 0.2", tr, metric),
                                  np.full(T_, math.inf))


@pytest.mark.parametrize("metric", ["space", "lse", "smooth", "agm", "new"])
def test_torch_windows_beyond_the_trace(metric):
    tr = _trace("torch", T=400)
    got = _signal("F[0,1e7] x > 0.6 | G[0.5,1e300] y < 0.3", tr, metric)
    ref = _signal("F[0,4] x > 0.6 | G[0.5,4] y < 0.3", tr, metric)
    np.testing.assert_array_equal(got.numpy(), ref.numpy())


def test_a_value_at_one_time_still_needs_the_horizon():
    tr = _trace(T=400)
    for spec in ["F[0,1e7] x > 0.6", "x > 0 U[0,1e300] y > 0", "G[1e6,1e7] x > 0"]:
        with pytest.raises(stlopt.HorizonError, match=r"the trace ends at 3\.99 s"):
            robustness(spec, tr)


def test_offsets_that_overflow_a_float():
    """1e300 s at dt = 1e-10 s is 1e310 samples, beyond a float: clipped all the same."""
    x = np.arange(10.0)
    tr = Trace.from_arrays(dt=1e-10, x=x)
    np.testing.assert_array_equal(robustness("F[0,1e300] x > 0", tr, at="all").values,
                                  np.full(10, 9.0))
    np.testing.assert_array_equal(robustness("G[1e299,1e300] x > 0", tr, at="all").values,
                                  np.full(10, math.inf))
    with pytest.raises(stlopt.HorizonError):
        robustness("F[0,1e300] x > 0", tr)
