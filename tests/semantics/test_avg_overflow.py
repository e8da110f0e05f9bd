"""avg near the float maximum (issue 27, item 12): the sums of its running extremum
overflowed, so ``G[0,10] x > 1e306`` gave -inf where space gives -1e306 (and
``--at all`` reported NaN)."""

from __future__ import annotations

import numpy as np
import pytest

import stlopt


@pytest.mark.parametrize("spec, want", [
    ("G[0,10] x > 1e306", -1e306),     # constant: avg = space robustness
    ("F[0,10] x > -1e307", 1e307),
    ("F[0,10] x < -1.7e308", -1.7e308),
    ("G[0,10] x > 1e300", -1e300),
])
def test_a_constant_signal_near_the_float_maximum_scores_as_space(spec, want):
    tr = stlopt.Trace.from_arrays(dt=0.01, x=np.zeros(1001))
    assert stlopt.robustness(spec, tr, "avg") == want
    assert stlopt.robustness(spec, tr, "space") == want


def test_the_mean_of_huge_running_maxima_is_exact():
    # running max 1e307, 1.7e308, 1.7e308, 1.7e308: mean (1e307 + 3 * 1.7e308) / 4
    tr = stlopt.Trace.from_arrays(dt=1.0, x=[1e307, 1.7e308, 1.7e308, 5.0])
    want = (1e307 / 4 + 3 * (1.7e308 / 4))
    assert stlopt.robustness("F[0,3] x > 0", tr, "avg") == pytest.approx(want, rel=1e-15)
    assert stlopt.robustness("G[0,3] x > 0", tr, "avg") == 5.0


def test_every_time_point_is_finite():
    tr = stlopt.Trace.from_arrays(dt=0.01, x=np.linspace(-1, 1, 1001))
    values = np.asarray(stlopt.robustness("G[0,5] x > 1e306", tr, "avg", at="all").values)
    assert np.all(np.isfinite(values)) and np.all(values <= -1e306 + 1e291)


def test_ordinary_values_follow_the_definition():
    """The scaling applies only where the sums could overflow."""
    rng = np.random.default_rng(3)
    tr = stlopt.Trace.from_arrays(dt=0.1, x=rng.normal(size=200))
    F = np.asarray(stlopt.robustness("F[0,3] x > 0.5", tr, "avg", at="all").values)
    G = np.asarray(stlopt.robustness("G[0,3] x > -0.5", tr, "avg", at="all").values)
    # hand-computed at t = 0: mean over the 31-sample window of the running max of [r]+
    r = tr["x"][:31] - 0.5
    want = np.maximum.accumulate(r).clip(0).sum() / 31 if r.max() > 0 else r.max()
    assert F[0] == pytest.approx(want, rel=1e-15)
    assert np.all(np.isfinite(G))


def test_a_parameter_range_wider_than_a_float_is_refused_when_the_task_is_made():
    """Before: bounds of +-1e308 made every parameter NaN, and the message blamed the
    simulator ("returned a bad trace: channel 'x' holds NaN")."""
    from stlopt.tasks.task import TaskError

    def sim(p):
        return {"t": np.arange(3.0), "x": np.full(3, p["a"])}

    with pytest.raises(TaskError, match=r"parameter\[0\]: the range \[-1e\+308, 1e\+308\] is "
                                        r"wider than a float holds"):
        stlopt.Task(spec="F[0,1] x > 0.5", parameters=[("a", -1e308, 1e308, 0.0)],
                    simulate=sim)
    task = stlopt.Task(spec="F[0,1] x > 0.5", parameters=[("a", -8e307, 8e307, 0.0)],
                       simulate=sim)
    assert np.isfinite(task.from_unit(np.array([0.0, 0.5, 1.0])[:, None])).all()
