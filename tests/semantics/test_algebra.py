"""The algebraic laws each metric's registry entry declares (``MetricInfo.laws``), on
random formulas and traces (Hypothesis; the strategies of tests/test_fuzz.py):
negation, double negation, NNF invariance, ``G = !F!``, De Morgan and release as the
dual of until. Every metric in the registry is checked against the laws its entry
declares; what a metric is exempt from is said by its own entry, not by a list here
(smooth: no ``negation``, it is evaluated on the NNF; AGM: no De Morgan, dualities or
NNF, which fail where an argument is exactly 0). Values compared as whole signals."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import stlopt
from stlopt.semantics.registry import LAWS, METRICS
from stlopt.stl import nnf
from stlopt.stl.ast import Always, And, Eventually, Interval, Not, Or, Release, Until
from test_fuzz import cases

WINDOW = Interval(0.0, 2.0)


def sides(law: str, phi, psi):
    """The two formulas whose values the law says are equal (None: minus the first)."""
    return {
        "negation": (Not(phi), None),
        "double_negation": (Not(Not(phi)), phi),
        "nnf": (nnf(phi), phi),
        "g_dual": (Always(WINDOW, phi), Not(Eventually(WINDOW, Not(phi)))),
        "de_morgan": (Not(And((phi, psi))), Or((Not(phi), Not(psi)))),
        "release_dual": (Release(WINDOW, phi, psi), Not(Until(WINDOW, Not(phi), Not(psi)))),
    }[law]


def _signal(f, trace, metric):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return stlopt.robustness(f, trace, metric, at="all").values


def test_every_declared_law_is_a_known_one():
    for name, info in METRICS.items():
        assert info.laws <= set(LAWS), name


@pytest.mark.parametrize("metric", list(METRICS))
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(case=cases(), other=cases())
def test_the_metrics_declared_laws_hold(metric, case, other):
    phi, chans, dt, bounds = case
    psi = other[0]
    trace = stlopt.Trace(chans, dt=dt, bounds=bounds)
    for law in sorted(METRICS[metric].laws):
        left, right = sides(law, phi, psi)
        try:
            a = _signal(left, trace, metric)
            b = -_signal(phi, trace, metric) if right is None else _signal(right, trace, metric)
        except stlopt.Error:  # outside the metric's fragment, or beyond its range
            continue
        assert a.shape == b.shape, law
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12, err_msg=f"{metric}: {law}: "
                                   f"{LAWS[law]} fails for phi = {stlopt.to_text(phi)}, "
                                   f"psi = {stlopt.to_text(psi)}")


def test_the_laws_a_metric_does_not_declare_do_fail_for_it():
    """Not declaring a law is a claim too: smooth's negation and AGM's De Morgan have
    counterexamples (so the declarations are not merely cautious)."""
    trace = stlopt.Trace({"x": np.array([0.0, 0.5, -1.0]), "y": np.array([1.0, 0.0, 2.0])},
                         dt=1.0, bounds={"x": (-2.0, 2.0), "y": (-2.0, 3.0)})
    phi = stlopt.parse("x > 0 | y > 1")
    a = _signal(Not(phi), trace, "smooth")
    assert not np.allclose(a, -_signal(phi, trace, "smooth"))
    left, right = sides("de_morgan", stlopt.parse("x > 0"), stlopt.parse("y > 0"))
    assert not np.allclose(_signal(left, trace, "agm"), _signal(right, trace, "agm"))
