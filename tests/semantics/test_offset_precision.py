"""Soft operators keep their digits whatever constant the values sit at.

``F[0,2] z - C > 0`` under smooth is the Boltzmann mean of values near -C: computed
from ``sum r exp(k r)`` it cancels an offset-sized quantity (off by 5e-4 at C = 1e6,
-1.0 instead of -1e30 at C = 1e30). Every route (the value at one time, NumPy's
block sums, the log-sum-exp route, torch, n-ary nodes, until / release) is checked
against the same formulas in mpmath at 60 digits on the predicates' float64 values
(`naive.naive_signal(exact=True)`): the error must stay a few ulps of the value
(plus 1e-13, the data varying by about 1), whatever the offset.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness

from naive import naive_signal

pytest.importorskip("mpmath")

OFFSETS = [0.0, 1e3, 1e6, 1e12, 1e30]
DT = 0.05


def _data(T: int = 120) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(21)
    return {"z": np.round(rng.normal(size=T), 3), "w": np.round(rng.normal(size=T), 3),
            "v": np.round(0.5 * rng.normal(size=T), 3)}


def _check(spec: str, metric: str, kw: dict, *, at, backend: str = "numpy", T: int = 120):
    data = _data(T)
    chans = {c: torch.tensor(v) for c, v in data.items()} if backend == "torch" else data
    tr = Trace.from_arrays(dt=DT, **chans)
    got = robustness(spec, tr, metric, at=at, **kw)
    exact = naive_signal(stlopt.parse(spec), data, DT, metric, exact=True, **kw)
    if at == "all":
        got = got.values
        k = slice(None)
    else:
        got = np.asarray(got)[None]
        k = slice(0, 1)
    got = np.asarray(got, dtype=float)
    ref = np.array([float(e) for e in exact[k]])
    err = np.array([abs(float(g - e)) if np.isfinite(g) else 0.0
                    for g, e in zip(got, exact[k], strict=True)])
    assert np.array_equal(np.isinf(got), np.isinf(ref)), spec
    # a few ulps of the value, plus 1e-13 of the data's own scale (1; the log-domain
    # routes round each running log-sum-exp): nothing may scale with the offset
    bound = 8 * np.finfo(float).eps * np.abs(ref) + 1e-13
    bad = np.flatnonzero(err > bound)
    assert bad.size == 0, (f"{metric} {backend} {spec} at={at}: worst error "
                           f"{err.max():.3g} at {bad[0]} (value {ref[bad[0]]:.17g}, got "
                           f"{got[bad[0]]:.17g})")


SMOOTH = {"k_or": 10.0, "k_and": 10.0}


@pytest.mark.parametrize("C", OFFSETS)
@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_smooth_windows_at_offsets(C, backend):
    c = repr(C)
    for spec in [f"F[0,2] z - {c} > 0", f"G[0,2] z - {c} > 0", f"F[0.5,1.5] z > {c}"]:
        _check(spec, "smooth", SMOOTH, at=None, backend=backend)  # few windows: direct
        _check(spec, "smooth", SMOOTH, at="all", backend=backend)
    # long signal: NumPy's block sums (every block spans <= 300/k) and, at k = 1e3,
    # the log-sum-exp route (blocks span more than 300/k)
    for kw in (SMOOTH, {"k_or": 1e3, "k_and": 1e3}):
        _check(f"F[0,1] z - {c} > 0 & G[0,0.7] w < {c}", "smooth", kw, at="all",
               backend=backend, T=1500)


@pytest.mark.parametrize("C", OFFSETS)
@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_smooth_nary_until_release_at_offsets(C, backend):
    c = repr(C)
    specs = [f"z - {c} > 0 | w - {c} > 0", f"z - {c} > 0 | w - {c} > 0 | v > {c}",
             f"z - {c} > 0 & w - {c} > 0 & v > {c}",
             f"z > {c} U[0,0.5] w > {c}", f"z > {c} R[0.1,0.6] w > {c}",
             f"F[0,1] (z > {c} | w > {c}) & G[0,1] (v < {c} | z < {c})"]
    for spec in specs:
        _check(spec, "smooth", SMOOTH, at=None, backend=backend)
        _check(spec, "smooth", {"k_or": 3.0, "k_and": 7.0}, at="all", backend=backend)


@pytest.mark.parametrize("C", OFFSETS)
@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_lse_at_offsets(C, backend):
    c = repr(C)
    for spec in [f"F[0,2] z - {c} > 0", f"G[0,2] z - {c} > 0",
                 f"z - {c} > 0 | w - {c} > 0 | v > {c}", f"z > {c} U[0,0.5] w > {c}"]:
        _check(spec, "lse", {"k": 10.0}, at=None, backend=backend)
        _check(spec, "lse", {"k": 10.0}, at="all", backend=backend)
    _check(f"F[0,1] z - {c} > 0 & G[0,0.7] w < {c}", "lse", {"k": 10.0}, at="all",
           backend=backend, T=1500)


def test_reported_values():
    """The review's case: -1e30 within an ulp, and C = 1e6 to the last digits."""
    z = np.round(np.random.default_rng(0).normal(size=201), 3)
    tr = Trace.from_arrays(dt=0.01, z=z)
    assert float(robustness("F[0,2] z - 1e30 > 0", tr, "smooth")) == -1e30
    exact = naive_signal(stlopt.parse("F[0,2] z - 1e6 > 0"), {"z": z}, 0.01, "smooth",
                         exact=True)[0]
    got = robustness("F[0,2] z - 1e6 > 0", tr, "smooth")
    assert abs(float(got - exact)) < 4e-10  # an ulp of 1e6 is 1.2e-10
