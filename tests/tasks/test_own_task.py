"""A user's own task: a plain Python function as the simulator (`stlopt.Task` and
`stlopt.optimize`), an environment from an installed package's entry point or a
``"package.module:factory"`` name, and parameterisations of other shapes."""

from __future__ import annotations

import math
import sys
import textwrap

import numpy as np
import pytest

import stlopt
from stlopt.cli import main
from stlopt.envs import ENVIRONMENTS
from stlopt.semantics import robustness, satisfied
from stlopt.study.store import Store
from stlopt.tasks import paper_task
from stlopt.tasks.files import task_from_toml
from stlopt.tasks.task import TaskError

SPEC = "F[1, 2] x > 1.2 & G[0, 5] x < 2"
PARAMS = [("gain", 0.0, 2.0, 0.1), ("offset", -1.0, 1.0, 0.0)]
T = np.arange(51) * 0.1


def wave(p: dict[str, float]) -> dict[str, np.ndarray]:
    """x = gain sin t + offset: satisfied where gain sin t + offset exceeds 1.2 within
    [1, 2] s and stays below 2."""
    return {"t": T, "x": p["gain"] * np.sin(T) + p["offset"]}


def wave_task(**kw):
    return stlopt.Task(spec=SPEC, parameters=PARAMS, simulate=wave, **kw)


def test_a_plain_function_is_a_task():
    task = wave_task()
    assert task.param_names == ("gain", "offset") and task.name == "wave"
    assert task.environment == "python:test_own_task:wave"
    tr = task.make_env().run(np.array([1.5, 0.0]))
    np.testing.assert_array_equal(tr["x"], 1.5 * np.sin(T))
    # by hand: max over [1, 2] s of 1.5 sin t is 1.5 (t = 1.6), 1.5 - 1.2 = 0.3; the G
    # conjunct is 2 - 1.5 = 0.5, so space robustness is 0.3
    assert robustness(task.formula, tr, "space") == pytest.approx(0.3, abs=1e-3)
    assert not satisfied(task.formula, task.make_env().run(task.nominal))


@pytest.mark.parametrize("optimizer", ["bo", "cma"])
def test_optimize_a_plain_function_end_to_end(optimizer):
    task = wave_task()
    result = stlopt.optimize(task, metric="space", optimizer=optimizer, budget=14, seed=1)
    assert len(result.evaluations) == 14
    for ev in result.evaluations:  # every stored value is the metric of its own trace
        tr = task.make_env().run(ev.params)
        assert ev.value == robustness(task.formula, tr, "space")
        assert ev.satisfied == satisfied(task.formula, tr)
        assert np.all(task.lower <= ev.params) and np.all(ev.params <= task.upper)
    assert result.best.value == max(e.value for e in result.evaluations)
    assert result.best_params == dict(zip(task.param_names, result.best.params, strict=True))
    sat = [e.satisfied for e in result.evaluations]
    assert result.success_rate == sum(sat) / 14
    assert result.first_success == (sat.index(True) + 1 if any(sat) else None)
    # the same seed gives the same run
    again = stlopt.optimize(task, metric="space", optimizer=optimizer, budget=14, seed=1)
    assert [e.value for e in again.evaluations] == [e.value for e in result.evaluations]


def test_bo_finds_the_easy_wave():
    result = stlopt.optimize(wave_task(), metric="space", optimizer="bo", budget=20, seed=0)
    assert result.first_success is not None and result.best.value > 0.1


def test_optimize_with_a_database_stores_resumes_and_checks_identity(tmp_path):
    db = tmp_path / "own.db"
    task = wave_task()
    first = stlopt.optimize(task, metric="space", optimizer="random", budget=6, seed=2, db=db)
    with Store(db, readonly=True) as store:
        (study,) = store.studies()
        assert study["name"] == "optimize-wave-python:test_own_task:wave"
    again = stlopt.optimize(task, metric="space", optimizer="random", budget=6, seed=2, db=db)
    assert [e.value for e in again.evaluations] == [e.value for e in first.evaluations]

    def wave(p):  # same name, another body: another simulator, so another run
        return {"t": T, "x": 2 * p["gain"] * np.sin(T) + p["offset"]}

    wave.__qualname__ = "wave"  # as if the user had edited the function in place
    changed = stlopt.Task(spec=SPEC, parameters=PARAMS, simulate=wave)
    with pytest.raises(stlopt.Error, match="simulate source sha256"):
        stlopt.optimize(changed, metric="space", optimizer="random", budget=6, seed=2, db=db)
    with pytest.raises(stlopt.Error, match="give db= too"):
        stlopt.optimize(task, study="x")
    with pytest.raises(stlopt.Error, match="an integer number of evaluations, got '6'"):
        stlopt.optimize(task, budget="6")


