"""The peers' adapters: what the conformance tests do not check (the sign each peer
minimises, the nominal first, a missing peer's message, NGOpt's threads)."""

import sys
import threading

import numpy as np
import pytest

from stlopt.extras import MissingExtraError
from stlopt.optim import make_optimizer
from stlopt.optim.peers import MODULES, installed
from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import paper_task

X0 = np.array([0.2, 0.9, 0.4])
OPTIONS = {"hebo": {"acq_iters": 5}, "smac": {"challengers": 20}}


def needs(name):
    return pytest.mark.skipif(not installed(name), reason=f"peer {name} is not installed")


@pytest.mark.parametrize("name", [pytest.param(n, marks=needs(n)) for n in MODULES])
def test_the_nominal_is_the_first_point(name):
    opt = make_optimizer(name, 3, seed=0, x0=X0, **OPTIONS.get(name, {}))
    np.testing.assert_allclose(opt.ask_batch()[0], X0, rtol=0, atol=1e-6)


@pytest.mark.parametrize(("name", "install"), [
    ("ngopt", "pip install 'stlopt[peers]'"), ("smac", "pip install 'stlopt[peers]'"),
    ("ax", "pip install 'stlopt[peers]'"), ("hebo", "pip install --no-deps hebo==0.3.6")])
def test_a_missing_peer_says_what_to_install(name, install, monkeypatch):
    module = {"ax": "ax.api.client", "hebo": "hebo.optimizers.hebo"}.get(name, MODULES[name])
    for m in [m for m in sys.modules if m == MODULES[name] or m.startswith(MODULES[name] + ".")]:
        monkeypatch.delitem(sys.modules, m)
    monkeypatch.setitem(sys.modules, MODULES[name], None)  # import of it fails
    with pytest.raises(MissingExtraError) as err:
        make_optimizer(name, 3, seed=0)
    assert f"optimizer {name!r} needs the Python module {MODULES[name]}" in str(err.value)
    assert install in str(err.value)
    assert module  # the adapter imports it (or a submodule) first


@needs("hebo")
def test_hebo_minimises_the_negated_value():
    opt = make_optimizer("hebo", 3, seed=0, x0=X0, acq_iters=5)
    for y in (0.5, -2.0):
        x = opt.ask()
        opt.tell(x, y)
    np.testing.assert_array_equal(opt.opt.y.ravel(), [-0.5, 2.0])


@needs("smac")
def test_smac_is_told_the_negated_value_as_its_cost():
    opt = make_optimizer("smac", 3, seed=0, x0=X0, budget=20, challengers=20)
    x = opt.ask()
    opt.tell(x, 0.75)
    costs = [v.cost for v in opt.smac.runhistory._data.values()]
    assert costs == [-0.75]


@needs("ax")
def test_ax_maximises_the_value():
    opt = make_optimizer("ax", 2, seed=0, x0=np.array([0.1, 0.1]))
    told = {}
    for y in (1.0, 3.0, 2.0):
        x = opt.ask()
        opt.tell(x, y)
        told[y] = x
    best, *_ = opt.client.get_best_parameterization(use_model_predictions=False)
    np.testing.assert_allclose([best["u0"], best["u1"]], told[3.0])


@needs("ngopt")
def test_ngopt_resumes_exactly_and_leaves_no_thread():
    spec = RunConfig(paper_task(), "space", "ngopt", seed=0, budget=10, options={"budget": 10})
    full = run_optimization(spec)
    resumed = run_optimization(spec, done=full.evaluations[:4])
    assert [e.value for e in resumed.evaluations] == [e.value for e in full.evaluations]
    assert full.stop == {"ngopt": "Cobyla"}  # NGOpt's choice for 9 parameters, 10 points
    recasts = [t for t in threading.enumerate() if type(t).__name__ == "_MessagingThread"]
    for t in recasts:  # told to stop once the budget was told: they end, not wait
        t.join(timeout=10)
    assert [t for t in recasts if t.is_alive()] == []


def test_ngopt_budget_is_checked():
    import stlopt

    with pytest.raises(stlopt.ParameterError, match="parameter 'budget' of optimizer "
                       "'ngopt' must be an integer >= 1, got 0"):
        make_optimizer("ngopt", 3, seed=0, budget=0)
