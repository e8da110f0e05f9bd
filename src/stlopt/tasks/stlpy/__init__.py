"""stlpy's benchmark scenarios (Kurtz and Lin 2022) as stlopt task files.

Each scenario of stlpy's ``benchmarks`` module, with the sizes of stlpy's ``examples``
(regions, horizon ``T``, dwell time, start state, input bounds; the random layouts drawn
as stlpy draws them, ``np.random.seed`` then ``uniform``, so seed 0 / seed 1 give its
regions without stlpy installed), becomes two packaged tasks:

- ``stlpy-NAME``: the problem stlpy's solvers solve, one bounded control per input per
  step (``ux0, uy0, .., ux<T>, uy<T>`` on the double integrator, ``v0, omega0, ..`` on the
  unicycle): dozens of parameters, for gradient-based trajectory optimisation;
- ``stlpy-NAME-waypoints``: the same specification, start and input bound with a few
  waypoints (durations and positions) tracked under the bound: the black-box optimisers'
  problem.

The specifications are written in stlopt's syntax with the regions named; their space
robustness equals that of stlpy's own formula objects on any trace (tested against stlpy
when it is installed, through `stlopt.from_stlpy`). stlpy's examples also bound the state
(position in the workspace, speed): those are solver constraints, not part of the
specification, and are left out here, as the input bounds are kept.

The task files are generated (``python -m stlopt.tasks.stlpy`` rewrites
``tasks/suite/stlpy-*.toml``; a test fails when a committed file is stale), so a scenario
changes here and nowhere else. Each file carries a known plan (``[satisfying]``) found
by an optimiser, which the suite's test checks: its nominal violates, the plan satisfies.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

__all__ = ["Scenario", "SCENARIOS", "task_texts", "write_suite", "random_multitarget_regions",
           "stepping_stones_regions", "SUITE"]

Box = tuple[float, float, float, float]  # (xmin, xmax, ymin, ymax), stlpy's order
SUITE = Path(__file__).resolve().parent.parent / "suite"


@dataclass(frozen=True)
class Scenario:
    """One stlpy scenario at its example's sizes."""

    name: str
    stlpy_class: str  # the class in stlpy.benchmarks
    description: str
    system: str  # "double-integrator" or "unicycle"
    steps: int  # stlpy's T: the trace has T + 1 samples
    start: tuple[float, ...]  # position (and heading), at rest
    u_bounds: tuple[tuple[float, float], tuple[float, float]]  # per input
    regions: dict[str, str]  # name -> predicate text
    spec: str  # the formula over the regions
    workspace: Box  # waypoint bounds (and the channel bounds of x, y)
    segments: int  # waypoints of the black-box parameterisation
    max_segment: float  # longest waypoint segment, s
    stlpy_args: dict[str, object] = field(default_factory=dict)  # its constructor's
    known_plan: tuple[float, ...] = ()  # d1..dS, x1, y1, ..: a plan that satisfies
    plan_source: str = ""  # how it was found
    known_u: tuple[float, ...] = ()  # ux0, uy0, ..: controls that satisfy (no plan known)
    u_source: str = ""
    note: str = ""

    @property
    def dt(self) -> float:
        return 0.1 if self.system == "unicycle" else 1.0

    @property
    def horizon(self) -> float:
        """The last sample's time in seconds."""
        return self.steps * self.dt

    @property
    def inputs(self) -> tuple[str, str]:
        return ("v", "omega") if self.system == "unicycle" else ("ux", "uy")

    def spec_text(self) -> str:
        lines = [f"{k} := {v};" for k, v in self.regions.items()]
        return "\n".join([*lines, self.spec])


def _num(v: float) -> str:
    """A float as the shortest text that reads back to it (the regions must be exact)."""
    f = float(v)
    return str(int(f)) if f.is_integer() and abs(f) < 1e15 else repr(f)