def test_a_stored_python_task_reads_back_detached():
    task = wave_task(channel_bounds={"x": (-3, 3)}, metric_params={"lse": {"k": 5}})
    back = task_from_toml(task.text, source="stored")
    assert back.param_names == task.param_names and back.spec == task.spec
    assert back.channel_bounds == {"x": (-3.0, 3.0)} and back.metric_params == {"lse": {"k": 5}}
    np.testing.assert_array_equal(back.nominal, task.nominal)
    with pytest.raises(TaskError, match="the Python function test_own_task:wave; make the"):
        back.make_env()


def test_simulate_forms_dt_trace_and_batch():
    calls = []

    def sim(p):
        return {"x": np.full(11, p["a"])}

    def batch(p):
        calls.append(p["a"].shape)
        return stlopt.Trace.from_arrays(dt=0.5, x=np.repeat(p["a"][:, None], 11, axis=1))

    with pytest.raises(TaskError, match=r"without a time entry 't'.*dt=STEP"):
        stlopt.Task(spec="F[0, 1] x > 0.5", parameters=[("a", 0, 1)], simulate=sim
                    ).make_env().run(np.array([0.2]))
    task = stlopt.Task(spec="F[0, 1] x > 0.5", parameters=[("a", 0, 1)], simulate=sim, dt=0.5,
                       simulate_batch=batch)
    assert task.make_env().run(np.array([0.7]))["x"].tolist() == [0.7] * 11
    tr = task.make_env().run_batch(np.array([[0.1], [0.9]]))
    assert tr.batch_shape == (2,) and calls == [(2,)]
    # without a batched form, episodes are stacked
    plain = stlopt.Task(spec="F[0, 1] x > 0.5", parameters=[("a", 0, 1)], simulate=sim, dt=0.5)
    assert plain.make_env().run_batch(np.array([[0.1], [0.9]])).batch_shape == (2,)


@pytest.mark.parametrize("kwargs, message", [
    ({"parameters": []}, "parameter: expected a non-empty list"),
    ({"parameters": [("a", 1, 0)]}, r"parameter\[0\]: lower \(1\) must be below upper \(0\)"),
    ({"parameters": [("a", 0, 1, 2)]}, r"parameter\[0\].nominal: 2 is outside \[0, 1\]"),
    ({"parameters": [("a", 0, math.nan)]}, r"parameter\[0\].upper: expected a finite number"),
    ({"parameters": [("a", 0, 1), ("a", 0, 1)]}, "duplicate parameter name 'a'"),
    ({"parameters": [("a b", 0, 1)]}, r"parameter\[0\].name: expected a name"),
    ({"parameters": [{"name": "a", "lower": 0, "uper": 1}]}, "unknown key.*did you mean 'upper'"),
    ({"simulate": 3}, "simulate= .* must be functions"),
    ({"dt": -1}, "dt must be a finite number of seconds > 0"),
    ({"environment": "planar"}, "give simulate= or environment=, not both"),
    ({"spec": 42}, "spec: expected specification text"),
    ({"spec": "F[0, 1] x >"}, "task.spec:1:"),
    ({"metric_params": {"lse": {"k": -1}}}, "metrics.lse: parameter 'k'"),
    ({"satisfying": {"a": 5}}, r"satisfying: parameter a = 5 is outside"),
])
def test_python_task_errors_name_what_is_wrong(kwargs, message):
    args = {"spec": "F[0, 1] x > 0.5", "parameters": [("a", 0, 1)],
            "simulate": lambda p: {"x": [p["a"]] * 3}, "dt": 0.5, **kwargs}
    with pytest.raises(TaskError, match=message):
        stlopt.Task(**args)


def test_a_simulator_returning_junk_is_named():
    task = stlopt.Task(spec="F[0, 1] x > 0.5", parameters=[("a", 0, 1)],
                       simulate=lambda p: [1, 2, 3], dt=0.5)
    with pytest.raises(TaskError, match="returned list: expected a Trace or a dict"):
        task.make_env().run(np.array([0.5]))
    nan = stlopt.Task(spec="F[0, 1] x > 0.5", parameters=[("a", 0, 1)],
                      simulate=lambda p: {"x": [math.nan] * 3}, dt=0.5)
    with pytest.raises(TaskError, match=r"returned a bad trace: channel .x. holds NaN at sample 0"):
        nan.make_env().run(np.array([0.5]))


