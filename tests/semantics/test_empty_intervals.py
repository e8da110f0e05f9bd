"""An operator whose interval holds no sample offset at the trace's dt is an error.

The rule (one for every metric, both backends, Boolean satisfaction, and a value at
t0, at a time or the whole signal): ``[a, b]`` must contain some ``k dt`` (tolerance
1e-9 dt, the same as the window's); else `EvaluationError` naming the operator, its
interval, the dt and the operator's position. Before, the value at one time took the
empty window's identity (-inf / +inf: "satisfied" for G) while the signal's until
rounded the interval outwards.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness, satisfied

AT = [None, 0.2, "all"]


def _trace(backend: str, dt: float = 0.1, T: int = 30) -> Trace:
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=T), rng.normal(size=T)
    if backend == "torch":
        x, y = torch.tensor(x), torch.tensor(y)
    return Trace.from_arrays(dt=dt, x=x, y=y, bounds={"x": (-4, 4), "y": (-4, 4)})


SPECS = {  # spec -> (operator text in the message, position)
    "x > 0 U[0.34, 0.38] y > 0": ("U[0.34, 0.38]", "the top"),
    "x > 0 R[0.34, 0.38] y > 0": ("R[0.34, 0.38]", "the top"),
    "F[0.31, 0.39] x > 0": ("F[0.31, 0.39]", "the top"),
    "y > 0 & G[0.01, 0.02] x > 0": ("G[0.01, 0.02]", "And[1]"),
    "F[0, 1] !G[0.15, 0.19] x > 0": ("G[0.15, 0.19]", "Eventually[0] > Not[0]"),
}


@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize("metric", list(stlopt.METRICS))
@pytest.mark.parametrize("spec", list(SPECS))
def test_interval_without_a_sample_is_an_error(backend, metric, spec):
    op, where = SPECS[spec]
    tr = _trace(backend)
    for at in AT:
        with pytest.raises(stlopt.EvaluationError) as info:
            robustness(spec, tr, metric, at=at)
        msg = str(info.value)
        assert msg.startswith(f"{op} holds no sample at dt = 0.1 s: widen the interval or "
                              "resample"), msg
        assert f"at {where}" in msg, msg


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_satisfied_follows_the_same_rule(backend):
    for spec in SPECS:
        for at in AT:
            with pytest.raises(stlopt.EvaluationError, match=r"holds no sample at dt = 0\.1 s"):
                satisfied(spec, _trace(backend), at=at)


def test_reported_case_at_100_hz():
    tr = Trace.from_arrays(dt=0.01, x=np.zeros(300))
    with pytest.raises(stlopt.EvaluationError) as info:
        robustness("G[0.001, 0.002] x > 100", tr)
    assert str(info.value) == ("G[0.001, 0.002] holds no sample at dt = 0.01 s: widen the "
                               "interval or resample (the operator at the top: "
                               "'G[0.001, 0.002] x > 100')")
    with pytest.raises(stlopt.EvaluationError, match=r"G\[0.001, 0.002\] holds no sample"):
        satisfied("G[0.001, 0.002] x > 100", tr)


def test_intervals_that_hold_a_sample_within_the_tolerance_still_work():
    """[0.3, 0.3] at dt 0.1 holds offset 3 (0.1 * 3 = 0.30000000000000004), and so on:
    the tolerance of the windows (1e-9 dt) is the rule's tolerance."""
    x = np.arange(10.0)
    tr = Trace.from_arrays(dt=0.1, x=x, y=-x)
    assert robustness("F[0.3, 0.3] x > 0", tr) == 3.0
    assert robustness("G[0.34, 0.4] x > 0", tr) == 4.0
    assert robustness("F[0.30000000001, 0.30000000002] x > 0", tr) == 3.0
    assert robustness("x > -1 U[0.2, 0.2] y < -1", tr) == 1.0
    sig = robustness("F[0.2, 0.2] x > 0", tr, at="all").values
    np.testing.assert_array_equal(sig, [*x[2:], -np.inf, -np.inf])
