"""The task suite: each packaged task's nominal parameters violate its specification
and its known satisfying set satisfies it, on every environment the task is made for.
The shapes the paper's spec lacks: obstacle avoidance, ordering with until, patrol
(recurrence), reach-and-stay, a 3-D Panda task, a Gymnasium task."""

from __future__ import annotations

import numpy as np
import pytest

import stlopt
from stlopt.episodes import SATISFYING
from stlopt.tasks import packaged_task, packaged_tasks

CASES = [(name, env) for name in packaged_tasks() for env in packaged_task(name).environments]


def test_the_suite_has_the_shapes_the_paper_lacks():
    names = set(packaged_tasks())
    assert {"paper", "obstacle", "until", "patrol", "reach-stay", "panda-3d"} <= names
    assert len(names - {"paper"}) >= 6 or "mountain-car" not in names
    texts = {n: packaged_task(n).spec for n in names}
    assert " U[" in texts["until"] and "G[0, 16] !O" in texts["obstacle"]
    assert "G[0, 10] F[0, 5]" in texts["patrol"] and "F[2, 8] G[0, 4]" in texts["reach-stay"]
    assert "z <" in texts["panda-3d"]


@pytest.mark.parametrize("name, env", CASES)
def test_nominal_violates_and_the_known_set_satisfies(name, env):
    task = packaged_task(name)
    if env == "panda":
        pytest.importorskip("mujoco")  # MUJOCO_GL: conftest
    # the paper's file is kept byte for byte (its text is every stored run's identity)
    known = SATISFYING if name == "paper" else task.satisfying
    assert known is not None, f"{name}: no [satisfying] set"
    sim = task.make_env(env)
    nominal = sim.run(task.nominal)
    good = sim.run(task.params_from(known))
    assert not stlopt.satisfied(task.formula, nominal)
    assert stlopt.satisfied(task.formula, good)
    # space robustness agrees in sign with satisfaction, with a margin a test can see
    assert stlopt.robustness(task.formula, nominal, "space") < 0
    assert stlopt.robustness(task.formula, good, "space") > 0.01


def test_the_3d_task_moves_in_z():
    pytest.importorskip("mujoco")  # MUJOCO_GL: conftest
    task = packaged_task("panda-3d")
    env = task.make_env()
    ref = env.env.reference(env.inputs(task.params_from(task.satisfying)))
    # starts at home and the task's height; ends at the last waypoint, low in the target
    np.testing.assert_allclose(ref[:, 0], [0.5, 0.0, 0.45], atol=1e-12)
    np.testing.assert_allclose(ref[:, -1], [0.66, 0.0, 0.17], atol=1e-12)
    tr = env.run(task.params_from(task.satisfying))
    assert tr["z"].max() > 0.48 and tr["z"][-1] < 0.19