def _inside(b: Sequence[float]) -> str:
    x0, x1, y0, y1 = (_num(v) for v in b)
    return f"{x0} < x < {x1} & {y0} < y < {y1}"


def _circle(center: Sequence[float], radius: float) -> str:
    """stlpy's circle predicate, ``r^2 - (x - cx)^2 - (y - cy)^2 >= 0``: the same
    robustness (squared distances, not distances)."""
    cx, cy = (_num(c) for c in center)
    return f"(x - {cx}) * (x - {cx}) + (y - {cy}) * (y - {cy}) < {_num(radius * radius)}"


def random_multitarget_regions(num_obstacles: int, num_groups: int, targets_per_group: int,
                               seed: int) -> tuple[list[Box], list[list[Box]]]:
    """stlpy's ``RandomMultitarget`` layout: obstacles 2 x 2, targets 1 x 1, corners
    uniform on [0, 9], drawn in its order from ``np.random.seed(seed)``."""
    rng = np.random.RandomState(seed)
    obstacles = []
    for _ in range(num_obstacles):
        x, y = rng.uniform(0, 9), rng.uniform(0, 9)
        obstacles.append((x, x + 2, y, y + 2))
    groups = []
    for _ in range(num_groups):
        group = []
        for _ in range(targets_per_group):
            x, y = rng.uniform(0, 9), rng.uniform(0, 9)
            group.append((x, x + 1, y, y + 1))
        groups.append(group)
    return obstacles, groups


def stepping_stones_regions(num_stones: int, seed: int) -> list[Box]:
    """stlpy's ``SteppingStones`` layout: 1 x 1 stones, corners uniform on [0, 9]; the
    last stone is the target."""
    rng = np.random.RandomState(seed)
    stones = []
    for _ in range(num_stones):
        x, y = rng.uniform(0, 9), rng.uniform(0, 9)
        stones.append((x, x + 1, y, y + 1))
    return stones


def _multitarget() -> Scenario:
    obstacles, groups = random_multitarget_regions(1, 5, 2, seed=0)
    regions = {f"O{i + 1}": _inside(b) for i, b in enumerate(obstacles)}
    for g, group in enumerate(groups):
        for j, b in enumerate(group):
            regions[f"T{g + 1}{'ab'[j]}"] = _inside(b)
    T = 25
    parts = [f"G[0, {T}] ({' & '.join(f'!O{i + 1}' for i in range(len(obstacles)))})"]
    parts += [f"F[0, {T}] ({' | '.join(f'T{g + 1}{c}' for c in 'ab')})"
              for g in range(len(groups))]
    return Scenario(
        "multitarget", "RandomMultitarget",
        "visit one target of each of 5 pairs (stlpy's seed-0 layout) within 25 steps, "
        "avoiding the obstacle", "double-integrator", T, (5.0, 2.0), ((-0.5, 0.5),) * 2,
        regions, " & ".join(parts), (0.0, 10.0, 0.0, 10.0), 5, 10.0,
        {"num_obstacles": 1, "num_groups": 5, "targets_per_group": 2, "T": T, "seed": 0})


def _stepping_stones() -> Scenario:
    stones = stepping_stones_regions(15, seed=1)
    regions = {f"S{i + 1}": _inside(b) for i, b in enumerate(stones)}
    T = 15
    n = len(stones)
    spec = (f"G[0, {T}] ({' | '.join(f'S{i + 1}' for i in range(n))}) & F[0, {T}] S{n}")
    return Scenario(
        "stepping-stones", "SteppingStones",
        f"reach the last of 15 stones (stlpy's seed-1 layout) within {T} steps, standing on "
        "some stone at every step", "double-integrator", T, (2.0, 1.3), ((-0.5, 0.5),) * 2,
        regions, spec, (0.0, 10.0, 0.0, 10.0), 3, 8.0,
        {"num_stones": 15, "T": T, "seed": 1})


