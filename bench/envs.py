"""Environment speed (planar and Panda) and the Panda's motion against its limits.

    python bench/envs.py [--batch 1000] [--repeat 3] [--panda-episodes 3]
                         [--panda-batch 64] [--sample 1000] [--legacy-sample 50]
                         [--tasks paper,panda-3d] [--no-check]

Prints, in one run:

1. seconds per episode and real-time factor: planar (single, batched, noisy, torch
   with a gradient) and the Panda, the previous controller (a copy kept below: a
   Python loop of differential IK and `mj_step` per 500 Hz tick, on the scene as it
   was; its `run_batch` was that loop per episode) beside the current one (IK over the
   reference first, time scaling, `mujoco.rollout`), single and batched;
2. the Panda's motion over each task's box, measured by `stlopt.envs.panda_check`
   (the test's measure): the box's corners (all 2^d if d <= 10, else 1,024 of them) and
   ``--sample`` random parameter sets for the current controller, ``--legacy-sample``
   random sets and as many corners for the previous one (0.5 s an episode).

Run by hand, not by CI; report the machine's load with the numbers.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from stlopt.tasks import packaged_task, paper_task


def best(fn: Any, repeat: int) -> float:
    out = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - start)
    return out


# -- the previous Panda controller, kept to be timed and measured -------------------------

_ARM = 7
_QDOT_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
_SINGULAR_S2 = 0.05**2
_SINGULAR_LAM = 0.05


class _LegacyIK:
    """Damped least-squares steps of the site towards a position and orientation (the
    previous `stlopt.envs.panda._IK`, verbatim but for names)."""

    def __init__(self, model: Any, damping: float = 1e-3, posture_gain: float = 0.05) -> None:
        import mujoco

        self.mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self.jacp = np.zeros((3, model.nv))
        self.jacr = np.zeros((3, model.nv))
        self.lam2 = damping**2
        self.eye6 = np.eye(6)
        self.posture_gain = posture_gain
        self.lo = model.jnt_range[:_ARM, 0]
        self.hi = model.jnt_range[:_ARM, 1]

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:_ARM] = q
        self.mj.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site].copy(), self.data.site_xmat[self.site].reshape(3, 3)

    def step(self, q: np.ndarray, target: np.ndarray, rot: np.ndarray, rest: np.ndarray,
             max_step: np.ndarray | None = None) -> np.ndarray:
        pos, R = self.fk(q)
        self.mj.mj_comPos(self.model, self.data)
        self.mj.mj_jacSite(self.model, self.data, self.jacp, self.jacr, self.site)
        e_pos = target - pos
        e_rot = 0.5 * np.cross(R.T, rot.T).sum(axis=0)
        J = np.vstack([self.jacp[:, :_ARM], self.jacr[:, :_ARM]])
        v0 = self.posture_gain * (rest - q)
        err = np.concatenate([e_pos, e_rot]) - J @ v0
        JJ = J @ J.T
        smin2 = max(float(np.linalg.eigvalsh(JJ)[0]), 0.0)
        lam2 = self.lam2 + (_SINGULAR_LAM**2 * (1.0 - smin2 / _SINGULAR_S2)
                            if smin2 < _SINGULAR_S2 else 0.0)
        dq = v0 + J.T @ np.linalg.solve(JJ + lam2 * self.eye6, err)
        if max_step is not None:
            over = float(np.max(np.abs(dq) / max_step))
            if over > 1.0:
                dq /= over
        return np.clip(q + dq, self.lo, self.hi)


class LegacyPanda:
    """The previous `PandaEnv._simulate` on the scene as it was (every link colliding
    with the floor, the joints' damping passive, Euler), for a `PandaEnv` ``env``'s
    settings; ``record`` keeps the 500 Hz joint state for `panda_check.measure`."""

    def __init__(self, env: Any) -> None:
        from stlopt.envs.panda_model import Q_START, R_DOWN, compile_scene

        self.env, self.R = env, R_DOWN
        self.model = compile_scene(full_contacts=True, site_sensor=False, pd_servos=False)
        ik = _LegacyIK(self.model)
        q = Q_START.copy()
        target = np.array([*env.home, env.height])
        for _ in range(500):
            q = ik.step(q, target, R_DOWN, Q_START)
        self.q_home = q
        kp = self.model.actuator_gainprm[:_ARM, 0]
        self.kp = kp
        self.lead = self.model.dof_damping[:_ARM] / kp

    def episode(self, params: Any, record: bool = False) -> dict[str, np.ndarray]:
        import mujoco

        env = self.env
        ref = env.reference(params)
        model = self.model
        data = mujoco.MjData(model)
        data.qpos[:_ARM] = self.q_home
        data.qpos[_ARM:] = 0.04
        mujoco.mj_forward(model, data)
        ik = _LegacyIK(model)
        site = ik.site
        q_des = self.q_home.copy()
        h = 1.0 / env.control_rate
        out = np.empty((3, env.n_out))
        n = ref.shape[1]
        if record:
            qpos, qvel, demand = (np.empty((n, _ARM)) for _ in range(3))
        for k in range(n):
            if k % env.sub == 0:
                out[:, k // env.sub] = data.site_xpos[site]
            if record:
                qpos[k], qvel[k] = data.qpos[:_ARM], data.qvel[:_ARM]
            nxt = ref[:, min(k + 1, n - 1)]
            q_new = ik.step(q_des, nxt, self.R, self.q_home, _QDOT_MAX * h)
            qdot = (q_new - q_des) / h
            q_des = q_new
            data.ctrl[:_ARM] = q_des + self.lead * qdot
            data.ctrl[_ARM:] = 0.04
            if record:  # the force before the clip (MuJoCo clamps ctrl to its range)
                ctrl = np.clip(data.ctrl[:_ARM], *model.actuator_ctrlrange[:_ARM].T)
                demand[k] = self.kp * (ctrl - data.qpos[:_ARM])
            mujoco.mj_step(model, data)
        result = {"site": out.T, "reference": ref[:, :: env.sub].T}
        if record:
            result.update(qpos=qpos, qvel=qvel, demand=demand)
        return result


def legacy_check(legacy: LegacyPanda, P: np.ndarray, inputs: Any) -> Any:
    """`panda_check.measure` of the previous controller's episodes (no time scaling:
    its lag is not defined, its tracking error includes it)."""
    from stlopt.envs.base import plan_arrays
    from stlopt.envs.panda_check import measure

    env = legacy.env
    runs = [legacy.episode(inputs(p), record=True) for p in P]
    stack = {k: np.stack([r[k] for r in runs]) for k in runs[0]}
    _, waypoints = plan_arrays(inputs(P), env.channels, batched=True)
    return measure(legacy.model, site=stack["site"], reference=stack["reference"],
                   points=env._points(np.asarray(waypoints)),
                   height=env.height if waypoints.shape[-1] == 2 else None,
                   lag=np.full(len(P), np.nan), scaled=np.zeros(len(P), bool),
                   qpos=stack["qpos"], qvel=stack["qvel"], demand=stack["demand"],
                   h=1.0 / env.control_rate, sub=env.sub, lower=env.chain.lower,
                   upper=env.chain.upper)


# -- the bench -----------------------------------------------------------------------------


def corners(task: Any, limit: int = 1024, rng: Any = None) -> np.ndarray:
    """The box's corners: all 2^d if there are at most ``limit``, else ``limit`` of them
    drawn without repetition."""
    d = task.dim
    if 2**d <= limit:
        unit = np.array(list(itertools.product([0.0, 1.0], repeat=d)))
    else:
        rng = rng or np.random.default_rng(0)
        picks = rng.choice(2**d, size=limit, replace=False)
        unit = ((picks[:, None] >> np.arange(d)) & 1).astype(float)
    return task.from_unit(unit)


def planar_rows(args: argparse.Namespace) -> list[tuple[str, float]]:
    task = paper_task()
    rng = np.random.default_rng(0)
    P = task.from_unit(rng.uniform(size=(args.batch, task.dim)))
    planar = task.make_env("planar")
    rows = [("planar, one episode", best(lambda: planar.run(P[0]), args.repeat))]
    rows.append((f"planar, batch of {args.batch} (per episode)",
                 best(lambda: planar.run_batch(P), args.repeat) / args.batch))
    noisy = type(planar.env)(noise=0.5, bounds=planar.env.bounds)
    plans = planar.inputs(P)
    rows.append((f"planar + noise, batch of {args.batch}",
                 best(lambda: noisy.run_batch(plans, seed=1), args.repeat) / args.batch))
    try:
        import torch

        torch.set_num_threads(1)
        import stlopt

        def grad() -> None:
            pt = torch.tensor(P[:256], requires_grad=True)
            stlopt.robustness(task.formula, planar.run_batch(pt), "smooth").sum().backward()

        rows.append(("planar torch + smooth gradient, batch 256",
                     best(grad, args.repeat) / 256))
    except ImportError:
        rows.append(("planar torch: torch not installed", float("nan")))
    return rows


def panda_rows(args: argparse.Namespace) -> tuple[list[tuple[str, float]], Any, Any]:
    task = paper_task()
    rng = np.random.default_rng(0)
    P = task.from_unit(rng.uniform(size=(max(args.panda_batch, args.panda_episodes),
                                         task.dim)))
    env = task.make_env("panda")
    legacy = LegacyPanda(env.env)
    rows = []
    n = args.panda_episodes
    t_old = min(best(lambda p=p: legacy.episode(env.inputs(p)), 1) for p in P[:n])
    rows.append(("panda before: one episode (Python loop, mj_step)", t_old))
    t_old_b = best(lambda: [legacy.episode(env.inputs(p)) for p in P[:n]], 1) / n
    rows.append((f"panda before: run_batch of {n} (a serial loop, per ep.)", t_old_b))
    env.run(P[0])  # compile, caches
    t_new = min(best(lambda p=p: env.run(p), args.repeat) for p in P[:n])
    rows.append(("panda after: one episode (rollout, 1 thread)", t_new))
    nb = args.panda_batch
    t_new_b = best(lambda: env.run_batch(P[:nb]), args.repeat) / nb
    rows.append((f"panda after: run_batch of {nb} ({env.env.threads} threads, per ep.)",
                 t_new_b))
    one = type(env.env)(home=env.env.home, height=env.env.height, bounds=env.env.bounds,
                        threads=1)
    t_new_b1 = best(lambda: one.run_batch(env.inputs(P[:nb])), args.repeat) / nb
    rows.append((f"panda after: run_batch of {nb} (1 thread, per ep.)", t_new_b1))
    return rows, legacy, env


def check_tables(args: argparse.Namespace, legacy: LegacyPanda) -> None:
    from stlopt.envs.panda_check import check_motion, summary

    for name in args.tasks.split(","):
        task = packaged_task(name)
        env = task.make_env("panda")
        rng = np.random.default_rng(1)
        C = corners(task, rng=rng)
        R = task.from_unit(rng.uniform(size=(args.sample, task.dim)))
        start = time.perf_counter()
        after = check_motion(env.env, env.inputs(np.concatenate([C, R])))
        secs = time.perf_counter() - start
        cols = [(f"after: {len(C)} corners + {len(R)} random", summary(after))]
        if args.legacy_sample and name == "paper":
            k = args.legacy_sample
            pick = np.concatenate([C[rng.choice(len(C), size=min(k, len(C)), replace=False)],
                                   R[:k]])
            before = legacy_check(legacy, pick, env.inputs)
            cols.insert(0, (f"before: {min(k, len(C))} corners + {k} random",
                            summary(before)))
        print(f"\n{name} on the Panda ({secs:.0f} s for the 'after' check)")
        width = max(len(r[0]) for _, rows in cols for r in rows) + 2
        for title, rows in cols:
            print(f"  {title}")
            for what, value in rows:
                print(f"    {what:<{width}}{value}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--panda-episodes", type=int, default=3)
    ap.add_argument("--panda-batch", type=int, default=64)
    ap.add_argument("--sample", type=int, default=1000,
                    help="random parameter sets per task for the motion check")
    ap.add_argument("--legacy-sample", type=int, default=50,
                    help="random sets (and as many corners) for the previous controller")
    ap.add_argument("--tasks", default="paper,panda-3d")
    ap.add_argument("--no-check", action="store_true", help="timings only")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} "
          f"({len(os.sched_getaffinity(0))} usable cores)")
    rows = planar_rows(args)
    legacy = None
    try:
        panda, legacy, _ = panda_rows(args)
        rows += panda
    except Exception as exc:  # the sim extra may be missing
        rows.append((f"panda: {exc}", float("nan")))
    print(f"{'environment':<58}{'s / episode':>14}{'real-time x':>14}")
    for name, secs in rows:
        print(f"{name:<58}{secs:>14.6f}{16.0 / secs:>14.1f}")
    if legacy is not None and not args.no_check:
        check_tables(args, legacy)
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
