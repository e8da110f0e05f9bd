"""Contract tests run over every registered optimiser (Optuna-style conformance)."""

import numpy as np
import pytest

import stlopt
from stlopt.optim import OPTIMIZERS, make_optimizer
from stlopt.optim.peers import MODULES, installed
from stlopt.optim.trace_objective import TraceObjective
from stlopt.stl import parse
from stlopt.study import RunConfig, run_optimization
from stlopt.study.loop import RunError, first_success, success_rate
from stlopt.tasks import paper_task
from stlopt.trace import Trace

BLACK_BOX = ["random", "cma", "bo"]
ALGORITHMS = [  # "auto" picks one of them; a peer that is not installed is skipped
    pytest.param(n, marks=pytest.mark.skipif(n in MODULES and not installed(n),
                                             reason=f"peer {n} is not installed"))
    for n in OPTIMIZERS if not OPTIMIZERS[n].chooses]
FAST = {"bo-botorch": {"num_restarts": 2, "raw_samples": 64},
        "cbo": {"mc_samples": 32}, "hebo": {"acq_iters": 10}, "smac": {"challengers": 50}}
# a GP per suggestion: a shorter budget
SLOW = ("bo-botorch", "optuna-gp", "hebo", "smac", "ax")
# deterministic from the start point: what the registry declares unseeded (Adam), and
# NGOpt, which picks Cobyla for 4 parameters (tests/conformance: its seeds change nothing)
DETERMINISTIC = (*(n for n in OPTIMIZERS if not OPTIMIZERS[n].seeded), "ngopt")


def value_trace(y):
    return Trace.from_arrays(dt=0.1, y=np.full(3, y))


def sphere(x):
    return -float(np.sum((x - 0.7) ** 2))


def sphere_grad(x):
    return -2 * (x - 0.7)


def drive(name, f, budget, seed=0, dim=4):
    opt = make_optimizer(name, dim, seed=seed, x0=np.full(dim, 0.2), **FAST.get(name, {}))
    if opt.needs_parts:  # one part: the function itself
        opt.compose(lambda Z: Z[..., 0])
    if opt.needs_trace:  # the trace: the value as a channel, composed by "y > 0" at 0
        opt.compose_trace(TraceObjective(parse("y > 0"), "space", {}, value_trace(0.0)))
    xs, ys = [], []
    while len(xs) < budget:
        for x in opt.ask_batch()[: budget - len(xs)]:
            assert x.shape == (dim,) and np.all((x >= 0) & (x <= 1)), "stays in the box"
            y = f(x)
            if opt.needs_parts:
                opt.tell(x, y, parts=[y])
            elif opt.needs_trace:
                opt.tell(x, y, trace=value_trace(y))
            else:
                opt.tell(x, y, grad=sphere_grad(x) if opt.needs_gradient else None)
            xs.append(x)
            ys.append(y)
    return np.array(xs), np.array(ys)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_improves_on_a_known_function(name):
    budget = 30 if name in SLOW else 60
    _, ys = drive(name, sphere, budget)
    start = sphere(np.full(4, 0.2))
    assert ys.max() > start + 0.5  # start is -1.0; the optimum is 0
    if name != "random":
        assert ys.max() > -0.05


@pytest.mark.parametrize("name", ALGORITHMS)
def test_seeded_reproducibility(name):
    budget = 12
    a, _ = drive(name, sphere, budget, seed=5)
    b, _ = drive(name, sphere, budget, seed=5)
    np.testing.assert_array_equal(a, b)
    if name not in DETERMINISTIC:
        c, _ = drive(name, sphere, budget, seed=6)
        assert not np.array_equal(a, c)


def test_bad_options_name_themselves():
    with pytest.raises(stlopt.ParameterError, match=r"unknown parameter 'sigma' for optimizer "
                       r"'cma' \(did you mean 'sigma0'\?\); valid parameters: sigma0"):
        make_optimizer("cma", 3, seed=0, sigma=0.3)
    with pytest.raises(stlopt.ParameterError, match="parameter 'n_init' of optimizer 'bo' must "
                       "be an integer >= 1, got 0"):
        make_optimizer("bo", 3, seed=0, n_init=0)
    with pytest.raises(stlopt.ParameterError, match="must be one of logei, qlognei"):
        make_optimizer("bo-botorch", 3, seed=0, acquisition="ucb")
    with pytest.raises(stlopt.UnknownNameError, match=r"unknown optimizer 'cmaes' \(did you mean "
                       r"'cma'\?\); available optimizers: " + ", ".join(OPTIMIZERS)):
        make_optimizer("cmaes", 3, seed=0)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_small_run_on_the_planar_paper_task_beats_nominal(name):
    task = paper_task()
    result = run_optimization(RunConfig(task, "new", name, seed=1, budget=20,
                                      options=FAST.get(name, {})))
    nominal = stlopt.robustness(task.formula, task.make_env("planar").run(task.nominal), "new")
    assert result.best.value > nominal
    evs = result.evaluations
    assert len(evs) == 20 and [e.index for e in evs] == list(range(20))
    parts = {f"new_part{i}" for i in range(3)} if OPTIMIZERS[name].needs_parts else set()
    assert set(stlopt.METRICS) <= set(evs[0].values) <= {*stlopt.METRICS, "agm_clipped", *parts}
    assert all(e.values["new"] == e.value for e in evs)
    # satisfaction is the Boolean semantics, not the metric's sign
    from stlopt.study.loop import decode_trace

    for e in evs[:3]:
        assert e.satisfied == bool(stlopt.satisfied(task.formula, decode_trace(e.trace)))
    if name in ("random", "bo", "cbo", "tbo", "bo-botorch"):  # all start with the nominal
        np.testing.assert_allclose(evs[0].params, task.nominal)


def test_run_reproducible_and_trace_round_trip():
    task = paper_task()
    spec = RunConfig(task, "smooth", "cma", seed=3, budget=12)
    a, b = run_optimization(spec), run_optimization(spec)
    assert [e.value for e in a.evaluations] == [e.value for e in b.evaluations]
    from stlopt.study.loop import decode_trace

    tr = decode_trace(a.evaluations[0].trace)
    direct = task.make_env("planar").run(a.evaluations[0].params)
    assert tr.T == direct.T and np.abs(tr["x"] - direct["x"]).max() < 1e-5


def test_gradient_refusals():
    task = paper_task()
    with pytest.raises(RunError, match=r"needs a metric with gradients .*; 'avg' has none"):
        run_optimization(RunConfig(task, "avg", "gradient", seed=0, budget=2))
    with pytest.raises(RunError, match="needs a differentiable environment"):
        run_optimization(RunConfig(task, "smooth", "gradient", seed=0, budget=2, env="panda"))
    with pytest.raises(RunError, match="budget must be at least 1"):
        run_optimization(RunConfig(task, "smooth", "cma", seed=0, budget=0))


def test_sr_and_ts():
    assert success_rate([False, True, True, False]) == 0.5
    assert first_success([False, False, True]) == 3
    assert first_success([False, False]) is None
