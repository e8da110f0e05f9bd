"""`STLVectorReward` pays each copy of a vector environment what `STLReward` pays that
copy wrapped alone: the same actions, seeds and episode ends, both reward modes,
several metrics, Gymnasium's NextStep and SameStep autoresets."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from stlopt.gym_reward import ObservationError, STLReward, STLRewardError  # noqa: E402
from stlopt.gym_vector_reward import STLVectorReward  # noqa: E402

SPEC = "F[0, 0.6] x >= -0.45 & G[0, 0.4] abs(v) < 0.05"  # dt 0.1 (render_fps 10): H = 6
ENV = "MountainCarContinuous-v0"
N, STEPS, LIMIT = 4, 45, 13  # episodes of 13 steps, some shorter than... and longer than H


def _alone(mode, metric, seeds, actions, **kw):
    """Each copy wrapped alone; the vector env's resets replayed: per copy, the rewards
    and robustness values of its steps (a reset step of NextStep pays nothing)."""
    out = []
    for e, seed in enumerate(seeds):
        env = STLReward(gymnasium.make(ENV, max_episode_steps=LIMIT), SPEC,
                        channels={"x": 0, "v": 1}, metric=metric, mode=mode, dt=0.1, **kw)
        env.reset(seed=seed)
        rewards, values, pending = [], [], False
        for t in range(STEPS):
            if pending:  # the vector env spends this step on the reset
                rewards.append(0.0)
                values.append(None)
                pending = False
                continue
            _, r, term, trunc, info = env.step(actions[t, e])
            rewards.append(float(r))
            values.append(info.get("stl_robustness"))
            if term or trunc:
                env.reset()
                pending = True
        out.append((rewards, values))
    return out


def _vector(mode, metric, seeds, actions, **kw):
    envs = STLVectorReward(
        gymnasium.make_vec(ENV, num_envs=N, vectorization_mode="sync",
                           max_episode_steps=LIMIT),
        SPEC, channels={"x": 0, "v": 1}, metric=metric, mode=mode, dt=0.1, **kw)
    envs.reset(seed=list(seeds))
    rewards = np.empty((STEPS, N))
    values: list[list[float | None]] = [[] for _ in range(N)]
    for t in range(STEPS):
        _, r, _, _, info = envs.step(actions[t])
        rewards[t] = r
        for e in range(N):
            values[e].append(float(info["stl_robustness"][e])
                             if info["_stl_robustness"][e] else None)
    return rewards, values


@pytest.mark.parametrize("mode", ["terminal", "step"])
@pytest.mark.parametrize("metric", ["space", "smooth", "agm"])
def test_each_copy_is_paid_what_stlreward_pays_it(mode, metric):
    seeds = [11, 12, 13, 14]
    actions = np.random.default_rng(0).uniform(-1, 1, size=(STEPS, N, 1)).astype(np.float32)
    alone = _alone(mode, metric, seeds, actions)
    rewards, values = _vector(mode, metric, seeds, actions)
    for e in range(N):
        np.testing.assert_allclose(rewards[:, e], alone[e][0], rtol=1e-12, atol=1e-12,
                                   err_msg=f"copy {e}")
        want = [v for v in alone[e][1]]
        got = [v for v in values[e]]
        if mode == "terminal":  # values only on the episodes' last steps
            assert [v is None for v in got] == [v is None for v in want]
        for g, w in zip(got, want, strict=True):
            if w is not None:
                assert g == pytest.approx(w, rel=1e-12, abs=1e-12)
    assert (rewards != 0).any()


def test_same_step_autoreset_scores_the_final_observation():
    seeds = [3, 4, 5, 6]
    actions = np.random.default_rng(1).uniform(-1, 1, size=(STEPS, N, 1)).astype(np.float32)
    envs = STLVectorReward(
        gymnasium.make_vec(ENV, num_envs=N, vectorization_mode="sync",
                           max_episode_steps=LIMIT,
                           vector_kwargs={"autoreset_mode":
                                          gymnasium.vector.AutoresetMode.SAME_STEP}),
        SPEC, channels={"x": 0, "v": 1}, mode="terminal", dt=0.1)
    envs.reset(seed=seeds)
    paid = []
    for t in range(2 * LIMIT):
        _, r, term, trunc, _ = envs.step(actions[t])
        if (term | trunc).any():
            paid.append((t, r.copy()))
    alone = _alone("terminal", "space", seeds, actions)
    # SameStep has no reset step: the second episode's end comes one step sooner
    first_end = paid[0]
    assert first_end[0] == LIMIT - 1
    for e in range(N):
        assert first_end[1][e] == pytest.approx(alone[e][0][LIMIT - 1], rel=1e-12)


def test_refusals():
    make = lambda: gymnasium.make_vec(ENV, num_envs=2, vectorization_mode="sync")  # noqa: E731
    with pytest.raises(STLRewardError, match="mode must be one of"):
        STLVectorReward(make(), SPEC, channels={"x": 0, "v": 1}, mode="dense")
    with pytest.raises(STLRewardError, match="does not map"):
        STLVectorReward(make(), SPEC, channels={"x": 0})
    envs = STLVectorReward(make(), "F[0, 1] k > 0", channels={"k": "info:nope"}, dt=0.1)
    with pytest.raises(ObservationError, match="info key 'nope' is missing at the reset"):
        envs.reset(seed=0)
    envs = STLVectorReward(make(), SPEC, channels={"x": 0, "v": 1}, dt=0.1)
    with pytest.raises(STLRewardError, match=r"step\(\) before reset\(\)"):
        envs.step(np.zeros((2, 1), dtype=np.float32))


def test_disabled_autoreset_restarts_the_masked_copies():
    """Autoreset off: the user resets the ended copies with a mask; their next episode
    is scored from its own first observation, as a copy wrapped alone is after reset."""
    seeds = [7, 8, 9, 10]
    actions = np.random.default_rng(2).uniform(-1, 1, size=(STEPS, N, 1)).astype(np.float32)
    envs = STLVectorReward(
        gymnasium.make_vec(ENV, num_envs=N, vectorization_mode="sync",
                           max_episode_steps=LIMIT,
                           vector_kwargs={"autoreset_mode":
                                          gymnasium.vector.AutoresetMode.DISABLED}),
        SPEC, channels={"x": 0, "v": 1}, mode="step", dt=0.1)
    envs.reset(seed=seeds)
    alone = [STLReward(gymnasium.make(ENV, max_episode_steps=LIMIT), SPEC,
                       channels={"x": 0, "v": 1}, mode="step", dt=0.1) for _ in seeds]
    for env, seed in zip(alone, seeds, strict=True):
        env.reset(seed=seed)
    compared = 0
    for t in range(2 * LIMIT + 3):
        _, r, term, trunc, _ = envs.step(actions[t])
        for e, env in enumerate(alone):
            _, want, *_ = env.step(actions[t, e])
            assert r[e] == pytest.approx(want, rel=1e-12, abs=1e-12), (t, e)
            compared += 1
        ended = term | trunc
        if ended.any():
            envs.reset(options={"reset_mask": ended})
            for e in np.flatnonzero(ended):
                alone[e].reset()
    assert compared == N * (2 * LIMIT + 3)


def _cartpole_alone(mode, actions, seeds, spec, **kw):
    return [STLReward(gymnasium.make("CartPole-v1"), spec, channels={"x": 0, "th": 2},
                      mode=mode, dt=0.02, **kw) for _ in seeds]


def _replay_disabled(envs, alone, actions):
    """Step the vector env and the copies alone with the same actions, resetting the
    ended copies by a mask (autoreset off), every reward compared; how many resets
    were partial (copies ending apart)."""
    partial = 0
    for t, row in enumerate(actions):
        _, r, term, trunc, _ = envs.step(np.asarray(row))
        for e, env in enumerate(alone):
            _, want, *_ = env.step(row[e])
            assert r[e] == pytest.approx(want, rel=1e-12, abs=1e-12), (t, e)
        ended = term | trunc
        if ended.any():
            partial += not ended.all()
            envs.reset(options={"reset_mask": ended})
            for e in np.flatnonzero(ended):
                alone[e].reset()
    return partial


@pytest.mark.parametrize("mode", ["terminal", "step"])
def test_disabled_autoreset_with_copies_ending_apart(mode):
    """CartPole's episodes end at different steps: a masked reset restarts only the
    masked copies (Gymnasium pops the mask from the options: read before)."""
    spec = "F[0, 0.2] x > 0 & G[0, 0.1] abs(th) < 0.2"
    seeds, steps = [1, 2, 3, 4], 90
    actions = np.random.default_rng(5).integers(0, 2, size=(steps, N))
    envs = STLVectorReward(
        gymnasium.make_vec("CartPole-v1", num_envs=N, vectorization_mode="sync",
                           vector_kwargs={"autoreset_mode":
                                          gymnasium.vector.AutoresetMode.DISABLED}),
        spec, channels={"x": 0, "th": 2}, mode=mode, dt=0.02)
    envs.reset(seed=seeds)
    alone = _cartpole_alone(mode, actions, seeds, spec)
    for env, seed in zip(alone, seeds, strict=True):
        env.reset(seed=seed)
    assert _replay_disabled(envs, alone, [[int(a) for a in row] for row in actions]) >= 2


def test_same_step_step_mode_info_is_the_ended_episodes_value():
    spec = "F[0, 0.2] x > 0 & G[0, 0.1] abs(th) < 0.2"
    steps, seeds = 60, [1, 2, 3, 4]
    actions = np.random.default_rng(6).integers(0, 2, size=(steps, N))
    envs = STLVectorReward(
        gymnasium.make_vec("CartPole-v1", num_envs=N, vectorization_mode="sync",
                           vector_kwargs={"autoreset_mode":
                                          gymnasium.vector.AutoresetMode.SAME_STEP}),
        spec, channels={"x": 0, "th": 2}, mode="step", dt=0.02)
    envs.reset(seed=seeds)
    alone = _cartpole_alone("step", actions, seeds, spec)
    for env, seed in zip(alone, seeds, strict=True):
        env.reset(seed=seed)
    ends = 0
    for t in range(steps):
        _, r, _, _, info = envs.step(actions[t])
        info["stl_robustness"] *= 100  # the info is the caller's: the state is not touched
        for e, env in enumerate(alone):
            _, want, t_e, tr_e, info_e = env.step(int(actions[t, e]))
            assert r[e] == pytest.approx(want, rel=1e-12, abs=1e-12), (t, e)
            assert info["stl_robustness"][e] == pytest.approx(
                100 * info_e["stl_robustness"], rel=1e-12, abs=1e-12), (t, e)
            if t_e or tr_e:
                env.reset()
                ends += 1
    assert ends >= 2


def test_a_native_vector_env_gives_its_step():
    """CartPole's own vector environment (make_vec's default for it): its render_fps, as
    STLReward takes a CartPole's."""
    native = gymnasium.make_vec("CartPole-v1", num_envs=2)
    alone = STLReward(gymnasium.make("CartPole-v1"), "F[0, 0.1] x > 0", channels={"x": 0})
    assert STLVectorReward(native, "F[0, 0.1] x > 0", channels={"x": 0}).dt == alone.dt == 0.02


