"""Differential test: space robustness against RTAMT's discrete-time offline monitor.

500 random formulas (every operator, nested temporal operators, n-ary and/or,
arithmetic predicates) on random traces; stlopt's signal must equal RTAMT's at every
sample within 1e-9 (both clip windows at the trace end, and both give +-inf for an
empty window, so the comparison covers every sample, infinities included). RTAMT has
no bounded release, so release goes over as its until dual.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

import stlopt
from rtamt_driver import rtamt_signal
from stlopt.properties.generate import random_formula, random_trace_arrays

rtamt = pytest.importorskip("rtamt")


@pytest.mark.parametrize("chunk", range(5))
def test_space_matches_rtamt(chunk):
    rng = random.Random(chunk)
    nrng = np.random.default_rng(chunk)
    operators: set[str] = set()
    for i in range(100):
        dt = 1.0 if i % 2 else 0.1
        f = random_formula(rng, depth=3, dt=dt)
        T = int(nrng.integers(3, 120))
        data = random_trace_arrays(nrng, T)
        ours = stlopt.robustness(f, stlopt.Trace.from_arrays(dt=dt, **data), at="all").values
        theirs = rtamt_signal(f, data, dt)
        text = stlopt.to_text(f)
        assert ours.shape == theirs.shape, text
        assert np.array_equal(np.isinf(ours), np.isinf(theirs)), text
        finite = np.isfinite(ours)
        np.testing.assert_allclose(ours[finite], theirs[finite], rtol=0, atol=1e-9, err_msg=text)
        np.testing.assert_array_equal(ours[~finite], theirs[~finite], err_msg=text)
        operators.update(type(n).__name__ for n in _nodes(f))
    assert {"Always", "Eventually", "Until", "Release", "And", "Or", "Not"} <= operators


def _nodes(f):
    from stlopt.stl.transforms import children

    yield f
    for c in children(f):
        yield from _nodes(c)
