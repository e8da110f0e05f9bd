"""STL rewards in a Gymnasium loop: `STLReward` beside the way stl-gym and auto-shaping
compute the same reward with RTAMT.

    python bench/gym_reward.py [--episodes 3] [--steps 999] [--vector 64]

MountainCarContinuous-v0 (30 Hz; episodes of its own 999-step limit under a seeded
random policy, the same actions for every row, so no episode ends early) with the suite
task's specification (horizon 10 s = 300 steps):
``F[0, 3] x < -0.9 & G[0, 10] !(x < -1.15) & G[0, 4] x < 0.3 & F[4, 10] x >= 0.45``.
Per row: the wall time of one episode (reset + steps, median of ``--episodes``) and the
latency of one ``step`` call (mean and 99th percentile over all steps), environment
included; the first row is the bare environment.

The peers, mirrored from their code (github.com/nphamilton/stl-gym ``stlgym/stlgym.py``
and github.com/luigiberducci/auto-shaping ``auto_shaping/tltl_shaping.py``,
``bhnr_shaping.py``, ``utils/utils.py``), written here for the benchmark, on RTAMT
0.4.10's Python discrete-time monitors:

- stl-gym, sparse: one ``StlDiscreteTimeSpecification`` parsed at construction; the
  variables are appended after every step (its first sample is the first step's
  observation, at time 0); at the end of the episode ``evaluate`` on the whole record,
  the value at time 0.
- stl-gym, dense: the same, evaluated on the whole record at every step once the
  record is longer than the horizon (its ``dense`` option).
- auto-shaping TLTL: the reset state and every step collected (time 1, 2, ..); at the
  end a new ``STLSpecification`` is declared, parsed and evaluated on the episode.
- auto-shaping BHNR: at every step a new specification parsed and evaluated on the
  last 10 samples (its default window). BHNR uses RTAMT's ``filtering`` branch (a git
  branch, not on PyPI); 0.4.10's offline monitor stands in for it.
- RTAMT online: ``StlDiscreteTimeOnlineSpecification`` (pastified), one ``update`` per
  step, the per-step monitor RTAMT offers (values H samples late, so no reward before
  the horizon; latency only).

The last column checks end-of-episode values (space robustness, to 1e-12): ours against
RTAMT's offline monitor on our samples; the peers' against stlopt on their own record
(stlopt's clipped signal at time 0 where a record is shorter than the horizon, as
RTAMT clips).
With ``--vector N``, a second table: N copies in one synchronous vector environment, one
``step`` for all of them: `STLVectorReward` (one batched evaluation a step) beside N
copies each wrapped in `STLReward` and N copies of stl-gym's sparse reward; its check
column compares the copies' end values with the N wrapped `STLReward` copies'.

Run by hand, not by CI; the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections import deque
from typing import Any

import gymnasium
import numpy as np
import rtamt

import stlopt
from stlopt.gym_reward import STLReward
from stlopt.gym_vector_reward import STLVectorReward

SPEC = "F[0, 3] x < -0.9 & G[0, 10] !(x < -1.15) & G[0, 4] x < 0.3 & F[4, 10] x >= 0.45"
RTAMT = ("(eventually[0:90](x < -0.9)) and (always[0:300](not(x < -1.15))) and "
         "(always[0:120](x < 0.3)) and (eventually[120:300](x >= 0.45))")
SAMPLES = "F[0, 90] x < -0.9 & G[0, 300] !(x < -1.15) & G[0, 120] x < 0.3 & F[120, 300] x >= 0.45"
HORIZON = 300  # samples


def make_env(steps: int) -> Any:
    return gymnasium.make("MountainCarContinuous-v0", max_episode_steps=steps)


class StlGymLike(gymnasium.Wrapper):
    """stl-gym's reward (STLGym.compute_reward) on gymnasium's five-tuple API."""

    def __init__(self, env: Any, dense: bool) -> None:
        super().__init__(env)
        self.dense, self.timestep, self.horizon_length = dense, 1, HORIZON
        self.spec_ = rtamt.StlDiscreteTimeSpecification()
        self.spec_.declare_var("x", "float")
        self.spec_.spec = RTAMT
        self.spec_.parse()
        self.data: dict[str, list[float]] = {"time": [], "x": []}
        self.step_num = 0
        self.value: float | None = None

    def reset(self, **kwargs: Any) -> Any:
        self.step_num = 0
        self.data = {"time": [], "x": []}
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        obs, _, terminated, truncated, info = self.env.step(action)
        self.data["time"].append(self.step_num * self.timestep)
        self.step_num += 1
        self.data["x"].append(float(obs[0]))
        done = terminated or truncated
        reward = 0.0
        if (not self.dense and done) or \
                (self.dense and self.timestep * self.step_num > self.horizon_length):
            reward = self.spec_.evaluate(self.data)[0][1]
            self.value = reward
        return obs, reward, terminated, truncated, info


def _monitor(data: dict[str, Any]) -> list:
    """auto-shaping's monitor_stl_episode: a new specification for every call."""
    spec = rtamt.STLSpecification()
    spec.declare_var("x", "float")
    spec.spec = RTAMT
    spec.parse()
    return spec.evaluate({k: list(v) for k, v in data.items()})


