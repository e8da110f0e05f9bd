"""stlpy's scenarios as packaged tasks (issue 22): the generated files are current, the
specifications are stlpy's (the same space robustness as stlpy's formula objects on any
trace, the random layouts drawn as stlpy draws them), and the two tasks of a scenario
share start, bounds and specification. The suite's own test (test_suite.py) checks each
task's nominal violates and its known plan satisfies."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

import stlopt
from stlopt.tasks import packaged_task, packaged_tasks
from stlopt.tasks.stlpy import (
    SCENARIOS,
    known_controls,
    main,
    random_multitarget_regions,
    stepping_stones_regions,
    task_texts,
    write_suite,
)

NAMES = [n.removesuffix(".toml") for n in task_texts()]


def _stlpy_benchmarks():
    pytest.importorskip("stlpy", reason="stlpy is not installed (the stlpy extra)")
    with contextlib.redirect_stdout(io.StringIO()):
        import stlpy.benchmarks as benchmarks
    return benchmarks


def test_the_generated_files_are_current():
    """`python -m stlopt.tasks.stlpy` writes them; a stale one fails here, naming it."""
    assert write_suite(check=True) == []
    assert main(["--check"]) == 0


def test_every_generated_task_is_packaged_with_the_scenarios_sizes():
    assert set(NAMES) <= set(packaged_tasks())
    assert {"stlpy-reach-avoid", "stlpy-either-or", "stlpy-narrow-passage",
            "stlpy-multitarget", "stlpy-stepping-stones",
            "stlpy-nonlinear-reach-avoid"} <= set(NAMES)
    ra = packaged_task("stlpy-reach-avoid")
    assert ra.dim == 22 and ra.environment == "double-integrator"  # T = 10: 11 steps x 2
    assert np.all(ra.lower == -0.5) and np.all(ra.upper == 0.5)
    assert ra.env_settings["double-integrator"] == {"start": [1, 2], "steps": 10}
    uni = packaged_task("stlpy-nonlinear-reach-avoid")
    assert uni.dim == 32 and uni.param_names[:2] == ("v0", "omega0")
    assert (uni.lower[0], uni.upper[0], uni.lower[1], uni.upper[1]) == (0, 10, -5, 5)
    wp = packaged_task("stlpy-reach-avoid-waypoints")
    assert wp.dim == 6 and wp.spec == ra.spec
    assert wp.env_settings["double-integrator-waypoints"]["u_max"] == 0.5


@pytest.mark.parametrize("name", [n for n in NAMES if not n.endswith("-waypoints")])
def test_the_waypoint_task_is_the_same_problem(name):
    """Its specification and start are the controls task's; its known plan's controls
    are the controls task's known set (when the plan is the source)."""
    s = SCENARIOS[name.removeprefix("stlpy-")]
    ctl = packaged_task(name)
    if not s.known_plan:
        assert f"{name}-waypoints" not in packaged_tasks()
        return
    wp = packaged_task(f"{name}-waypoints")
    assert wp.formula == ctl.formula
    a = wp.make_env().run(wp.params_from(wp.satisfying))
    b = ctl.make_env().run(ctl.params_from(ctl.satisfying))
    # the controls are rounded to 1e-4 (errors e <= 5e-5). Double integrator: x[k] moves
    # by sum_j (k - 1 - j) e <= e T^2 / 2. Unicycle: the heading by dt T e, so each step
    # by dt (e + v_max dt T e), x[T] by T times that.
    e, T, dt = 5e-5, s.steps, s.dt
    unicycle = T * dt * (e + s.u_bounds[0][1] * dt * T * e)
    tol = unicycle if s.system == "unicycle" else e * T * T / 2
    for c in ("x", "y"):
        np.testing.assert_allclose(a[c], b[c], atol=tol + 1e-12)
    u = known_controls(s)
    assert np.all(u >= ctl.lower.reshape(-1, 2)) and np.all(u <= ctl.upper.reshape(-1, 2))


def test_random_layouts_are_stlpys():
    benchmarks = _stlpy_benchmarks()
    sc = benchmarks.RandomMultitarget(1, 5, 2, 25, seed=0)
    obstacles, groups = random_multitarget_regions(1, 5, 2, seed=0)
    assert obstacles == sc.obstacles and groups == sc.targets
    assert stepping_stones_regions(15, seed=1) == benchmarks.SteppingStones(15, 15,
                                                                            seed=1).stones


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_space_robustness_is_stlpys(name):
    """On random control sequences and on the known plan: stlopt's space robustness of
    the task's formula on its environment's trace equals stlpy's of its own
    specification on the same output signal."""
    benchmarks = _stlpy_benchmarks()
    s = SCENARIOS[name]
    spec = getattr(benchmarks, s.stlpy_class)(**s.stlpy_args).GetSpecification()
    tn = f"stlpy-{name}"
    if tn in packaged_tasks():
        task = packaged_task(tn)
    else:  # a scenario without a packaged task: its text, loaded
        from stlopt.tasks.files import task_from_toml
        from stlopt.tasks.stlpy import _controls_text

        task = task_from_toml(_controls_text(s), source=tn)
    env = task.make_env()
    rng = np.random.default_rng(7)
    P = task.from_unit(rng.uniform(size=(40, task.dim)))
    # and controls that move towards the workspace's middle (random ones mostly leave it)
    P[20:] *= 0.2
    if task.satisfying:
        P[0] = task.params_from(task.satisfying)
    tb = env.run_batch(P)
    ours = np.asarray(stlopt.robustness(task.formula, tb, "space"))
    for i in range(len(P)):
        y = np.stack([tb[c][i] for c in env.channels])
        theirs = float(spec.robustness(y, 0)[0])
        assert ours[i] == pytest.approx(theirs, abs=1e-9), (name, i)
    if task.satisfying:
        assert ours[0] > 0


def test_translated_specifications_agree_with_the_written_ones():
    """`from_stlpy` of stlpy's own object, against the task's hand-written formula, on
    the same traces (the two translations of one scenario)."""
    benchmarks = _stlpy_benchmarks()
    s = SCENARIOS["either-or"]
    spec = benchmarks.EitherOr(**s.stlpy_args).GetSpecification()
    task = packaged_task("stlpy-either-or")
    theirs = stlopt.from_stlpy(spec, channels=task.make_env().channels)
    rng = np.random.default_rng(3)
    tb = task.make_env().run_batch(task.from_unit(rng.uniform(size=(30, task.dim))) * 0.3)
    np.testing.assert_allclose(np.asarray(stlopt.robustness(theirs, tb, "space")),
                               np.asarray(stlopt.robustness(task.formula, tb, "space")),
                               atol=1e-12)