def _door_puzzle() -> Scenario:
    T = 25
    obs = [(8, 15.01, -0.01, 4), (8, 15.01, 6, 10.01), (3.5, 5, -0.01, 2.5),
           (-0.01, 2.5, 4, 6), (3.5, 5, 7.5, 10.01)]
    regions = {f"O{i + 1}": _inside(b) for i, b in enumerate(obs)}
    regions |= {"D1": _inside((12.8, 14, 3.99, 6.01)), "D2": _inside((11.5, 12.7, 3.99, 6.01)),
                "K1": _inside((1, 2, 1, 2)), "K2": _inside((1, 2, 8, 9)),
                "GOAL": _inside((14.1, 14.9, 4.1, 5.9))}
    avoid = " & ".join(f"!O{i + 1}" for i in range(len(obs)))
    spec = (f"G[0, {T}] ({avoid}) & (!D1 U[0, {T}] K1) & (!D2 U[0, {T}] K2) & "
            f"F[0, {T}] GOAL")
    return Scenario(
        "door-puzzle", "DoorPuzzle",
        "pick up two keys before passing their doors, then reach the goal within 25 steps, "
        "avoiding five walls", "double-integrator", T, (6.0, 1.0), ((-0.5, 0.5),) * 2,
        regions, spec, (0.0, 15.0, 0.0, 10.0), 5, 10.0, {"T": T, "N": 2})


def _scenarios() -> dict[str, Scenario]:
    box = (0.0, 10.0, 0.0, 10.0)
    di = "double-integrator"
    u = ((-0.5, 0.5),) * 2
    out = [
        Scenario("reach-avoid", "ReachAvoid",
                 "reach the goal within 10 steps, never entering the obstacle on the "
                 "straight way", di, 10, (1.0, 2.0), u,
                 {"GOAL": _inside((7, 8, 8, 9)), "O": _inside((3, 5, 4, 6))},
                 "G[0, 10] !O & F[0, 10] GOAL", box, 2, 8.0,
                 {"goal_bounds": (7, 8, 8, 9), "obstacle_bounds": (3, 5, 4, 6), "T": 10}),
        Scenario("either-or", "EitherOr",
                 "dwell 5 steps in one of two targets, reach the goal within 20 steps, "
                 "avoid the obstacle", di, 20, (2.0, 2.0), u,
                 {"GOAL": _inside((7, 8, 8, 9)), "T1": _inside((1, 2, 6, 7)),
                  "T2": _inside((7, 8, 4.5, 5.5)), "O": _inside((3, 5, 4, 6))},
                 "F[0, 15] (G[0, 5] T1 | G[0, 5] T2) & G[0, 20] !O & F[0, 20] GOAL",
                 box, 3, 12.0,
                 {"goal": (7, 8, 8, 9), "target_one": (1, 2, 6, 7),
                  "target_two": (7, 8, 4.5, 5.5), "obstacle": (3, 5, 4, 6), "T": 20,
                  "T_dwell": 5}),
        Scenario("narrow-passage", "NarrowPassage",
                 "reach either goal within 25 steps through the passages between four "
                 "obstacles", di, 25, (3.0, 3.6), u,
                 {"O1": _inside((2, 5, 4, 6)), "O2": _inside((5.5, 9, 3.8, 5.7)),
                  "O3": _inside((4.6, 8, 0.5, 3.5)), "O4": _inside((2.2, 4.4, 6.4, 11)),
                  "G1": _inside((7, 8, 8, 9)), "G2": _inside((9.5, 10.5, 1.5, 2.5))},
                 "F[0, 25] (G1 | G2) & G[0, 25] (!O1 & !O2 & !O3 & !O4)",
                 (0.0, 12.0, 0.0, 12.0), 3, 12.0, {"T": 25}),
        _multitarget(),
        _door_puzzle(),
        _stepping_stones(),
        Scenario("nonlinear-reach-avoid", "NonlinearReachAvoid",
                 "the unicycle reaches the round goal within 1.5 s (15 steps of 0.1 s), "
                 "never entering the round obstacle", "unicycle", 15, (1.0, 2.0, 0.0),
                 ((0.0, 10.0), (-5.0, 5.0)),
                 {"GOAL": _circle((7.5, 8.5), 0.75), "O": _circle((3.5, 5), 1.5)},
                 "G[0, 1.5] !O & F[0, 1.5] GOAL", box, 2, 1.5,
                 {"goal_center": (7.5, 8.5), "goal_radius": 0.75,
                  "obstacle_center": (3.5, 5), "obstacle_radius": 1.5, "T": 15}),
    ]
    return {s.name: replace(s, **KNOWN.get(s.name, {})) for s in out}


