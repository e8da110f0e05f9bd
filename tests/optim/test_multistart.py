"""Multi-start Adam in one torch batch: it solves stlpy's reach-avoid scenario from
random starts, a start's path does not depend on the others in its batch, and what it
cannot do is refused with a reason."""

import numpy as np
import pytest

pytest.importorskip("torch")

from stlopt.optim.multistart import MultistartError, multistart_adam, start_point
from stlopt.semantics import robustness, satisfied
from stlopt.tasks import packaged_task


def test_it_solves_reach_avoid_and_reports_what_it_found():
    task = packaged_task("stlpy-reach-avoid")
    r = multistart_adam(task, "lse", starts=4, steps=300)
    assert r.params.shape == (4, task.dim) and r.success_rate == 1.0
    # the reported robustness is the found parameters' own, on the task's environment
    tr = task.make_env().run(r.params[0])
    assert r.robustness[0] == pytest.approx(float(robustness(task.formula, tr, "space")))
    assert r.satisfied[0] == satisfied(task.formula, tr)
    assert np.all(r.params >= task.lower) and np.all(r.params <= task.upper)
    # a start stops at its first satisfying step
    assert np.all((r.steps >= 1) & (r.steps < 300))


def test_a_start_is_the_same_whatever_the_batch():
    task = packaged_task("stlpy-reach-avoid")
    two = multistart_adam(task, "space", starts=2, steps=15, stop_at_success=False)
    four = multistart_adam(task, "space", starts=4, steps=15, stop_at_success=False)
    np.testing.assert_allclose(two.params, four.params[:2], rtol=0, atol=1e-9)
    assert np.array_equal(start_point(1, 3), start_point(1, 3))
    assert not np.array_equal(start_point(1, 3), start_point(1, 3, seed=1))


def test_what_it_cannot_do_is_refused():
    task = packaged_task("stlpy-reach-avoid")
    with pytest.raises(MultistartError, match="metric 'time' has no useful gradient"):
        multistart_adam(task, "time")
    with pytest.raises(MultistartError, match="starts must be an integer >= 1"):
        multistart_adam(task, starts=0)
    with pytest.raises(MultistartError, match="lr must be a number > 0"):
        multistart_adam(task, lr=float("nan"))
    with pytest.raises(MultistartError, match="not differentiable"):
        multistart_adam(packaged_task("panda-3d"), env="panda")
