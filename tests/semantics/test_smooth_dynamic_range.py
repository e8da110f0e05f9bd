"""Smooth's Boltzmann-mean windows are exact whatever the values' dynamic range.

A fuzzer found ``F[0, 150] x > 3`` on 17 zeros with ``x[15] = 1e12`` giving
161727846.29 at the last sample, whose window holds only ``x[16] = 0`` (value -3):
smooth was positive on a violated trace. The signal's routes referenced a block's
suffix and the next block's prefix to the block's maximum even when that maximum
lay outside the window, so every weight of the window's own samples underflowed
(NumPy's log-domain blocks, torch's likewise). Every Boltzmann mean must be taken
relative to a maximum of the samples it combines: checked here against the formulas
in mpmath at 60 digits (`naive.naive_signal(exact=True)`), on traces that mix levels
from 1e-3 to 1e14 with zeros and with noise at the scale of ``1/k`` (so that the
weights inside a level matter), for F and G windows of many widths, until, release
and nested formulas, on NumPy and torch; plus the invariant that a window's mean lies
in its window's [min, max], the value at one time against the signal's first sample,
the operator's infinities, and torch's gradients against the analytic ones.
"""

from __future__ import annotations

import math
import random
import zlib

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness
from stlopt.properties.generate import random_formula
from stlopt.semantics.backend import namespace
from stlopt.semantics.smooth import Smooth
from stlopt.stl import channels, horizon

from naive import Ops, naive_signal

pytest.importorskip("mpmath")

EPS = np.finfo(float).eps
ULPS = 4  # measured: at most 1.4 ulps of the largest |value| in reach
LEVELS = (0.0, 1e-3, 1.0, 1e3, 1e6, 1e9, 1e12, 1e14)
BACKENDS = ["numpy", "torch"]


def _mixed(rng: np.random.Generator, T: int, k: float) -> np.ndarray:
    """Runs of 1..11 samples at a level of +-(0, 1e-3 .. 1e14), with no noise or noise
    of 0.3/k or 3/k, and about a tenth of the samples exact zeros."""
    v = np.empty(T)
    i = 0
    while i < T:
        run = int(rng.integers(1, 12))
        level = float(rng.choice(LEVELS)) * float(rng.choice((-1.0, 1.0)))
        noise = rng.normal(size=run) * float(rng.choice((0.0, 0.3 / k, 3.0 / k)))
        v[i : i + run] = (level + noise)[: T - i]
        i += run
    v[rng.random(T) < 0.1] = 0.0
    return v


def _chans(data: dict[str, np.ndarray], backend: str) -> dict:
    return {c: torch.tensor(v) for c, v in data.items()} if backend == "torch" else data


def _reach(spec: str, data: dict[str, np.ndarray], dt: float) -> np.ndarray:
    """Per sample, the largest |channel value| the formula's value there can see (from
    the sample to its horizon): the scale of the allowed rounding error."""
    H = math.floor(horizon(stlopt.parse(spec)) / dt + 1e-9)
    stacked = np.abs(np.stack(list(data.values())))
    T = stacked.shape[-1]
    return np.array([stacked[:, i : i + H + 1].max() for i in range(T)])


def _check_exact(spec: str, data: dict[str, np.ndarray], dt: float, kw: dict, backend: str):
    got = robustness(spec, Trace(_chans(data, backend), dt=dt), "smooth", at="all", **kw)
    got = np.asarray(got.values, dtype=float)
    exact = naive_signal(stlopt.parse(spec), data, dt, "smooth", exact=True, **kw)
    ref = np.array([float(e) for e in exact])
    assert np.array_equal(np.isinf(got), np.isinf(ref)) and not np.isnan(got).any(), spec
    fin = np.isfinite(ref)
    err = np.zeros(len(ref))
    err[fin] = [abs(float(exact[i] - got[i])) for i in np.flatnonzero(fin)]
    bound = ULPS * EPS * _reach(spec, data, dt) + 1e-12
    bad = np.flatnonzero(err > bound)
    assert bad.size == 0, (f"{backend} {spec} {kw}: error {err[bad[0]]:.3g} at {bad[0]} "
                           f"(exact {ref[bad[0]]:.17g}, got {got[bad[0]]:.17g}, allowed "
                           f"{bound[bad[0]]:.3g})")


# ------------------------------------------------------------ the reported cases
@pytest.mark.parametrize("backend", BACKENDS)
def test_reported_last_window_holds_only_its_own_sample(backend):
    x = np.zeros(17)
    x[15] = 1e12
    tr = Trace(_chans({"x": x}, backend), dt=1.0)
    sig = np.asarray(robustness("F[0, 150] x > 3", tr, "smooth", at="all").values, dtype=float)
    assert sig[-1] == -3.0  # the window of the last sample is x[16] = 0 alone
    assert np.all(sig[:16] == 1e12 - 3)  # every other window holds x[15]
    space = np.asarray(robustness("F[0, 150] x > 3", tr, "space", at="all").values)
    assert space[-1] == -3.0 and np.all(sig <= space)  # sound: never above the max


