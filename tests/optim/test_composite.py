"""Composite BO: the parts it is told are the formula's top-level sub-formulas as the
metric evaluates them, their AND / OR under the metric is the value, and it runs on any
formula the evaluator accepts (nested, until, a single predicate) and both environments."""

from __future__ import annotations

import numpy as np
import pytest

import stlopt
from stlopt.episodes import SATISFYING
from stlopt.semantics.evaluator import combine_parts, robustness_parts
from stlopt.study.loop import RunConfig, RunError, run_optimization
from stlopt.tasks import paper_task
from stlopt.tasks.files import task_from_toml

pytest.importorskip("botorch")


@pytest.mark.parametrize("metric", list(stlopt.METRICS))
def test_parts_compose_to_the_value_under_every_metric(metric):
    task = paper_task()
    env = task.make_env()
    for p in (task.nominal, task.params_from(SATISFYING)):
        tr = env.run(p)
        op, parts = robustness_parts(task.formula, tr, metric)
        assert op == "and" and len(parts) == 3
        # each part is the robustness of its conjunct alone (no metric here shares state
        # across conjuncts)
        for part, sub in zip(parts, task.formula.children, strict=True):
            assert float(part) == pytest.approx(float(stlopt.robustness(sub, tr, metric)),
                                                rel=1e-12, abs=1e-12)
        assert float(combine_parts(metric, op, parts)) == float(
            stlopt.robustness(task.formula, tr, metric))


def test_a_single_predicate_is_one_part_and_or_is_composed_by_or():
    tr = stlopt.Trace.from_arrays(dt=0.5, x=[0.1, 0.9, 0.3])
    assert robustness_parts("x > 0.5", tr) == (None, [pytest.approx(-0.4)])
    op, parts = robustness_parts("x > 0.5 | x < 0", tr)
    assert op == "or" and [float(v) for v in parts] == [pytest.approx(-0.4),
                                                         pytest.approx(-0.1)]
    # smooth sees the NNF: !(a & b) is split as the OR of the negations
    op, parts = robustness_parts("!(x > 0.5 & x < 0)", tr, "smooth")
    assert op == "or" and len(parts) == 2


SHAPES = {
    "nested": "F[3, 6] (x > 0.6 & G[0, 1] y > 0.1) | G[10, 12] (x < 0.45 & y < 0.0)",
    "until": "(y > -0.1 U[0, 8] x > 0.65) & F[9, 14] y < -0.15",
    "single": "F[2, 14] x > 0.7",
}


@pytest.mark.parametrize("shape", list(SHAPES))
def test_cbo_runs_on_any_formula_shape(shape):
    paper = paper_task()
    text = paper.text.replace(paper.spec, SHAPES[shape]).replace(
        'spec = """\n"""', f'spec = "{SHAPES[shape]}"')
    task = task_from_toml(text.split("spec = ")[0] + f'spec = "{SHAPES[shape]}"\n'
                          + text.split('"""', 2)[2])
    spec = RunConfig(task, "space", "cbo", seed=0, budget=5, options={"n_init": 3,
                                                                       "num_restarts": 1,
                                                                       "raw_samples": 16,
                                                                       "mc_samples": 16})
    result = run_optimization(spec)
    assert len(result.evaluations) == 5
    again = run_optimization(spec)  # seeded: the same suggestions
    assert [e.value for e in again.evaluations] == [e.value for e in result.evaluations]
    # resume: the stored evaluations are replayed (parts recomputed from their traces)
    resumed = run_optimization(spec, done=result.evaluations[:4])
    assert [e.value for e in resumed.evaluations] == [e.value for e in result.evaluations]


def test_cbo_on_the_panda():
    pytest.importorskip("mujoco")
    spec = RunConfig(paper_task(), "smooth", "cbo", seed=0, budget=3, env="panda",
                     options={"n_init": 2, "num_restarts": 1, "raw_samples": 16,
                              "mc_samples": 16})
    result = run_optimization(spec)
    assert len(result.evaluations) == 3 and np.isfinite(result.best.value)


def test_cbo_refuses_parts_that_do_not_compose(monkeypatch):
    import stlopt.semantics.evaluator as ev

    monkeypatch.setattr(ev, "combine_parts", lambda metric, op, parts, **kw: 123.0)
    spec = RunConfig(paper_task(), "space", "cbo", seed=0, budget=2, options={"n_init": 2})
    with pytest.raises(RunError, match="is not the formula's value"):
        run_optimization(spec)
