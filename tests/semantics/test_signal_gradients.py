"""Gradients of the robustness signal (``at="all"``) on torch are finite everywhere.

Clipped windows at the trace end hold the identity (-inf for F and U, +inf for G and
R); before, its infinities reached ``log`` / ``exp`` / ``logaddexp`` / ``where`` in the
backward pass and made NaN gradients (e.g. NEW, ``F[1,2] x > 0``, at ``x[5]``). Every
differentiable metric, on F, G, U, R, nested and n-ary formulas and on random ones:
the backward pass of the whole signal (infinite entries included) is finite, and it
equals central finite differences wherever the signal is finite and smooth.
"""

from __future__ import annotations

import random
import warnings
import zlib

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness
from stlopt.properties.generate import random_formula
from stlopt.semantics.agm import NormalizationWarning

# every differentiable metric of the registry; sharpness chosen so finite differences
# resolve the gradient (a metric not listed here runs with its audit parameters)
PARAMS = {"lse": {"k": 3.0}, "smooth": {"k_or": 2.0, "k_and": 4.0}, "agm": {"scale": 4.0},
          "new": {"nu": 1.5}}
METRICS = {m: PARAMS.get(m, dict(stlopt.METRICS[m].audit_params))
           for m in stlopt.METRICS.differentiable()}
SPECS = ["F[1,2] x > 0", "G[1,2] x > 0", "x > 0 U[1,2] y < 1", "x > 0 R[1,2] y < 1",
         "F[0,1] G[1,2] x > 0", "G[0,2] F[1,3] (x > 0 | y > 0.5)",
         "G[0,3] (x > 0 | y < 1 | F[0,2] x > 0.1)",
         "(x > 0 | y < 1 | F[0,2] x > 0.1) & G[0,2] y < 3 & x > -3",
         "F[0,2] (x > 0 U[0,2] y > 0) & G[1,3] (y < 1 R[0,1] x > -1)",
         "!(F[2,4] x > 0.2) | G[0,1] (x > 0 & y > 0)"]


def _signal(spec, chans, metric):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NormalizationWarning)
        return robustness(spec, Trace.from_arrays(dt=1.0, **chans), metric, at="all",
                          **METRICS[metric]).values


def _check(spec, metric, data, fd=True):
    """``data``: channel name -> NumPy values. Returns (coordinates checked against
    finite differences, coordinates skipped at a kink)."""
    leaves = {c: torch.tensor(v, requires_grad=True) for c, v in data.items()}
    v = _signal(spec, leaves, metric)
    if not v.requires_grad:  # a formula over constants only
        return 0, 0
    v.backward(torch.ones_like(v))  # the whole signal, infinite entries included
    for c, t in leaves.items():
        g = t.grad if t.grad is not None else torch.zeros_like(t)
        assert bool(torch.isfinite(g).all()), \
            f"{metric} {stlopt.to_text(stlopt.parse(spec))}: non-finite d/d{c}: {g}"
    if not fd or metric == "space":
        return 0, 0
    finite = torch.isfinite(v.detach())
    if not bool(finite.any()):
        return 0, 0
    rng = np.random.default_rng(zlib.crc32(f"{metric}{stlopt.to_text(stlopt.parse(spec))}"
                                           .encode()))
    weights = torch.tensor(rng.uniform(0.5, 1.5, size=tuple(v.shape))) * finite

    def functional(values):
        return (torch.where(finite, values, 0.0) * weights).sum()

    for t in leaves.values():
        t.grad = None
    functional(_signal(spec, leaves, metric)).backward()
    names = list(data)
    checked = skipped = 0
    for c in names:
        grad = leaves[c].grad
        grad = np.zeros(data[c].shape) if grad is None else grad.numpy()
        for j in range(data[c].shape[-1]):
            est = []
            for h in (1e-5, 1e-6):
                up = {k: torch.tensor(a) for k, a in data.items()}
                down = {k: torch.tensor(a) for k, a in data.items()}
                up[c][j] += h
                down[c][j] -= h
                diff = functional(_signal(spec, up, metric)) - functional(
                    _signal(spec, down, metric))
                est.append(float(diff) / (2 * h))
            if abs(est[0] - est[1]) > 1e-6 * max(1.0, abs(est[1])):
                skipped += 1  # a kink (AGM's branch, NEW's minimum) within h
                continue
            checked += 1
            assert grad[j] == pytest.approx(est[1], rel=1e-5, abs=1e-6), \
                f"{metric} {spec}: d/d{c}[{j}] autograd {grad[j]} vs FD {est[1]}"
    return checked, skipped


def test_reported_case():
    x = torch.tensor([0.5, -1, 2, 0.3, -0.2, 1], dtype=torch.float64, requires_grad=True)
    sig = robustness("F[1,2] x > 0", Trace.from_arrays(dt=1.0, x=x), "new", at="all")
    sig.values.sum().backward()
    assert bool(torch.isfinite(x.grad).all()), x.grad
    assert float(x.grad[0]) == 0.0  # x[0] is in no window of F[1,2]


@pytest.mark.parametrize("metric", list(METRICS))
@pytest.mark.parametrize("spec", SPECS)
def test_signal_gradients_finite_and_match_finite_differences(metric, spec):
    rng = np.random.default_rng(zlib.crc32(spec.encode()))
    checked = skipped = 0
    for T in (6, 17):
        c, s = _check(spec, metric, {"x": rng.normal(size=T), "y": rng.normal(size=T)})
        checked, skipped = checked + c, skipped + s
    if metric != "space":
        assert checked >= 2 * skipped, (checked, skipped)


@pytest.mark.parametrize("metric", list(METRICS))
def test_random_formulas_have_finite_signal_gradients(metric):
    rng = random.Random(zlib.crc32(metric.encode()))
    nrng = np.random.default_rng(zlib.crc32(metric.encode()))
    for i in range(40):
        f = random_formula(rng, depth=3, dt=1.0, smooth=True)
        T = int(nrng.integers(3, 14))
        data = {c: nrng.normal(size=T) for c in "xyz"}
        _check(f, metric, data, fd=i % 4 == 0)


@pytest.mark.parametrize("metric", list(METRICS))
def test_batched_signal_gradients_are_finite(metric):
    rng = np.random.default_rng(5)
    x = torch.tensor(rng.normal(size=(3, 40)), requires_grad=True)
    y = torch.tensor(rng.normal(size=(3, 40)), requires_grad=True)
    spec = "F[0,5] (x > 0 & G[2,6] y < 1) | (x > 0.2 U[1,4] y > 0) | G[3,30] x > -2"
    v = _signal(spec, {"x": x, "y": y}, metric)
    v.backward(torch.ones_like(v))
    assert bool(torch.isfinite(x.grad).all()) and bool(torch.isfinite(y.grad).all())