_Z = [0.126, -0.132, 0.64, 0.105, -0.536, 0.362, 1.304, 0.947, -0.704, -1.265, -0.623, 0.041,
      -2.325, -0.219, -1.246, -0.732, -0.544]
_V = [-0.316, 0.412, 1.043, -0.129, 1.366, -0.665, 0.352, 0.903, 0.094, -0.743, -0.922,
      -0.458, 0.22, -1.01, -0.209, -0.159, 0.541]


@pytest.mark.parametrize("backend", BACKENDS)
def test_reported_release_value_at_t0_is_the_signals_first_sample(backend):
    spec = "z < 0 R[0, 0.4] F[0.557, 0.970] z > v"
    data = {"z": np.array(_Z) * 1e12, "v": np.array(_V) * 1e12}
    tr = Trace(_chans(data, backend), dt=0.1)
    at_t0 = float(robustness(spec, tr, "smooth"))
    first = float(robustness(spec, tr, "smooth", at="all").values[0])
    exact = float(naive_signal(stlopt.parse(spec), data, 0.1, "smooth", exact=True)[0])
    scale = float(np.abs(np.concatenate(list(data.values()))).max())
    assert abs(at_t0 - exact) <= ULPS * EPS * scale
    assert abs(first - exact) <= ULPS * EPS * scale, (first, exact)  # was 5e-5 relative
    _check_exact(spec, data, 0.1, {}, backend)


