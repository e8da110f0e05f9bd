"""optimizer="auto": the default chooses an algorithm from the run, stores why, and runs
exactly what it chose."""

import numpy as np
import pytest

import stlopt
from stlopt.optim import make_optimizer
from stlopt.optim.auto import MAX_BO_BUDGET, MAX_BO_DIM, choose
from stlopt.study import RunConfig, run_optimization
from stlopt.study.loop import RunError
from stlopt.tasks import packaged_task


@pytest.mark.parametrize(("dim", "budget", "metric", "diff", "expected"), [
    (9, 60, "space", False, "tbo"),
    (MAX_BO_DIM, MAX_BO_BUDGET, "smooth", True, "tbo"),
    (MAX_BO_DIM + 1, 60, "space", False, "cma"),
    (MAX_BO_DIM + 1, 60, "smooth", True, "gradient"),
    (MAX_BO_DIM + 1, 60, "avg", True, "cma"),  # avg has no gradient to follow
    (9, MAX_BO_BUDGET + 1, "space", False, "cma"),
])
def test_the_rules(dim, budget, metric, diff, expected):
    c = choose(dim=dim, budget=budget, metric=metric, differentiable=diff)
    assert c.optimizer == expected
    assert str(dim) in c.reason or str(budget) in c.reason


def test_auto_runs_what_it_chose_and_stores_why():
    task = packaged_task("paper")
    auto = run_optimization(RunConfig(task, "space", "auto", seed=4, budget=8))
    chosen = auto.stop["auto"]
    assert chosen["optimizer"] == "tbo" and "9 parameters" in chosen["reason"]
    named = run_optimization(RunConfig(task, "space", "tbo", seed=4, budget=8))
    np.testing.assert_array_equal([e.x for e in auto.evaluations],
                                  [e.x for e in named.evaluations])
    assert "auto" not in named.stop


def test_auto_refuses_options_and_direct_construction():
    task = packaged_task("paper")
    with pytest.raises(RunError, match=r"optimizer 'auto' takes no options .* to set sigma0"):
        run_optimization(RunConfig(task, "space", "auto", seed=0, budget=2,
                                   options={"sigma0": 0.1}))
    with pytest.raises(stlopt.Error, match="chosen by the run"):
        make_optimizer("auto", 3, seed=0)


def test_api_default_is_auto():
    r = stlopt.optimize(packaged_task("paper"), budget=3, seed=1)
    assert r.config.optimizer == "auto" and r.stop["auto"]["optimizer"] == "tbo"
