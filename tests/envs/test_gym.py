"""The Gymnasium adapter (environment "gymnasium"): traces of MountainCarContinuous-v0
and Pendulum-v1 under open-loop and linear policies, info channels, the suite's
mountain-car task (nominal violates, known set satisfies, optimisers run), and errors
for broken settings that name the key."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import stlopt  # noqa: E402
from stlopt.envs import ENVIRONMENTS  # noqa: E402
from stlopt.envs import gym as gym_env  # noqa: E402
from stlopt.tasks import packaged_task  # noqa: E402
from stlopt.tasks.files import task_from_toml  # noqa: E402
from stlopt.tasks.task import TaskError  # noqa: E402

INFO = ENVIRONMENTS["gymnasium"]
CAR = {"id": "MountainCarContinuous-v0", "knots": 2, "steps": 300,
       "channels": {"position": 0, "velocity": 1}}


def make(settings):
    return INFO.make(settings, bounds={})


def test_mountain_car_open_loop_trace():
    env = make(CAR)
    assert env.channels == ("position", "velocity") and env.param_names == ("u1", "u2")
    assert env.dt == pytest.approx(1 / 30)  # no unwrapped.dt: 1 / render_fps
    # full force right for 300 steps never reaches the flag (the engine is too weak):
    # the episode runs to the end, steps + 1 samples
    tr = env.run(np.array([1.0, 1.0]))
    assert tr.T == 301 and tr.t[-1] == pytest.approx(10.0)
    assert tr["position"].max() < 0.45
    # the observation space's bounds are the channel bounds (for AGM)
    assert tr.bounds["position"] == pytest.approx((-1.2, 0.6))
    # deterministic: seed None is seed 0; another seed starts elsewhere
    again = env.run(np.array([1.0, 1.0]))
    np.testing.assert_array_equal(tr["position"], again["position"])
    other = env.run(np.array([1.0, 1.0]), seed=1)
    assert other["position"][0] != tr["position"][0]
    assert -0.6 <= tr["position"][0] <= -0.4 and tr["velocity"][0] == 0


def test_open_loop_pieces_and_an_early_end_held():
    env = make({**CAR, "knots": 3, "reset_options": {"low": -0.5, "high": -0.5}})
    p = np.array([-1.0, 1.0, 1.0])
    tr = env.run(p)
    # pieces of 100 steps: the action at step i is u[i * 3 // 300]
    assert [env.action(p, i, None)[0] for i in (0, 99, 100, 299)] == [-1, -1, 1, 1]
    x = tr["position"]
    assert x[0] == pytest.approx(-0.5)
    # swung back, then to the flag: terminated there, the last sample held to the end
    end = int(np.argmax(x >= 0.45))
    assert 0 < end < 300 and tr.T == 301
    assert np.all(x[end:] == x[end]) and np.all(tr["velocity"][end:] == tr["velocity"][end])
    # actions are clipped to the action space
    assert env.action(np.array([5.0, -7.0, 0.0]), 0, None).tolist() == [1.0]
    assert env.action(np.array([5.0, -7.0, 0.0]), 150, None).tolist() == [-1.0]


def test_pendulum_linear_feedback_and_default_channels():
    env = make({"id": "Pendulum-v1", "policy": "linear", "steps": 50})
    assert env.channels == ("obs0", "obs1", "obs2") and env.dt == 0.05  # unwrapped.dt
    assert env.param_names == ("k1_1", "k1_2", "k1_3", "b1")
    tr = env.run(np.array([0.0, 0.0, 0.0, 0.0]))
    assert tr.T == 51
    np.testing.assert_allclose(tr["obs0"] ** 2 + tr["obs1"] ** 2, 1.0, rtol=1e-6)  # cos, sin
    # a = clip(K obs + b) on [-2, 2]
    obs = np.array([1.0, 0.0, 0.5])
    p = np.array([1.0, 0.0, 2.0, 0.5])
    assert env.action(p, 0, obs)[0] == pytest.approx(2.0)  # 1 + 1 + 0.5, clipped
    assert env.action(np.array([0.1, 0.0, 0.2, 0.3]), 0, obs)[0] == pytest.approx(0.5)
    # the policy acts: a strong push changes the swing
    pushed = env.run(np.array([0.0, 0.0, 0.0, 2.0]))
    assert not np.allclose(pushed["obs2"], tr["obs2"])
    # open loop on Pendulum: pieces of the 200-step default episode
    loop = make({"id": "Pendulum-v1", "knots": 4})
    assert loop.steps == 200 and loop.param_names == ("u1", "u2", "u3", "u4")
    assert loop.run(np.zeros(4)).T == 201


class Mover(gymnasium.Env):
    """A point in the plane pushed by a 2-D action; info carries its speed after each
    step (not at the reset), 'name' is text."""

    def __init__(self, gain: float = 1.0):
        self.gain = gain
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float64)
        self.p = np.zeros(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = np.zeros(2)
        return self.p.copy(), {}

    def step(self, action):
        self.p = self.p + self.gain * np.asarray(action)
        info = {"speed": float(np.hypot(*action)), "name": "m"}
        return self.p.copy(), 0.0, False, False, info


@pytest.fixture
def mover():
    gymnasium.register(id="StloptTestMover-v0", entry_point=Mover, max_episode_steps=10)
    yield "StloptTestMover-v0"
    gymnasium.registry.pop("StloptTestMover-v0")
    gym_env._PROBES.clear()


def test_multi_dimensional_actions_info_channels_and_kwargs(mover):
    env = make({"id": mover, "knots": 2, "kwargs": {"gain": 2.0},
                "channels": {"x": 0, "y": 1, "speed": "info:speed"}})
    assert env.param_names == ("u1_1", "u1_2", "u2_1", "u2_2") and env.dt == 1.0
    tr = env.run(np.array([1.0, 0.0, 0.0, -0.5]))
    # 5 steps of (1, 0) then 5 of (0, -0.5), gain 2; speed at the reset is step 1's
    np.testing.assert_allclose(tr["x"], [0, 2, 4, 6, 8, 10, 10, 10, 10, 10, 10])
    np.testing.assert_allclose(tr["y"], [0] * 6 + [-1, -2, -3, -4, -5])
    np.testing.assert_allclose(tr["speed"], [1] * 6 + [0.5] * 5)
    assert tr.bounds == {}  # unbounded observations give no bounds
    text = make({"id": mover, "channels": {"n": "info:name"}})
    with pytest.raises(gym_env.GymEpisodeError, match=r"info\['name'\] at step 1 is 'm'"):
        text.run(np.zeros(8))
    absent = make({"id": mover, "channels": {"q": "info:q"}})
    with pytest.raises(gym_env.GymEpisodeError, match=r"info key 'q' is missing from the info "
                                                      r"of step 1 \(its keys: 'speed', 'name'"):
        absent.run(np.zeros(8))
    with pytest.raises(gym_env.GymEpisodeError, match="takes 8 parameters"):
        absent.run(np.zeros(3))
    batch = env.run_batch(np.array([[1.0, 0.0, 0.0, -0.5], [0.0, 0.0, 0.0, 0.0]]))
    assert batch.batch_shape == (2,) and batch["x"][1].max() == 0


# ---------------------------------------------------------------- the suite task
def test_the_mountain_car_task_nominal_violates_and_its_set_satisfies():
    task = packaged_task("mountain-car")
    assert task.environment == "gymnasium" and task.param_names == ("u1", "u2", "u3", "u4", "u5")
    env = task.make_env()
    nominal = env.run(task.nominal)
    good = env.run(task.params_from(task.satisfying))
    assert not stlopt.satisfied(task.formula, nominal)
    assert stlopt.robustness(task.formula, nominal, "space") < -0.5  # never near the flag
    assert stlopt.satisfied(task.formula, good)
    assert stlopt.robustness(task.formula, good, "space") > 0.03
    # by the definitions: back past -0.9 within 3 s, the flag at 7.2 s
    x = good["position"]
    assert x[: 91].min() < -0.9 and x.min() > -1.15 and x[: 121].max() < 0.3
    assert 120 < int(np.argmax(x >= 0.45)) < 300
    # the start is pinned by the reset options: every seed gives the same episode
    np.testing.assert_array_equal(env.run(task.nominal, seed=5)["position"], nominal["position"])


@pytest.mark.parametrize("optimizer", ["cma", "random"])
def test_a_short_optimisation_runs(optimizer):
    task = packaged_task("mountain-car")
    result = stlopt.optimize(task, metric="space", optimizer=optimizer, budget=10, seed=0)
    assert len(result.evaluations) == 10
    env = task.make_env()
    for ev in result.evaluations[:3]:
        tr = env.run(ev.params)
        assert ev.value == stlopt.robustness(task.formula, tr, "space")
        assert np.all(task.lower <= ev.params) and np.all(ev.params <= task.upper)


# ---------------------------------------------------------------- broken settings
TASK = textwrap.dedent('''
    [task]
    name = "car"
    environment = "gymnasium"
    spec = "F[0, 5] position >= 0.45"
    PARAMS
    [environments.gymnasium]
    SETTINGS
''')


def car_task(settings: str, params: tuple[str, ...] = ("u1", "u2")) -> str:
    rows = "".join(f'[[parameter]]\nname = "{p}"\nlower = -1.0\nupper = 1.0\nnominal = 0.0\n'
                   for p in params)
    return TASK.replace("PARAMS", rows).replace("SETTINGS", settings)


GOOD = 'id = "MountainCarContinuous-v0"\nknots = 2\nsteps = 150\n' \
       '[environments.gymnasium.channels]\nposition = 0\n'


def test_a_good_task_file_loads():
    task = task_from_toml(car_task(GOOD))
    assert task.make_env().run(np.zeros(2)).T == 151
    # good reset options and a headless render mode still run
    ok = GOOD.replace("steps = 150", "steps = 150\nreset_options = { low = -0.5, high = -0.4 }"
                      "\nkwargs = { render_mode = \"rgb_array\" }")
    assert task_from_toml(car_task(ok)).make_env().run(np.zeros(2)).T == 151


def test_bad_reset_options_are_one_cli_message(tmp_path, capsys):
    from stlopt.cli import main

    path = tmp_path / "car.toml"
    path.write_text(car_task(GOOD.replace("steps = 150", "reset_options = { low = 1, high = 0 }")))
    assert main(["simulate", str(path), "--nominal"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "reset_options = {'low': 1, 'high': 0}" in err and "Lower bound (1" in err


@pytest.mark.parametrize("settings, params, message", [
    (GOOD.replace("MountainCarContinuous-v0", "MountainCarContinous-v0"), None,
     r"environments.gymnasium: .*id 'MountainCarContinous-v0' is not a registered Gymnasium "
     r"environment \(did you mean 'MountainCarContinuous-v0'\?\)"),
    (GOOD.replace("position = 0", "position = 2"), None,
     r"channels.position = 2: observation index out of range \(the observations have 2 "
     r"entries, indices 0..1\)"),
    (GOOD.replace("position = 0", 'position = "obs:0"'), None,
     r'channels.position = .obs:0.: expected an observation index or "info:KEY"'),
    (GOOD.replace("MountainCarContinuous-v0", "CartPole-v1"), None,
     r"CartPole-v1's action space is Discrete\(2\): the policies need a Box"),
    (GOOD.replace("knots = 2", "knots = 2.5"), None,
     r"parameter 'knots' of environment 'gymnasium' must be an integer >= 1, got 2.5"),
    (GOOD.replace("knots = 2", "knots = 200"), None,
     r"knots = 200 is more than steps = 150"),
    (GOOD.replace("knots = 2", 'policy = "bang-bang"'), None,
     r"parameter 'policy' .* must be one of open-loop, linear, got 'bang-bang'"),
    (GOOD.replace("knots = 2", "knot = 2"), None,
     r"unknown parameter 'knot' for environment 'gymnasium' \(did you mean 'knots'\?\)"),
    (GOOD.replace('id = "MountainCarContinuous-v0"\n', ""), None,
     r"setting id is required"),
    (GOOD.replace("steps = 150", "steps = 0"), None,
     r"parameter 'steps' .* must be an integer from 1 to"),
    (GOOD.replace("steps = 150", "dt = -1"), None,
     r"parameter 'dt' .* must be a finite number of seconds > 0, got -1"),
    (GOOD.replace("steps = 150", "kwargs = { goal_speed = 1 }"), None,
     r"gymnasium.make\('MountainCarContinuous-v0', \*\*\{'goal_speed': 1\}\) failed: "
     r"TypeError.*\(check kwargs\)"),
    # issue 27, item 7: these gave tracebacks (from reset, or pygame's window)
    (GOOD.replace("steps = 150", 'reset_options = { low = "a", high = 0.1 }'), None,
     r"reset_options = \{'low': 'a', 'high': 0.1\}: MountainCarContinuous-v0's reset refused "
     r"them: ValueError: An option \(a\) could not be converted to a float"),
    (GOOD.replace("steps = 150", "reset_options = { low = 0.5, high = -0.5 }"), None,
     r"reset_options = .*: ValueError: Lower bound \(0.5\) must be lower than higher bound"),
    (GOOD.replace("steps = 150", 'kwargs = { render_mode = "human" }'), None,
     r"kwargs: render_mode = 'human': episodes run without a display .* leave it out, or "
     r"give 'rgb_array'"),
    (GOOD.replace("MountainCarContinuous-v0", "no_such_pkg:Thing-v0"), None,
     r"cannot import module 'no_such_pkg'"),
    (GOOD, ("u1", "u2", "u3"),
     r"parameter: environment 'gymnasium' with these settings takes the parameters u1, u2 "
     r"\(2, in this order\); the task declares u1, u2, u3"),
    (GOOD.replace("position = 0", "speed = 1"), None,
     r"task.spec: the specification reads channel\(s\) position, which environment "
     r"'gymnasium' does not produce \(speed\)"),
])
def test_broken_settings_name_the_key(settings, params, message):
    with pytest.raises(TaskError, match=message):
        task_from_toml(car_task(settings, params or ("u1", "u2")), source="car.toml")


def test_missing_gymnasium_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    with pytest.raises(stlopt.Error, match=r"needs gymnasium, which is not installed: pip "
                                           r"install 'stlopt\[gym\]'"):
        gym_env.gymnasium_module()
    with pytest.raises(TaskError, match=r"stlopt\[gym\]"):
        task_from_toml(car_task(GOOD))


def test_importing_stlopt_does_not_import_gymnasium():
    code = ("import sys, stlopt, stlopt.envs, stlopt.tasks; "
            "print('gymnasium' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