# ---------------------------------------------------------------- parameterisations
def _planar(spec: str, params: list[tuple], table: str = "") -> str:
    rows = "".join(f'\n[[parameter]]\nname = "{n}"\nlower = {lo}\nupper = {hi}\nnominal = {v}\n'
                   for n, lo, hi, v in params)
    return (f'[task]\nname = "t"\nspec = "{spec}"\n{rows}\n{table}\n'
            "[environments.planar]\nduration = 12.0\n")


def test_four_waypoints_with_fixed_durations_reach_each_goal():
    pts = [("x1", 0.3, 0.8, 0.6), ("y1", -0.3, 0.3, 0.2), ("x2", 0.3, 0.8, 0.4),
           ("y2", -0.3, 0.3, 0.2), ("x3", 0.3, 0.8, 0.4), ("y3", -0.3, 0.3, -0.2),
           ("x4", 0.3, 0.8, 0.6), ("y4", -0.3, 0.3, -0.2)]
    table = '[parameterization]\nkind = "waypoints"\nsegments = 4\ndurations = [3, 3, 3, 3]\n'
    task = task_from_toml(_planar("F[2.5, 3] x > 0.55 & F[11, 12] y < -0.15", pts, table))
    assert task.parameterization.inputs() == tuple(n for n, *_ in pts)
    tr = task.make_env().run(task.nominal)
    # by hand: waypoint 1 (0.6, 0.2) is reached at 3 s, waypoint 4 (0.6, -0.2) at 12 s;
    # second-order lag keeps the path within a few cm of them
    assert abs(tr["x"][300] - 0.6) < 0.03 and abs(tr["y"][-1] + 0.2) < 0.01
    assert satisfied(task.formula, tr)


def test_fixed_inputs_and_the_paper_layout_are_one_plan():
    paper = paper_task()
    plan = paper.parameterization(paper.nominal, paper.param_names)
    np.testing.assert_array_equal(plan.durations, paper.nominal[:3])
    np.testing.assert_array_equal(plan.points.reshape(-1), paper.nominal[3:])
    # the same task with d1..d3 fixed in the parameterisation gives the same trace
    fixed = [(n, lo, hi, v) for n, lo, hi, v in zip(paper.param_names, paper.lower, paper.upper,
                                                     paper.nominal, strict=True) if n[0] != "d"]
    table = "[parameterization]\nsegments = 3\n[parameterization.fixed]\nd1 = 5\nd2 = 5\nd3 = 5\n"
    text = _planar("F[0, 1] x > 0", fixed, table).replace("duration = 12.0", "duration = 16.0")
    other = task_from_toml(text)
    a = paper.make_env().run(paper.nominal)["x"]
    b = other.make_env().run(other.nominal)["x"]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("table, message", [
    ('[parameterization]\nkind = "identity"\n', "environment 'planar' follows waypoints; the "
     "task's parameterization is 'identity'"),
    ('[parameterization]\nkind = "spline"\n', "unknown parameterization 'spline'"),
    ("[parameterization]\nsegmnts = 3\n", "unknown key 'segmnts'.*did you mean 'segments'"),
    ('[parameterization]\naxes = ["x", "y", "z"]\n[parameterization.fixed]\nz1 = 0.1\n'
     "z2 = 0.1\nz3 = 0.1\n", "follows waypoints along x, y; the task's are along x, y, z"),
    ('[parameterization]\naxes = ["x", "x"]\n', "axes must be distinct channel names"),
    ("[parameterization]\nsegments = 2\n", r"parameter\(s\) d3, x3, y3 are not read"),
    ("[parameterization]\ndurations = [1, 2]\n", "durations gives 2 values for 3 segments"),
    ("[parameterization]\ndurations = [1, 2, -3]\n", "durations must be finite and > 0"),
    ("[parameterization]\n[parameterization.fixed]\nx1 = 0.5\n", "x1: both a parameter and "
     "fixed"),
    ("[parameterization]\n[parameterization.fixed]\nq = 0.5\n", "fixed value.* q are not read"),
])
def test_broken_parameterizations_name_the_key(table, message):
    paper = paper_task()
    rows = list(zip(paper.param_names, paper.lower, paper.upper, paper.nominal, strict=True))
    with pytest.raises(TaskError, match=message):
        task_from_toml(_planar("F[0, 1] x > 0", rows, table), source="t.toml")