# Known plans, each checked by tests/tasks/test_suite.py (nominal violates, plan
# satisfies with space robustness > 0.01) and rounded as written here.
KNOWN: dict[str, dict[str, object]] = {
    "reach-avoid": {"known_plan": (3.444, 1.997, 0.0, 4.515, 9.036, 8.94),
                    "plan_source": "cma on space robustness, 300 evaluations (0.40)"},
    "either-or": {"known_plan": (8.0, 5.0, 7.0, 7.5, 5.0, 7.5, 5.0, 7.5, 8.5),
                  "plan_source": "by hand: to the second target's centre, dwell, up to the "
                                 "goal (0.49)"},
    "narrow-passage": {"known_plan": (8.173, 6.081, 9.302, 0.105, 1.487, 7.334, 0.253,
                                      11.684, 3.664),
                       "plan_source": "cma on space robustness, 300 evaluations (0.08)"},
    "multitarget": {"known_plan": (5.974, 1.0, 5.932, 4.536, 1.557, 1.044, 0.124, 1.243,
                                   5.124, 1.489, 6.412, 9.582, 6.332, 1.042, 8.65),
                    "plan_source": "cma on space robustness, 400 evaluations (0.07)"},
    "stepping-stones": {
        "known_u": (-0.5, -0.3168, -0.0412, 0.5, 0.5, -0.4166, 0.1109, 0.5, 0.5, -0.2767,
                    -0.5, 0.5, 0.1291, 0.2342, 0.5, 0.5, 0.5, 0.1507, -0.5, -0.5, -0.5,
                    -0.2616, -0.5, -0.5, -0.5, 0.3636, -0.5, 0.5, -0.5, -0.5, -0.5, -0.5),
        "u_source": "a mixed-integer program (stone per step, big-M) maximising the margin, "
                    "scipy.optimize.milp (HiGHS), 120 s limit (0.15)",
        "note": "no waypoint task: cma found no satisfying plan of 3 waypoints "
                "(best -0.20 in 3 x 400 evaluations)"},
    "door-puzzle": {
        "known_u": (-0.05, -0.5, -0.5, -0.32, -0.5, 0.5, -0.3667, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5,
                    -0.33, 0.5, 0.5, 0.05, 0.5, -0.5, -0.3571, -0.5, -0.5, -0.5, -0.5, 0.5,
                    -0.5, 0.5, -0.5, 0.5, -0.5, 0.0667, -0.5, -0.5, 0.3071, 0.5, 0.5, 0.5, 0.5,
                    0.5, 0.5, 0.5, 0.5, 0.35, -0.5, 0.5, 0.5, -0.5, 0.1, -0.5, -0.5, -0.5,
                    -0.5),
        "u_source": "a mixed-integer program (big-M: each wall's four sides, each key's step, "
                    "the doors closed until then, the goal's step) maximising the margin, "
                    "scipy.optimize.milp (HiGHS), solved to optimality in 300 s (0.40)",
        "note": "no waypoint task: cma found no satisfying plan of 5 waypoints (best -1.19 "
                "in 400 evaluations)"},
    "nonlinear-reach-avoid": {"known_plan": (0.315, 0.929, 9.606, 5.211, 7.191, 9.214),
                              "plan_source": "cma on space robustness, 300 evaluations "
                                             "(0.56)"},
}


