"""Trace composite BO: what it models (the formula's channels on a coarse grid that keeps
every window end point), the known function it composes (the evaluator's robustness,
exactly), and that its runs resume exactly."""

import re

import numpy as np
import pytest

import stlopt
from stlopt.optim.trace_objective import TraceObjective
from stlopt.stl import parse
from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import packaged_task
from stlopt.trace import Trace


def test_the_coarse_grid_keeps_every_window_end_point():
    f = parse("F[3, 4] x > 0.6 & G[0, 16] y < 0.3")
    tr = Trace.from_arrays(dt=0.01, x=np.zeros(1601), y=np.zeros(1601))
    obj = TraceObjective(f, "space", {}, tr)
    assert obj.names == ("x", "y")
    # at most 1600 / 100 = 16 samples per step, and 300, 400 and 1600 samples divisible
    # by it: gcd(300, 400, 1600) = 100, whose largest divisor <= 16 is 10
    assert obj.stride == 10
    for end in (3.0, 4.0, 16.0):
        assert abs(end / obj.dt - round(end / obj.dt)) < 1e-9
    assert obj.samples == 161 and obj.size == 322
    # a horizon of 0.75 s holds fewer than 100 samples: no coarsening
    g = parse("F[0.25, 0.75] x > 0")
    short = Trace.from_arrays(dt=0.01, x=np.zeros(101))
    assert TraceObjective(g, "space", {}, short).stride == 1


def test_the_composed_value_is_the_evaluators_on_the_grid():
    """On a trace that is its own coarse grid, the objective is the robustness itself,
    under every metric the formula allows; a batch of vectors gives a batch of values."""
    task = packaged_task("reach-stay")
    tr = task.make_env("planar").run(task.params_from(task.satisfying))
    for metric in ("space", "smooth", "lse", "new"):
        params = task.metric_params.get(metric, {})
        obj = TraceObjective(task.formula, metric, params, tr, bounds=task.channel_bounds)
        v = obj.reduce(tr)
        coarse = Trace.from_arrays(dt=obj.dt, bounds=obj.bounds,
                                   x=v[: obj.samples], y=v[obj.samples:])
        expected = stlopt.robustness(task.formula, coarse, metric, **params)
        assert float(obj(v[None, :])[0]) == pytest.approx(float(expected), abs=1e-12)
        batch = obj(np.stack([v, v + 0.5]))
        assert batch.shape == (2,) and batch[0] == pytest.approx(float(expected))
    # space robustness on the coarse grid is close to the full trace's
    space = TraceObjective(task.formula, "space", {}, tr)
    assert float(space(space.reduce(tr)[None])[0]) == pytest.approx(
        float(stlopt.robustness(task.formula, tr, "space")), abs=0.01)


def test_an_early_ended_episode_holds_its_last_sample():
    f = parse("F[0, 1] x > 0")
    full = Trace.from_arrays(dt=0.1, x=np.arange(11.0))
    obj = TraceObjective(f, "space", {}, full)
    short = Trace.from_arrays(dt=0.1, x=np.arange(4.0))
    assert obj.reduce(short)[-1] == 3.0 and obj.reduce(short).shape == obj.reduce(full).shape


def test_a_formula_channel_missing_from_the_trace_is_named():
    with pytest.raises(ValueError, match="no channel 'z'"):
        TraceObjective(parse("z > 0"), "space", {}, Trace.from_arrays(dt=0.1, x=np.zeros(3)))


def test_tbo_resumes_to_the_uninterrupted_evaluations():
    """The run loop tells tbo each trace as the store decodes it, so replaying stored
    evaluations rebuilds the same model and the resumed run asks the same points."""
    spec = RunConfig(packaged_task("reach-stay"), "space", "tbo", seed=3, budget=9)
    full = run_optimization(spec)
    resumed = run_optimization(spec, done=full.evaluations[:6])
    np.testing.assert_array_equal([e.x for e in resumed.evaluations],
                                  [e.x for e in full.evaluations])
    assert [e.value for e in resumed.evaluations] == [e.value for e in full.evaluations]


def test_tbo_batches_distinct_points():
    spec = RunConfig(packaged_task("paper"), "space", "tbo", seed=2, budget=10,
                     options={"batch": 3})
    xs = np.array([e.x for e in run_optimization(spec).evaluations])
    assert len(np.unique(xs.round(12), axis=0)) == 10


def test_tbo_without_its_trace_says_so():
    from stlopt.optim import make_optimizer

    opt = make_optimizer("tbo", 2, seed=0)
    x = opt.ask()
    with pytest.raises(ValueError, match="told the trace"):
        opt.tell(x, 0.0)