def test_gradients_flow_through_a_parameterization():
    import torch

    paper = paper_task()
    p = torch.tensor(paper.nominal, dtype=torch.float64, requires_grad=True)
    value = robustness(paper.formula, paper.make_env().run(p), "smooth")
    value.backward()
    assert torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0


# ---------------------------------------------------------------- plug-in environments
PLUGIN = '''
import numpy as np
import stlopt


class Ramp:
    """x(t) = a t over duration seconds at 10 Hz (a user's package)."""

    channels = ("x",)
    n_params = 1

    def __init__(self, *, duration=2.0, steps=20, bounds=None):
        self.duration, self.steps, self.bounds = duration, steps, bounds

    def run(self, params, seed=None):
        t = np.linspace(0, self.duration, self.steps + 1)
        return stlopt.Trace.from_arrays(dt=t[1], x=params[0] * t, bounds=self.bounds)
'''


@pytest.fixture
def user_package(tmp_path, monkeypatch):
    """A package installed the way pip installs one: a module and a dist-info folder
    whose entry_points.txt puts Ramp in the stlopt.environments group."""
    (tmp_path / "ramp_sim.py").write_text(PLUGIN)
    info = tmp_path / "ramp_sim-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: ramp-sim\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[stlopt.environments]\nramp = ramp_sim:Ramp\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    ENVIRONMENTS._discovered = False
    yield tmp_path
    for name in ("ramp", "ramp_sim:Ramp"):
        if name in ENVIRONMENTS._entries:
            ENVIRONMENTS.unregister(name)
    ENVIRONMENTS._discovered = False
    sys.modules.pop("ramp_sim", None)


RAMP_TASK = textwrap.dedent('''
    [task]
    name = "ramp-up"
    environment = "ENV"
    spec = "F[1, 2] x > 1.5"
    [[parameter]]
    name = "a"
    lower = 0.0
    upper = 2.0
    nominal = 0.2
    [environments."ENV"]
    steps = 40
''')


@pytest.mark.parametrize("env", ["ramp", "ramp_sim:Ramp"])
def test_an_installed_environment_runs_tasks_cli_and_optimisers(user_package, tmp_path, env,
                                                               capsys):
    text = RAMP_TASK.replace("ENV", env)
    task = task_from_toml(text)
    info = task.env_info()
    assert info.channels == ("x",) and info.n_params == 1 and not info.batched
    assert [p.name for p in info.settings] == ["duration", "steps"]
    tr = task.make_env().run(task.nominal)
    assert tr.T == 41 and not satisfied(task.formula, tr)
    for optimizer in ("cma", "bo"):
        result = stlopt.optimize(task, metric="space", optimizer=optimizer, budget=12, seed=0)
        # by hand: a t > 1.5 somewhere in [1, 2] s holds for a > 0.75
        for ev in result.evaluations:
            assert ev.satisfied == (ev.params[0] * 2 > 1.5)
        assert result.first_success is not None
    path = tmp_path / "ramp.toml"
    path.write_text(text)
    assert main(["simulate", str(path), "--params", "a=1.0", "--json"]) == 0
    assert '"satisfied": true' in capsys.readouterr().out
    with pytest.raises(TaskError, match=r"environments.*parameter 'steps'.* must be an "
                                        "integer, got 2.5"):
        task_from_toml(text.replace("steps = 40", "steps = 2.5"))
    with pytest.raises(TaskError, match=r"unknown parameter 'stepz'.*did you mean 'steps'"):
        task_from_toml(text.replace("steps = 40", "stepz = 40"))


def test_a_missing_factory_is_named(tmp_path):
    text = RAMP_TASK.replace("ENV", "no_such_pkg.sim:Env")
    with pytest.raises(TaskError, match=r"cannot import module 'no_such_pkg.sim'"):
        task_from_toml(text)
    with pytest.raises(TaskError, match="unknown environment 'rampp'"):
        task_from_toml(RAMP_TASK.replace("ENV", "rampp"))


def test_the_gradient_optimizer_names_a_function_task_as_not_differentiable():
    with pytest.raises(stlopt.Error, match=r"optimizer 'gradient' needs a differentiable "
                       r"environment \(planar, double-integrator, double-integrator-waypoints, "
                       r"unicycle, unicycle-waypoints\); 'python:test_own_task:wave' has no "
                       r"gradients"):
        stlopt.optimize(wave_task(), metric="space", optimizer="gradient", budget=2)