def test_async_copies_need_dt():
    envs = gymnasium.make_vec("CartPole-v1", num_envs=2, vectorization_mode="async")
    try:
        with pytest.raises(STLRewardError, match="give dt="):
            STLVectorReward(envs, "F[0, 0.1] x > 0", channels={"x": 0})
        wrapped = STLVectorReward(envs, "F[0, 0.1] x > 0", channels={"x": 0}, dt=0.02)
        wrapped.reset(seed=0)  # the workers are alive
        wrapped.step(np.zeros(2, dtype=np.int64))
    finally:
        envs.close()


class _Walker(gymnasium.Env):
    """A Dict observation, the position in ``info``, episodes of random length."""

    metadata: ClassVar[dict] = {"render_fps": 10}

    def __init__(self):
        self.observation_space = gymnasium.spaces.Dict(
            {"p": gymnasium.spaces.Box(-10.0, 10.0, shape=(1,))})
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = 0.0, 0
        self.length = int(self.np_random.integers(3, 12))
        return {"p": np.array([self.pos], np.float32)}, {"pos": self.pos}

    def step(self, action):
        self.pos += float(action[0])
        self.t += 1
        obs = {"p": np.array([self.pos], np.float32)}
        return obs, 0.0, self.t >= self.length, False, {"pos": self.pos}


def test_info_channels_on_a_dict_space_with_masked_resets():
    spec = "F[0, 0.4] p > 0.5"
    seeds, steps = [1, 2, 3, 4], 40
    actions = np.random.default_rng(7).uniform(-1, 1, size=(steps, N, 1))
    envs = STLVectorReward(
        gymnasium.vector.SyncVectorEnv([_Walker] * N, autoreset_mode=(
            gymnasium.vector.AutoresetMode.DISABLED)),
        spec, channels={"p": "info:pos"}, mode="step", dt=0.1)
    envs.reset(seed=seeds)
    alone = [STLReward(_Walker(), spec, channels={"p": "info:pos"}, mode="step", dt=0.1)
             for _ in seeds]
    for env, seed in zip(alone, seeds, strict=True):
        env.reset(seed=seed)
    assert _replay_disabled(envs, alone, actions) >= 2