def test_a_weighted_log_ei_counts_only_the_weighted_samples():
    from stlopt.optim.acquisition import log_mean_softplus, log_sigmoid

    values = np.array([[1.0, 2.0], [1.0, 2.0]])
    weight = np.array([[0.0, -np.inf], [0.0, 0.0]])
    got = log_mean_softplus(values, 0.0, 1.0, log_weight=weight)
    softplus = np.log1p(np.exp([1.0, 2.0]))
    np.testing.assert_allclose(got, [np.log(softplus[0] / 2), np.log(softplus.mean())])
    np.testing.assert_allclose(log_sigmoid(np.array([0.0, 1000.0, -1000.0])),
                               [-np.log(2.0), 0.0, -1000.0])


def test_under_space_the_constraint_changes_nothing():
    """Space robustness's improvement over a satisfying best satisfies: with and without
    ``feasible`` a space run asks the same points."""
    runs = [run_optimization(RunConfig(packaged_task("obstacle"), "space", "tbo", seed=5,
                                       budget=10, options={"feasible": f}))
            for f in (True, False)]
    np.testing.assert_array_equal(*([e.x for e in r.evaluations] for r in runs))


def test_before_a_success_a_soft_metric_searches_by_space_robustness():
    """Until an evaluation satisfies, a smooth run's acquisition is the space run's
    (constrained EI's first phase), so both ask the same points up to the first success;
    afterwards smooth improves only among satisfying sampled traces."""
    spec = {"seed": 1, "budget": 14}
    smooth, space = (run_optimization(RunConfig(packaged_task("until"), m, "tbo", **spec))
                     for m in ("smooth", "space"))
    first = space.first_success
    assert first is not None and 6 < first <= 14  # past the initial design
    assert smooth.first_success == first
    np.testing.assert_array_equal([e.x for e in smooth.evaluations[:first]],
                                  [e.x for e in space.evaluations[:first]])


def test_the_chance_constraint_ranks_sure_candidates_by_ei_then_the_rest_by_probability():
    from stlopt.optim import make_optimizer

    opt = make_optimizer("tbo", 2, seed=0, confidence=0.8)
    order = opt._chance(np.array([5.0, 1.0, 3.0, 0.0, 9.0]),
                        np.array([0.5, 0.9, 0.85, 0.2, 0.75]))
    assert order.tolist() == [2, 1, 4, 0, 3]


@pytest.mark.parametrize("options, needle", [
    ({"confidence": True}, "'confidence' of optimizer 'tbo' must be a number in [0, 1], got True"),
    ({"blocks": False}, "'blocks' of optimizer 'tbo' must be an integer >= 1, got False"),
    ({"feasible": "yes"}, "'feasible' of optimizer 'tbo' must be true or false, got 'yes'"),
])
def test_a_bool_is_no_number_and_a_word_is_no_bool(options, needle):
    with pytest.raises(stlopt.Error, match=re.escape(needle)):
        stlopt.optimize("paper", optimizer="tbo", budget=2, options=options)


def test_before_a_success_each_choice_of_a_disjunction_is_searched():
    """either-or: the nominal starts in A, from which O blocks the way to C; searching
    only the whole specification improves towards O's edge and never tries B (tuning
    seeds 100 and 104: first success at evaluations 50 and 52), searching each choice
    too finds B (11 and 12; bench/tasks.py, `--option branches=...`)."""
    task = packaged_task("either-or")
    for seed in (100, 104):
        found = run_optimization(RunConfig(task, "space", "tbo", seed=seed, budget=20))
        assert found.first_success is not None and found.first_success <= 20
        stuck = run_optimization(RunConfig(task, "space", "tbo", seed=seed, budget=20,
                                           options={"branches": False}))
        assert stuck.first_success is None


def test_the_chance_constraint_asks_the_margin_the_grid_overestimated():
    """patrol under smooth robustness: its path satisfies by a hair (space robustness
    0.004), and the coarse grid the model reads says "satisfied" of executions that are
    not; trusting it, the run after its first success (evaluation 10) spends itself just
    outside the satisfying set (tuning seed 104: 6 of 30 satisfy); asking a sampled
    trace to clear the most the grid has overestimated any evaluation keeps it inside."""
    task = packaged_task("patrol")
    calibrated = run_optimization(RunConfig(task, "smooth", "tbo", seed=104, budget=30))
    trusting = run_optimization(RunConfig(task, "smooth", "tbo", seed=104, budget=30,
                                          options={"calibrate": False}))
    assert trusting.first_success == calibrated.first_success == 10
    assert sum(e.satisfied for e in trusting.evaluations) == 6
    assert sum(e.satisfied for e in calibrated.evaluations) >= 15