SCENARIOS: dict[str, Scenario] = _scenarios()


def _env_settings(s: Scenario, waypoints: bool) -> list[str]:
    env = s.system + ("-waypoints" if waypoints else "")
    lines = [f"[environments.{env}]", f"start = {_list(s.start)}", f"steps = {s.steps}"]
    if s.system == "unicycle":
        lines.append(f"dt = {_num(s.dt)}")
        if waypoints:
            lines += [f"v_max = {_num(s.u_bounds[0][1])}",
                      f"omega_max = {_num(s.u_bounds[1][1])}"]
    elif waypoints:
        lines.append(f"u_max = {_num(s.u_bounds[0][1])}")
    return lines


def _list(v: Sequence[float]) -> str:
    return "[" + ", ".join(_num(c) for c in v) + "]"


def _param(name: str, lo: float, hi: float, nominal: float) -> str:
    return (f"{{ name = {json.dumps(name)}, lower = {_num(lo)}, upper = {_num(hi)}, "
            f"nominal = {_num(nominal)} }}")


def _head(s: Scenario, name: str, env: str, what: str, params: list[str]) -> list[str]:
    return [
        "# Generated by `python -m stlopt.tasks.stlpy` from src/stlopt/tasks/stlpy: do not",
        "# edit by hand.",
        f"# stlpy's {s.stlpy_class} ({', '.join(f'{k}={v}' for k, v in s.stlpy_args.items())})"
        f" at its example's start {list(s.start)}, {what}.",
        *([f"# {s.note}"] if s.note else []),
        "",
        "# the parameters, one inline table each (TOML's top-level keys precede its tables)",
        "parameter = [", *(f"  {p}," for p in params), "]",
        "",
        "[task]",
        f"name = {json.dumps(name)}",
        f"description = {json.dumps(s.description)}",
        f"environment = {json.dumps(env)}",
        'spec = """',
        s.spec_text(),
        '"""',
        "",
    ]


def _channels(s: Scenario) -> list[str]:
    x0, x1, y0, y1 = s.workspace
    return ["[channels]", f"x = [{_num(x0)}, {_num(x1)}]", f"y = [{_num(y0)}, {_num(y1)}]"]


def waypoint_names(segments: int) -> tuple[str, ...]:
    return (*(f"d{i + 1}" for i in range(segments)),
            *(f"{a}{i + 1}" for i in range(segments) for a in "xy"))


def _waypoints_text(s: Scenario) -> str:
    S = s.segments
    x0, x1, y0, y1 = s.workspace
    # nominal: every waypoint at the start, so the plan stays there (and violates)
    params = [_param(f"d{i + 1}", s.dt, s.max_segment, round(s.horizon / S, 6))
              for i in range(S)]
    for i in range(S):
        params.append(_param(f"x{i + 1}", x0, x1, s.start[0]))
        params.append(_param(f"y{i + 1}", y0, y1, s.start[1]))
    bound = (f"|u| <= {_num(s.u_bounds[0][1])} per axis" if s.system != "unicycle" else
             f"0 <= v <= {_num(s.u_bounds[0][1])}, |omega| <= {_num(s.u_bounds[1][1])}")
    lines = _head(s, f"stlpy-{s.name}-waypoints", s.system + "-waypoints",
                  f"{S} waypoints tracked with {bound}", params)
    lines += ["[parameterization]", 'kind = "waypoints"', f"segments = {S}",
              'axes = ["x", "y"]', ""]
    lines += [*_channels(s), "", *_env_settings(s, True)]
    if s.known_plan:
        lines += ["", f"# found {s.plan_source}; checked by tests/tasks/test_suite.py",
                  "[satisfying]"]
        lines += [f"{n} = {_num(v)}" for n, v in zip(waypoint_names(S), s.known_plan,
                                                     strict=True)]
    return "\n".join(lines) + "\n"


