"""`STLReward`: hand-computed rewards on a tiny integrator, the step mode's telescoping
sum for several metrics, the terminal reward equal to offline robustness of the
recorded trace, and errors that name what is wrong."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import stlopt  # noqa: E402
from stlopt.gym_reward import (  # noqa: E402
    ObservationError,
    STLReward,
    STLRewardError,
    UnmappedChannelError,
)
from stlopt.tasks import packaged_task  # noqa: E402


class Integrator(gymnasium.Env):
    """x' = a: x_{k+1} = x_k + a_k (a in [-1, 1]), x_0 = 0; one step is ``dt`` seconds.
    info holds ``sq`` = x^2 after each step (not at the reset) and ``tag`` (text);
    terminated once x >= ``goal``; reward -1 per step. ``nan_at``: the observation of
    that step is NaN."""

    metadata: ClassVar[dict] = {"render_fps": 4}

    def __init__(self, dt: float = 1.0, goal: float = math.inf, nan_at: int | None = None,
                 low: float = -10.0, high: float = 10.0):
        self.dt, self.goal, self.nan_at = dt, goal, nan_at
        self.observation_space = gymnasium.spaces.Box(low, high, (1,), dtype=np.float64)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float64)
        self.x, self.k = 0.0, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.k = float((options or {}).get("x0", 0.0)), 0
        return np.array([self.x]), {}

    def step(self, action):
        self.x += float(np.clip(action[0], -1, 1))
        self.k += 1
        obs = np.array([math.nan if self.k == self.nan_at else self.x])
        return obs, -1.0, self.x >= self.goal, False, {"sq": self.x ** 2, "tag": "t"}


def episode(env, actions, **reset):
    """Rewards and infos of one episode under ``actions`` (stops when it ends)."""
    _, info = env.reset(**reset)
    rewards, infos = [], [info]
    for a in actions:
        _, r, terminated, truncated, info = env.step(np.array([a]))
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            break
    return rewards, infos


# ---------------------------------------------------------------- by hand
def test_terminal_reward_by_hand():
    env = STLReward(Integrator(), "F[0, 2] x > 1.5", channels={"x": 0})
    rewards, infos = episode(env, [1, 1, 1])
    # x = 0, 1, 2, 3; F[0, 2] at t0 reads x = 0, 1, 2: 2 - 1.5 = 0.5, paid at the end only
    assert rewards == [0.0, 0.0, 0.0]  # not terminated or truncated: no end yet
    env2 = STLReward(gymnasium.wrappers.TimeLimit(Integrator(), 3), "F[0, 2] x > 1.5",
                     channels={"x": 0})
    rewards, infos = episode(env2, [1, 1, 1])
    assert rewards == [0.0, 0.0, 0.5] and infos[-1]["stl_robustness"] == 0.5
    assert "stl_robustness" not in infos[1]
    np.testing.assert_array_equal(env2.trace["x"], [0, 1, 2, 3])


def test_step_rewards_by_hand():
    env = STLReward(Integrator(), "F[0, 2] x > 1.5", channels={"x": 0}, mode="step")
    rewards, infos = episode(env, [1, 1, 1])
    # prefixes held to the horizon (3 samples): [0 0 0] -> -1.5, [0 1 1] -> -0.5,
    # [0 1 2] -> 0.5, then the horizon is recorded: 0.5 for good
    assert [i["stl_robustness"] for i in infos] == [-1.5, -0.5, 0.5, 0.5]
    assert rewards == [1.0, 1.0, 0.0]
    env = STLReward(Integrator(), "G[0, 2] x < 2.5", channels={"x": 0}, mode="step")
    rewards, infos = episode(env, [1, 1, 1])
    # [0 0 0] -> 2.5, [0 1 1] -> 1.5, [0 1 2] -> 0.5
    assert rewards == [-1.0, -1.0, 0.0] and infos[-1]["stl_robustness"] == 0.5


def test_dt_from_the_environment_and_given():
    # Integrator(dt=0.5): F[0, 1] reads three samples, as F[0, 2] at dt 1
    env = STLReward(Integrator(dt=0.5), "F[0, 1] x > 1.5", channels={"x": 0}, mode="step")
    assert env.dt == 0.5 and env.horizon == 2
    _, infos = episode(env, [1, 1])
    assert [i["stl_robustness"] for i in infos] == [-1.5, -0.5, 0.5]
    # no dt attribute: 1 / render_fps
    plain = Integrator()
    del plain.dt
    assert STLReward(plain, "x > 0", channels={"x": 0}).dt == 0.25
    assert STLReward(Integrator(), "x > 0", channels={"x": 0}, dt=0.1).dt == 0.1


def test_info_channels_and_the_reset_sample():
    # sq is absent from the reset's info: sample 0 takes step 1's value (1), so the
    # trace of sq is 1, 1, 4; F[0, 2] sq > 3 is 4 - 3 = 1
    env = STLReward(gymnasium.wrappers.TimeLimit(Integrator(), 2), "F[0, 2] sq > 3",
                    channels={"sq": "info:sq", "x": 0}, mode="step")
    rewards, infos = episode(env, [1, 1])
    np.testing.assert_array_equal(env.trace["sq"], [1, 1, 4])
    assert "stl_robustness" not in infos[0]  # known from step 1
    assert infos[1]["stl_robustness"] == -2.0 and infos[2]["stl_robustness"] == 1.0
    assert rewards == [0.0, 3.0]  # rho_0 = -2 (held 1s) is the baseline


def test_keep_reward_adds_the_environments_own():
    base = gymnasium.wrappers.TimeLimit(Integrator(), 3)
    env = STLReward(base, "F[0, 2] x > 1.5", channels={"x": 0}, keep_reward=True)
    rewards, _ = episode(env, [1, 1, 1])
    assert rewards == [-1.0, -1.0, -0.5]
    env = STLReward(gymnasium.wrappers.TimeLimit(Integrator(), 3), "F[0, 2] x > 1.5",
                    channels={"x": 0}, mode="step", keep_reward=True)
    rewards, _ = episode(env, [1, 1, 1])
    assert rewards == [0.0, 0.0, -1.0]


def test_an_episode_shorter_than_the_horizon_is_held():
    # terminated at x = 2 (step 2); G[0, 4] x < 2.5 & F[0, 4] x > 1.5 reads 5 samples:
    # 0, 1, 2 held as 2, 2: min(2.5 - 2, 2 - 1.5) = 0.5
    spec = "G[0, 4] x < 2.5 & F[0, 4] x > 1.5"
    for mode in ("terminal", "step"):
        env = STLReward(Integrator(goal=2.0), spec, channels={"x": 0}, mode=mode)
        rewards, infos = episode(env, [1, 1, 1, 1])
        assert len(rewards) == 2 and infos[-1]["stl_robustness"] == 0.5
        held = stlopt.Trace.from_arrays(dt=1.0, x=[0, 1, 2, 2, 2])
        assert infos[-1]["stl_robustness"] == stlopt.robustness(spec, held)


# ---------------------------------------------------------------- properties
SPEC = "F[0, 3] x > 1 & G[0, 5] x < 3 & (x > -2 U[1, 4] x > 0.5)"
METRIC_CASES = [("space", {}), ("lse", {"k": 5.0}), ("smooth", {}), ("new", {"nu": 2.0}),
                ("agm", {}), ("avg", {}), ("time", {})]


@pytest.mark.parametrize("metric, params", METRIC_CASES)
def test_step_rewards_telescope_to_the_terminal_robustness(metric, params):
    # avg is defined for F and G only
    spec = "F[0, 3] x > 1 & G[0, 5] x < 3" if metric == "avg" else SPEC
    rng = np.random.default_rng(7)
    for trial in range(3):
        actions = rng.uniform(-1, 1, 20)
        kw = dict(channels={"x": 0}, metric=metric, **params)
        # agm's scale comes from the observation space's bounds, [-10, 10] on x
        step = STLReward(gymnasium.wrappers.TimeLimit(Integrator(dt=0.5), 20), spec,
                         mode="step", **kw)
        term = STLReward(gymnasium.wrappers.TimeLimit(Integrator(dt=0.5), 20), spec,
                         mode="terminal", **kw)
        rewards, infos = episode(step, actions, options={"x0": 0.2 * trial})
        end, _ = episode(term, actions, options={"x0": 0.2 * trial})
        rho0 = infos[0]["stl_robustness"]
        assert math.isclose(sum(rewards), end[-1] - rho0, rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(infos[-1]["stl_robustness"], end[-1], rel_tol=1e-12,
                            abs_tol=1e-12)
        # and the terminal reward is the offline robustness of the recorded trace
        assert end[-1] == float(stlopt.robustness(spec, term.trace, metric, **params))
        assert all(r == 0 for r in end[:-1])


def test_agm_takes_given_bounds_before_the_observation_spaces():
    spec = "F[0, 2] x > 1.5"
    wide = STLReward(gymnasium.wrappers.TimeLimit(Integrator(), 3), spec, channels={"x": 0},
                     metric="agm")
    tight = STLReward(gymnasium.wrappers.TimeLimit(Integrator(), 3), spec, channels={"x": 0},
                      metric="agm", bounds={"x": (0.0, 3.0)})
    assert wide.bounds == {"x": (-10.0, 10.0)} and tight.bounds == {"x": (0.0, 3.0)}
    a, _ = episode(wide, [1, 1, 1])
    b, _ = episode(tight, [1, 1, 1])
    trace = stlopt.Trace.from_arrays(dt=1.0, x=[0, 1, 2, 3], bounds={"x": (0.0, 3.0)})
    assert b[-1] == stlopt.robustness(spec, trace, "agm") and a[-1] != b[-1]


def test_on_mountain_car_the_wrapper_scores_as_the_adapter():
    """The suite task's satisfying set, run as open-loop actions through STLReward,
    gives the adapter's robustness (both hold a terminated episode's last sample)."""
    task = packaged_task("mountain-car")
    env = task.make_env()
    params = task.params_from(task.satisfying)
    offline = stlopt.robustness(task.formula, env.run(params))
    wrapped = STLReward(gymnasium.make("MountainCarContinuous-v0", max_episode_steps=300),
                        task.spec, channels={"position": 0, "velocity": 1}, mode="step")
    _, info = wrapped.reset(seed=0, options={"low": -0.5, "high": -0.5})
    rewards, infos = [], [info]
    for i in range(300):  # the adapter's actions: piece i * knots // steps, as float32
        action = np.array([params[i * 5 // 300]], dtype=np.float32)
        _, r, terminated, truncated, info = wrapped.step(action)
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            break
    assert len(rewards) < 300  # at the flag early: terminated
    assert math.isclose(infos[-1]["stl_robustness"], offline, rel_tol=1e-12)
    assert math.isclose(sum(rewards) + infos[0]["stl_robustness"], offline, rel_tol=1e-9)


# ---------------------------------------------------------------- errors
def test_errors_name_what_is_wrong():
    with pytest.raises(UnmappedChannelError, match=r"reads channel\(s\) y, which channels does "
                                                   r"not map.*mapped: x"):
        STLReward(Integrator(), "F[0, 1] x > 0 & y < 1", channels={"x": 0})
    with pytest.raises(UnmappedChannelError, match=r"did you mean 'pos'"):
        STLReward(Integrator(), "F[0, 1] poss > 0", channels={"pos": 0})
    with pytest.raises(UnmappedChannelError, match=r"channels.v = 3: observation index out of "
                                                   r"range \(the observations have 1 entries"):
        STLReward(Integrator(), "v > 0", channels={"v": 3})
    with pytest.raises(UnmappedChannelError, match=r"channels.v = 'obs:1': expected an "
                                                   "observation index or \"info:KEY\""):
        STLReward(Integrator(), "v > 0", channels={"v": "obs:1"})
    with pytest.raises(UnmappedChannelError, match=r"bounds given for channel.* y"):
        STLReward(Integrator(), "x > 0", channels={"x": 0}, bounds={"y": (0, 1)})
    with pytest.raises(STLRewardError, match="mode must be one of terminal, step, got 'dense'"):
        STLReward(Integrator(), "x > 0", channels={"x": 0}, mode="dense")
    with pytest.raises(stlopt.UnknownNameError, match="smoth"):
        STLReward(Integrator(), "x > 0", channels={"x": 0}, metric="smoth")
    with pytest.raises(stlopt.ParameterError, match="parameter 'k' of metric 'lse'"):
        STLReward(Integrator(), "x > 0", channels={"x": 0}, metric="lse", k=-1)
    with pytest.raises(STLRewardError, match="dt must be a finite number of seconds > 0"):
        STLReward(Integrator(), "x > 0", channels={"x": 0}, dt=0)
    with pytest.raises(stlopt.EvaluationError, match=r"F\[0.1, 0.2\] holds no sample at dt = 1"):
        STLReward(Integrator(), "F[0.1, 0.2] x > 0", channels={"x": 0})
    # AGM needs bounds: none given and the observation space is unbounded
    with pytest.raises(stlopt.EvaluationError, match="has no bounds"):
        STLReward(Integrator(low=-np.inf, high=np.inf), "x > 0", channels={"x": 0},
                  metric="agm")
    with pytest.raises(stlopt.SpecError):
        STLReward(Integrator(), "F[0, 1] x >", channels={"x": 0})


def test_episode_errors_name_the_channel_and_step():
    env = STLReward(Integrator(nan_at=2), "F[0, 3] x > 0", channels={"x": 0})
    with pytest.raises(STLRewardError, match=r"step\(\) before reset\(\)"):
        env.step(np.array([1.0]))
    with pytest.raises(ObservationError, match=r"channel 'x' \(observation\[0\]\) is nan at "
                                               "step 2"):
        episode(env, [1, 1, 1])
    env = STLReward(Integrator(), "F[0, 3] q > 0", channels={"q": "info:q"})
    with pytest.raises(ObservationError, match=r"info key 'q' is missing from the info of "
                                               r"step 1 \(its keys: 'sq', 'tag'\)"):
        episode(env, [1])
    env = STLReward(Integrator(), "F[0, 3] q > 0", channels={"q": "info:tag"})
    with pytest.raises(ObservationError, match=r"info\['tag'\] at step 1 is 't', not one "
                                               "number"):
        episode(env, [1])
    with pytest.raises(STLRewardError, match="no episode recorded yet"):
        _ = STLReward(Integrator(), "x > 0", channels={"x": 0}).trace


def test_without_gymnasium_the_import_names_the_extra(monkeypatch):
    import importlib
    import sys

    monkeypatch.setitem(sys.modules, "gymnasium", None)
    monkeypatch.delitem(sys.modules, "stlopt.gym_reward")
    with pytest.raises(stlopt.Error, match=r"stlopt.gym_reward \(STLReward\) needs gymnasium, "
                                           r"which is not installed: pip install 'stlopt\[gym\]'"):
        importlib.import_module("stlopt.gym_reward")
