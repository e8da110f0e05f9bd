"""The Panda in MuJoCo (the 'sim' extra, installed by the test extras)."""

import numpy as np
import pytest

import stlopt
from stlopt.episodes import SATISFYING


def test_home_posture_points_down_at_the_task_height(env):
    import mujoco

    from stlopt.envs.panda import _R_DOWN

    # MuJoCo's own kinematics (the environment's are NumPy's)
    data = mujoco.MjData(env.model)
    data.qpos[:7] = env.q_home
    mujoco.mj_kinematics(env.model, data)
    site = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
    pos, R = data.site_xpos[site], data.site_xmat[site].reshape(3, 3)
    np.testing.assert_allclose(pos, [0.5, 0.0, 0.4], atol=1e-4)
    np.testing.assert_allclose(R, _R_DOWN, atol=1e-3)


def test_nominal_violates_satisfying_satisfies_and_tracking(task, env):
    nominal = env.run(task.nominal)
    assert nominal.names == ("x", "y", "z") and nominal.T == 1601
    assert not stlopt.satisfied(task.formula, nominal)
    good_params = task.params_from(SATISFYING)
    good = env.run(good_params)
    assert stlopt.satisfied(task.formula, good)
    assert stlopt.robustness(task.formula, good) == pytest.approx(0.05, abs=2e-3)
    # within 1 cm of the reference, height held
    assert env.tracking_error(task.nominal) < 0.01
    assert env.tracking_error(good_params) < 0.01
    assert np.abs(good["z"] - 0.4).max() < 0.01


def test_same_parameters_same_trace_and_batch(task, env):
    """The arm has no noise, so determinism means no state carried between episodes:
    the nominal run after another episode, and from a new environment, is the first
    one to the bit; in a batch beside other parameters it is too."""
    good = task.params_from(SATISFYING)
    a = env.run(task.nominal)
    env.run(good)
    b = task.make_env("panda").run(task.nominal)
    for c in "xyz":
        np.testing.assert_array_equal(env.run(task.nominal)[c], a[c])
        np.testing.assert_array_equal(b[c], a[c])
    batch = env.run_batch(np.stack([good, task.nominal]))
    np.testing.assert_array_equal(batch["y"][1], a["y"])
    assert np.abs(batch["y"][0] - a["y"]).max() > 0.05  # the other episode differs


def test_panda_agrees_with_planar_within_tracking(task, env):
    """Both environments follow the same reference: the paths stay close."""
    p = task.params_from(SATISFYING)
    arm, planar = env.run(p), task.make_env("planar").run(p)
    assert np.abs(arm["x"] - planar["x"]).max() < 0.03


def test_render_shows_arm_regions_and_path(task, env, tmp_path):
    path = env.render(task.params_from(SATISFYING), tmp_path / "arm.png", formula=task.formula,
                      width=320, height=240)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    import struct
    import zlib

    # decode our own PNG (one IDAT, filter 0 rows) and look for the region colours
    idat = data[data.index(b"IDAT") + 4 : data.index(b"IEND") - 8]
    raw = zlib.decompress(idat)
    w, h = struct.unpack(">II", data[16:24])
    img = np.frombuffer(raw, dtype=np.uint8).reshape(h, 3 * w + 1)[:, 1:].reshape(h, w, 3)
    r, g, b = (img[..., i].astype(int) for i in range(3))
    assert img.std() > 20  # not a blank frame
    assert ((g > r + 40) & (g > b + 40)).sum() > 50  # region A (green)
    assert ((b > r + 60) & (b > g + 60)).sum() > 20  # the path (blue)


@pytest.mark.parametrize("params", [
    # found in a study: a 1 s segment from the (0.75, -0.35) corner, out of reach with the
    # gripper down; the arm swung round its base to x = -0.85 m before the fix
    [7.596, 1.0, 4.61, 0.75, -0.35, 0.3, -0.046, 0.75, 0.197],
    [1, 1, 1, 0.75, 0.35, 0.3, -0.35, 0.75, -0.35],  # every corner, as fast as allowed
])
def test_unreachable_or_fast_references_do_not_throw_the_arm_around(env, params):
    """At the workspace's edge the path may lag, but stays near the box (it left it by
    up to 1.2 m before the IK damped near singularities) and ends within 10 cm of the
    last waypoint; the height holds within 1 cm (it was left by up to 0.23 m in these
    two cases while the servos of joints 2 and 4 saturated, before the time scaling)."""
    out, ref, _ = env._simulate(params)
    assert out[0].min() > 0.25 and out[0].max() < 0.80 and np.abs(out[1]).max() < 0.40
    assert np.linalg.norm(out[:2, -1] - ref[:2, -1]) < 0.10
    assert np.abs(out[2] - 0.4).max() < 0.01