def known_controls(s: Scenario) -> np.ndarray | None:
    """The controls (``T+1 x 2``) the waypoint environment applies to the known plan:
    a known control sequence of the controls task, rounded to 1e-4 inside the bounds."""
    if s.known_u:
        return np.asarray(s.known_u, dtype=float).reshape(-1, 2)
    if not s.known_plan:
        return None
    from ...envs.double_integrator import DoubleIntegratorWaypointsEnv, batch_of_one
    from ...envs.unicycle import UnicycleWaypointsEnv
    from ..parameterization import WaypointPlan

    S = s.segments
    p = np.asarray(s.known_plan, dtype=float)
    plan = WaypointPlan(p[:S], p[S:].reshape(S, 2), ("x", "y"))
    if s.system == "unicycle":
        env = UnicycleWaypointsEnv(start=s.start, steps=s.steps, dt=s.dt,
                                   v_max=s.u_bounds[0][1], omega_max=s.u_bounds[1][1])
    else:
        env = DoubleIntegratorWaypointsEnv(start=s.start, steps=s.steps,
                                           u_max=s.u_bounds[0][1])
    a, b = env.controls_batch(batch_of_one(plan))
    u = np.stack([np.asarray(a)[0], np.asarray(b)[0]], axis=-1)
    lo = np.array([s.u_bounds[0][0], s.u_bounds[1][0]])
    hi = np.array([s.u_bounds[0][1], s.u_bounds[1][1]])
    return np.clip(np.round(u, 4), lo, hi)


def _controls_text(s: Scenario) -> str:
    names = [f"{u}{k}" for k in range(s.steps + 1) for u in s.inputs]
    bounds = [s.u_bounds[i % 2] for i in range(len(names))]
    # nominal: no acceleration (the double integrator stays at rest at the start) / no
    # speed (the unicycle stays)
    params = [_param(n, lo, hi, 0.0) for n, (lo, hi) in zip(names, bounds, strict=True)]
    lines = _head(s, f"stlpy-{s.name}", s.system,
                  f"one bounded control per input per step ({len(names)} parameters)", params)
    lines += [*_channels(s), "", *_env_settings(s, False)]
    u = known_controls(s)
    if u is not None:
        how = (f"the controls that stlpy-{s.name}-waypoints's environment applies to its "
               "known plan" if s.known_plan else f"found by {s.u_source}")
        lines += ["", f"# {how}", "[satisfying]"]
        lines += [f"{n} = {_num(v)}" for n, v in zip(names, u.reshape(-1), strict=True)]
    return "\n".join(lines) + "\n"


def task_texts() -> dict[str, str]:
    """File name -> text of every generated task file."""
    out = {}
    for s in SCENARIOS.values():
        if s.known_plan or s.known_u:  # a packaged task comes with a plan that satisfies
            out[f"stlpy-{s.name}.toml"] = _controls_text(s)
        if s.known_plan:
            out[f"stlpy-{s.name}-waypoints.toml"] = _waypoints_text(s)
    return out


def write_suite(check: bool = False) -> list[str]:
    """(Re)write the generated files in ``tasks/suite``; with ``check``, only list the
    stale ones (their names)."""
    stale = []
    texts = task_texts()
    for name, text in texts.items():
        path = SUITE / name
        if not path.exists() or path.read_text() != text:
            stale.append(name)
            if not check:
                path.write_text(text)
    for path in sorted(SUITE.glob("stlpy-*.toml")):  # a scenario's task withdrawn
        if path.name not in texts:
            stale.append(path.name)
            if not check:
                path.unlink()
    return stale


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    stale = write_suite(check="--check" in args)
    if "--check" in args:
        for name in stale:
            print(f"stale: src/stlopt/tasks/suite/{name} (run python -m stlopt.tasks.stlpy)")
        return 1 if stale else 0
    print(f"wrote {len(stale)} file(s)" + (f": {', '.join(stale)}" if stale else ""))
    return 0