# ------------------------------------------------------------ random traces, exact reference
GROUPS = {  # each group holds specs with F windows (the broken route) and without
    "windows": ["F[0,{b}] x > 0", "F[{a},{b}] x > y", "G[0,{b}] x > 0", "G[{a},{b}] x < 0"],
    "until-release": ["x > 0 U[{a},{b}] y > 0", "x > 0 R[{a},{b}] y > 0",
                      "x < 0 R[0,{a}] F[{a},{b}] x > y", "F[{a},{b}] (x > 0 U[0,{a}] y > 0)",
                      "x > 0 U[{a},{b}] F[0,{a}] y > 0"],
    "nested": ["F[0,{a}] G[0,{b}] x > 0", "G[0,{a}] F[{a},{b}] (x > y)",
               "F[0,{b}] (x > 0 | y > 0)"],
}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("group", list(GROUPS))
def test_mixed_magnitudes_match_the_exact_reference(group, backend):
    rng = np.random.default_rng(zlib.crc32(group.encode()))
    for spec in GROUPS[group]:
        for trial in range(5):
            T = int(rng.integers(17, 90))
            k_or, k_and = (float(rng.choice((0.5, 10.0, 1e3))) for _ in range(2))
            data = {"x": _mixed(rng, T, k_or), "y": _mixed(rng, T, k_or)}
            a = int(rng.integers(0, 5))
            b = a + (int(rng.integers(1, 60)) if trial else T)  # one window past the end
            _check_exact(spec.format(a=a, b=b), data, 1.0, {"k_or": k_or, "k_and": k_and},
                         backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_long_windows_over_many_blocks_match_the_exact_reference(backend):
    """Windows of 2..250 samples over 300: many blocks of the NumPy scan, every bit
    pattern of torch's doubling."""
    rng = np.random.default_rng(7)
    for w in (2, 3, 7, 16, 31, 64, 100, 129, 250):
        k = float(rng.choice((1.0, 10.0)))
        data = {"x": _mixed(rng, 300, k)}
        _check_exact(f"F[0,{w - 1}] x > 0", data, 1.0, {"k_or": k}, backend)


# ------------------------------------------------------------ the window operator itself
def _windows(x: np.ndarray, w: int, n: int) -> list[np.ndarray]:
    return [x[..., i : min(i + w, x.shape[-1])] for i in range(n)]


def _op(x: np.ndarray, k: float, w: int, n: int, backend: str, grad: bool = False):
    arr = torch.tensor(x, requires_grad=grad) if backend == "torch" else x
    out = Smooth(k_or=k).disj.window(namespace(arr), arr, w, n)
    return arr, out


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_window_mean_lies_in_its_window_range(backend):
    rng = np.random.default_rng(3)
    for w in (2, 5, 17, 40, 99, 160):
        for k in (0.5, 10.0, 1e3):
            x = _mixed(rng, 200, k)
            _, out = _op(x, k, w, 200, backend)
            out = np.asarray(out.detach() if backend == "torch" else out)
            lo = np.array([v.min() for v in _windows(x, w, 200)])
            hi = np.array([v.max() for v in _windows(x, w, 200)])
            bad = np.flatnonzero((out < lo) | (out > hi))
            assert bad.size == 0, (f"w={w} k={k}: window {bad[0]} mean {out[bad[0]]!r} "
                                   f"outside [{lo[bad[0]]!r}, {hi[bad[0]]!r}]")


def _exact_window(vals: np.ndarray, k: float, ops) -> float:
    if np.isnan(vals).any():
        return math.nan
    if not (vals > -math.inf).any():  # empty, or -inf only: no weight
        return -math.inf
    return float(ops.OR([ops.m.num(v) for v in vals]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_window_operator_matches_the_exact_mean_with_infinities(backend):
    """Batched rows with -inf (no weight), +inf (dominates), NaN (propagates) and
    windows clipped at the end (n = T: the last ones are short)."""
    rng = np.random.default_rng(11)
    for w in (3, 20, 33, 70):
        k = float(rng.choice((1.0, 10.0)))
        x = np.stack([_mixed(rng, 90, k) for _ in range(2)])
        x[0, rng.integers(0, 90, 6)] = -math.inf
        x[0, 40:40 + w + 2] = -math.inf  # some windows of -inf only
        x[1, rng.integers(0, 90, 2)] = math.inf
        x[1, int(rng.integers(0, 90))] = math.nan
        _, out = _op(x, k, w, 90, backend)
        out = np.asarray(out.detach() if backend == "torch" else out)
        ops = Ops("smooth", exact=True, k_or=k)
        for r in range(2):
            ref = np.array([_exact_window(v, k, ops) for v in _windows(x[r], w, 90)])
            np.testing.assert_array_equal(np.isnan(out[r]), np.isnan(ref))
            fin = np.isfinite(ref)
            np.testing.assert_array_equal(out[r][~fin & ~np.isnan(ref)],
                                          ref[~fin & ~np.isnan(ref)])
            scale = np.array([np.abs(v[np.isfinite(v)]).max(initial=0.0)
                              for v in _windows(x[r], w, 90)])
            err = np.abs(out[r][fin] - ref[fin])
            assert np.all(err <= ULPS * EPS * scale[fin] + 1e-12), (w, k, r, err.max())


def test_torch_window_gradients_are_the_analytic_ones():
    """d mean / d r_j = p_j (1 + k (r_j - mean)) with p the window's Boltzmann weights;
    finite everywhere (infinite inputs and outputs included), exact up to rounding."""
    rng = np.random.default_rng(5)
    for w in (4, 21, 64, 90):
        k = float(rng.choice((1.0, 10.0)))
        x = _mixed(rng, 120, k)
        x[rng.integers(0, 120, 3)] = -math.inf
        x[int(rng.integers(0, 120))] = math.inf
        c = rng.uniform(0.5, 1.5, size=120)
        arr, out = _op(x, k, w, 120, "torch", grad=True)
        fin = torch.isfinite(out.detach())
        (torch.where(fin, out, 0.0) * torch.tensor(c)).sum().backward()
        got = arr.grad.numpy()
        assert np.isfinite(got).all()
        want = np.zeros(120)
        mp = Ops("smooth", exact=True, k_or=k).m.mp  # in mpmath: r - mean at 1e14 needs it
        for i, v in enumerate(_windows(x, w, 120)):
            if not bool(fin[i]):
                continue
            ok = np.flatnonzero(np.isfinite(v))
            r = [mp.mpf(float(v[j])) for j in ok]
            top = max(r)
            e = [mp.exp(k * (q - top)) for q in r]
            total = sum(e)
            m = sum(q * f for q, f in zip(r, e, strict=True)) / total
            for j, q, f in zip(ok, r, e, strict=True):
                want[i + j] += c[i] * float(f / total * (1 + k * (q - m)))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12, err_msg=f"w={w} k={k}")


# ------------------------------------------------------------ the value at one time
@pytest.mark.parametrize("backend", BACKENDS)
def test_value_at_t0_equals_the_signals_first_sample(backend):
    """The value at t0 reduces each window directly (few windows); the signal takes
    the window routes: they must agree on mixed magnitudes, whatever the formula."""
    rng = random.Random(2)
    nrng = np.random.default_rng(2)
    specs = ["z < 0 R[0, 4] F[6, 9] z > v", "F[0, 30] z > 3", "G[0, 5] F[2, 40] (z > v)"]
    specs += [stlopt.to_text(random_formula(rng, depth=3, dt=1.0, smooth=True))
              for _ in range(30)]
    for spec in specs:
        f = stlopt.parse(spec)
        H = math.floor(horizon(f) + 1e-9)
        chans = sorted(channels(f)) or ["z"]
        T = H + int(nrng.integers(17, 60))
        data = {c: _mixed(nrng, T, 10.0) for c in chans}
        tr = Trace(_chans(data, backend), dt=1.0)
        at_t0 = float(robustness(f, tr, "smooth"))
        first = float(robustness(f, tr, "smooth", at="all").values[0])
        scale = float(np.abs(np.stack(list(data.values()))[:, : H + 1]).max())
        if math.isinf(at_t0):
            assert first == at_t0, spec
        else:
            assert abs(first - at_t0) <= 2 * ULPS * EPS * scale + 1e-12, (spec, at_t0, first)
