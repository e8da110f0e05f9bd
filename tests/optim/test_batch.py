"""Batches: ask_batch(q) in the run loop, simulated on threads, replayed on resume."""

from __future__ import annotations

import pytest

import stlopt
from stlopt.study import RunConfig, run_optimization
from stlopt.tasks import paper_task


def _values(result):
    return [(e.x.tolist(), e.value) for e in result.evaluations]


@pytest.mark.parametrize("optimizer,options", [("cma", {"popsize": 4}),
                                               ("bo", {"batch": 3}),
                                               ("cbo", {"batch": 2, "mc_samples": 32})])
def test_threads_do_not_change_a_run(optimizer, options):
    spec = RunConfig(paper_task(), "space", optimizer, seed=2, budget=11, options=options)
    one = run_optimization(spec)
    many = run_optimization(spec, threads=3)
    assert _values(one) == _values(many)
    assert len(one.evaluations) == 11


def test_a_batched_run_resumes_mid_batch_exactly():
    spec = RunConfig(paper_task(), "smooth", "bo", seed=1, budget=10, options={"batch": 3})
    full = run_optimization(spec)
    resumed = run_optimization(spec, done=full.evaluations[:7], threads=2)
    assert _values(resumed) == _values(full)


def test_batches_differ_from_single_suggestions_after_the_design():
    task = paper_task()
    a = run_optimization(RunConfig(task, "space", "bo", seed=0, budget=8))
    b = run_optimization(RunConfig(task, "space", "bo", seed=0, budget=8,
                                   options={"batch": 2}))
    assert _values(a)[:5] == _values(b)[:5]  # the initial design
    assert _values(a)[5:] != _values(b)[5:]


def test_bad_threads_are_refused():
    task = paper_task()
    with pytest.raises(stlopt.Error, match="threads must be an integer >= 1, got 0"):
        stlopt.optimize(task, budget=2, threads=0)