class AutoShapingLike(gymnasium.Wrapper):
    """auto-shaping's CollectionWrapper + TLTL (terminal) or BHNR (per step, window)."""

    def __init__(self, env: Any, method: str, window_len: int | None = None) -> None:
        super().__init__(env)
        self.method, self.window_len = method, window_len
        self.episode: dict[str, deque] = {}
        self.time = 0.0
        self.value: float | None = None

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self.episode = {"x": deque(maxlen=self.window_len), "time": deque(maxlen=self.window_len)}
        self.time = 1.0
        self.episode["x"].append(float(obs[0]))
        self.episode["time"].append(self.time)
        return obs, info

    def step(self, action: Any) -> Any:
        obs, _, terminated, truncated, info = self.env.step(action)
        self.episode["x"].append(float(obs[0]))
        self.time += 1.0
        self.episode["time"].append(self.time)
        reward = 0.0
        if self.method == "tltl" and (terminated or truncated):
            reward = _monitor(self.episode)[0][1]
            self.value = reward
        elif self.method == "bhnr" and len(self.episode["time"]) > 1:
            reward = _monitor(self.episode)[0][1]
        return obs, reward, terminated, truncated, info


class RtamtOnline(gymnasium.Wrapper):
    """RTAMT's discrete-time online monitor, one update per sample."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.value: float | None = None

    def _new(self) -> None:
        self.spec_ = rtamt.StlDiscreteTimeOnlineSpecification()
        self.spec_.declare_var("x", "float")
        self.spec_.spec = RTAMT
        self.spec_.parse()
        self.spec_.pastify()
        self.k = 0

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self._new()
        self.spec_.update(self.k, [("x", float(obs[0]))])
        return obs, info

    def step(self, action: Any) -> Any:
        obs, _, terminated, truncated, info = self.env.step(action)
        self.k += 1
        v = self.spec_.update(self.k, [("x", float(obs[0]))])
        return obs, (v if self.k >= HORIZON else 0.0), terminated, truncated, info


def episodes(env: Any, actions: np.ndarray, n: int) -> tuple[list[float], list[float], Any]:
    """Per-episode wall times and per-step latencies of ``n`` episodes."""
    walls, lat = [], []
    last = None
    for _ in range(n):
        start = time.perf_counter()
        env.reset(seed=0)
        for a in actions:
            t0 = time.perf_counter()
            _, r, terminated, truncated, info = env.step(a)
            lat.append(time.perf_counter() - t0)
            if terminated or truncated:
                break
        walls.append(time.perf_counter() - start)
        last = (r, info)
    return walls, lat, last


def rtamt_offline(x: np.ndarray) -> float:
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    spec.declare_var("x", "float")
    spec.spec = RTAMT
    spec.parse()
    return spec.evaluate({"time": list(range(x.size)), "x": x.tolist()})[0][1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--steps", type=int, default=999)
    ap.add_argument("--vector", type=int, default=0, help="copies: the vector table")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (args.steps, 1)).astype(np.float32)
    ch = {"x": 0}
    rows: list[tuple[str, Any, str]] = [
        ("bare environment", make_env(args.steps), "-"),
        ("stlopt STLReward, terminal, space", STLReward(make_env(args.steps), SPEC, ch), "ours"),
        ("stlopt STLReward, step, space",
         STLReward(make_env(args.steps), SPEC, ch, mode="step"), "ours"),
        ("stlopt STLReward, step, smooth",
         STLReward(make_env(args.steps), SPEC, ch, metric="smooth", mode="step"), "-"),
        ("stlopt STLReward, step, agm",
         STLReward(make_env(args.steps), SPEC, ch, metric="agm", mode="step"), "-"),
        ("stl-gym, sparse (RTAMT offline at the end)", StlGymLike(make_env(args.steps), False),
         "theirs"),
        ("stl-gym, dense (RTAMT offline every step past H)",
         StlGymLike(make_env(args.steps), True), "theirs"),
        ("auto-shaping TLTL (parse + RTAMT offline at the end)",
         AutoShapingLike(make_env(args.steps), "tltl"), "theirs"),
        ("auto-shaping BHNR (parse + RTAMT offline every step, window 10)",
         AutoShapingLike(make_env(args.steps), "bhnr", window_len=10), "-"),
        ("RTAMT online, update every step", RtamtOnline(make_env(args.steps)), "-"),
    ]
    out = []
    for name, env, check in rows:
        episodes(env, actions[:5], 1)  # warm up (numba, first reset)
        walls, lat, (_, info) = episodes(env, actions, args.episodes)
        lat_us = np.array(lat) * 1e6
        same = "-"
        if check == "ours":  # our end value against RTAMT's offline monitor, our samples
            ref = rtamt_offline(env.trace["x"])
            same = "yes (= RTAMT)" if abs(info["stl_robustness"] - ref) <= 1e-12 else "NO"
        elif check == "theirs":  # their end value against stlopt on their record
            xs = np.array(env.data["x"] if isinstance(env, StlGymLike) else env.episode["x"])
            ours = float(stlopt.robustness(SAMPLES, stlopt.Trace.from_arrays(dt=1.0, x=xs),
                                           at="all").values[0])
            same = "yes (= stlopt)" if abs(env.value - ours) <= 1e-12 else "NO"
        out.append((name, statistics.median(walls) * 1e3, lat_us.mean(), np.percentile(lat_us, 99),
                    same))
    load = os.getloadavg()
    print(f"MountainCarContinuous-v0, {args.steps} steps per episode, horizon {HORIZON} steps, "
          f"{args.episodes} episodes per row; load average {load[0]:.2f} / {load[1]:.2f} on "
          f"{os.cpu_count()} cores; gymnasium {gymnasium.__version__}\n")
    print("| reward | episode (ms, median) | step latency mean (us) | step p99 (us) | "
          "end value checked |")
    print("|---|---:|---:|---:|---|")
    for name, wall, mean, p99, same in out:
        print(f"| {name} | {wall:,.1f} | {mean:,.0f} | {p99:,.0f} | {same} |")


    if args.vector:
        vector_table(args.vector, args.steps)


def vector_table(n: int, steps: int) -> None:
    """One synchronous vector environment of ``n`` copies, one episode of ``steps``."""
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, n, 1)).astype(np.float32)
    ch = {"x": 0}

    def copies(wrap: Any) -> Any:
        return gymnasium.vector.SyncVectorEnv([lambda: wrap(make_env(steps))] * n)

    def vec() -> Any:
        return gymnasium.make_vec("MountainCarContinuous-v0", num_envs=n,
                                  vectorization_mode="sync", max_episode_steps=steps)

    rows = [
        ("bare vector environment", vec()),
        ("stlopt STLVectorReward, terminal, space", STLVectorReward(vec(), SPEC, ch)),
        ("stlopt STLVectorReward, step, space", STLVectorReward(vec(), SPEC, ch, mode="step")),
        ("stlopt STLVectorReward, step, smooth",
         STLVectorReward(vec(), SPEC, ch, metric="smooth", mode="step")),
        (f"{n} copies in STLReward, terminal, space", copies(lambda e: STLReward(e, SPEC, ch))),
        (f"{n} copies in STLReward, step, space",
         copies(lambda e: STLReward(e, SPEC, ch, mode="step"))),
        (f"{n} copies in stl-gym's sparse reward", copies(lambda e: StlGymLike(e, False))),
    ]
    ends: dict[str, np.ndarray] = {}
    out = []
    for name, env in rows:
        env.reset(seed=0)
        env.step(actions[0])  # warm up (numba, first reset)
        env.reset(seed=list(range(n)))
        t0 = time.perf_counter()
        for a in actions:
            info = env.step(a)[4]
        wall = time.perf_counter() - t0
        if "stl_robustness" in info:
            ends[name] = np.asarray(info["stl_robustness"], dtype=float)
        out.append((name, wall))
    ref = ends.get(f"{n} copies in STLReward, terminal, space")
    load = os.getloadavg()
    print(f"\n{n} copies of MountainCarContinuous-v0 in one SyncVectorEnv, one episode of "
          f"{steps} steps; load average {load[0]:.2f} / {load[1]:.2f}\n")
    print("| reward | step of all copies (us, mean) | per copy-step (us) | end values = "
          "copies in STLReward |")
    print("|---|---:|---:|---|")
    for name, wall in out:
        same = "-"
        if name in ends and ref is not None and "space" in name:
            same = "yes" if np.allclose(ends[name], ref, rtol=0, atol=1e-12) else "NO"
        print(f"| {name} | {wall / steps * 1e6:,.0f} | {wall / steps / n * 1e6:,.1f} | {same} |")


if __name__ == "__main__":
    main()
