"""The Panda's motion: kinematics against MuJoCo's, the time scaling against the
datasheet limits, and the measured motion over the paper task's box (every corner and
a random sample) and a sample of the 3-D task's."""

import itertools

import numpy as np
import pytest

from stlopt.envs.panda_check import LIMITS, check_motion
from stlopt.envs.panda_timing import DATASHEET, MARGIN, scale_segments
from stlopt.tasks import packaged_task

pytest.importorskip("mujoco")  # MUJOCO_GL: conftest


def test_numpy_kinematics_are_mujocos(env):
    import mujoco

    model, chain = env.model, env.chain
    q = np.random.default_rng(0).uniform(chain.lower, chain.upper, size=(20, 7))
    pos, rot, jac = chain.jacobian(q)
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for i in range(len(q)):
        data.qpos[:7] = q[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jp, jr, site)
        np.testing.assert_allclose(pos[i], data.site_xpos[site], atol=1e-12)
        np.testing.assert_allclose(rot[i], data.site_xmat[site].reshape(3, 3), atol=1e-12)
        np.testing.assert_allclose(jac[i], np.vstack([jp, jr])[:, :7], atol=1e-12)


def test_box_corners_and_a_random_sample_hold_the_height_and_every_limit(task, env):
    """All 2^9 = 512 corners of the paper task's box and 200 random parameter sets (the
    bench runs 1,000): the gripper within 1 cm of its plane, no joint limit exceeded
    (position, velocity, acceleration, jerk, motor torque), the path within 5 mm of the
    reference's; too-fast plans lag instead."""
    corners = task.from_unit(np.array(list(itertools.product([0.0, 1.0], repeat=task.dim))))
    sample = task.from_unit(np.random.default_rng(7).uniform(size=(200, task.dim)))
    check = check_motion(env.env, env.inputs(np.concatenate([corners, sample])))
    assert len(check) == 712
    assert check.height_error.max() < 0.01
    assert check.path_error.max() < 0.005
    for name in LIMITS:
        assert check.violations[name].sum() == 0, (name, check.peaks[name].max(axis=0))
    assert check.scaled.any() and (check.lag >= 0).all() and check.lag.max() > 1.0


def test_the_3d_task_keeps_its_path_and_limits():
    """panda-3d: 64 of its 4,096 corners and 64 random sets (the bench runs 1,024 and
    1,000)."""
    task = packaged_task("panda-3d")
    env = task.make_env("panda")
    rng = np.random.default_rng(3)
    picks = rng.choice(2**task.dim, size=64, replace=False)
    corners = task.from_unit(((picks[:, None] >> np.arange(task.dim)) & 1).astype(float))
    sample = task.from_unit(rng.uniform(size=(64, task.dim)))
    check = check_motion(env.env, env.inputs(np.concatenate([corners, sample])))
    assert np.isnan(check.height_error).all()  # no plane: the plans move in z
    assert check.path_error.max() < 0.005
    for name in LIMITS:
        assert check.violations[name].sum() == 0, (name, check.peaks[name].max(axis=0))


def test_a_feasible_reference_is_followed_on_time(task, env):
    check = check_motion(env.env, env.inputs(task.nominal[None]))
    assert not check.scaled[0] and check.lag[0] < 1e-12
    assert check.tracking_error[0] < 1e-3


def test_a_too_fast_segment_runs_slower_along_the_same_path(env):
    """1 s from home to the far corner: slowed to the joints' limits, later segments
    start later, and the gripper stays on the path and in its plane (it left the plane
    by 0.2 m before)."""
    p = np.array([1.0, 1.0, 1.0, 0.75, 0.35, 0.3, -0.35, 0.75, -0.35])
    ep = env.env.simulate(p[None])
    traj = ep.trajectory
    assert (traj.durations > traj.requested).all()
    assert np.all(np.diff(traj.lag[0]) >= 0) and traj.lag[0, -1] > 2.0
    check = check_motion(env.env, p[None])
    assert check.height_error[0] < 0.01 and check.path_error[0] < 0.005
    # the time scaling used its margin of the binding limit, not more
    assert check.peaks["velocity"].max() < 1.0 and check.peaks["velocity"].max() > MARGIN - 0.1


def test_scale_segments_is_the_shortest_duration_within_the_limits():
    """Against a brute-force search over durations, on random derivative profiles."""
    rng = np.random.default_rng(0)
    shape = (5, 2, 9, 7)
    qp, qpp, qppp = (rng.normal(scale=s, size=shape) for s in (1.0, 5.0, 30.0))
    alpha = rng.normal(scale=20.0, size=shape)
    grav = rng.uniform(-30, 30, size=shape) * np.array([1, 1, 1, 1, 0.2, 0.2, 0.2])
    damping = np.zeros(7)
    T = scale_segments(np.full(shape[:2], 0.1), qp, qpp, qppp, alpha, grav, damping)

    def ok(Tc):
        y = 1.0 / Tc[..., None, None]
        lim = DATASHEET
        tau = alpha * y**2
        return ((np.abs(qp) * y <= MARGIN * lim.velocity + 1e-9)
                & (np.abs(qpp) * y**2 <= MARGIN * lim.acceleration + 1e-9)
                & (np.abs(qppp) * y**3 <= MARGIN * lim.jerk + 1e-9)
                & (np.abs(tau) <= MARGIN * lim.torque + 1e-9)
                & (np.abs(tau + grav) <= MARGIN * lim.torque + 1e-9)).all(axis=(-1, -2))

    assert (T > 0.1).all()  # every segment too fast as requested
    for f in np.linspace(1.0, 40.0, 200):  # every longer duration is feasible too
        assert ok(T * f).all()
    assert not ok(T * 0.999).any()  # and no shorter one


def test_batches_are_runs_to_the_bit_and_seed_changes_nothing(task, env):
    """A batch larger than a simulation chunk (32), on two threads."""
    P = task.from_unit(np.random.default_rng(11).uniform(size=(35, task.dim)))
    batch = env.run_batch(P)
    for i in (0, 34):
        one = env.run(P[i], seed=i)
        for c in "xyz":
            np.testing.assert_array_equal(batch[c][i], one[c])
    np.testing.assert_array_equal(env.run(P[3], seed=1)["z"], env.run(P[3], seed=2)["z"])


def test_the_floor_contacts_left_out_never_happen():
    """The lowest corners of the 3-D task: with every link colliding with the floor the
    episodes are the same to the bit."""
    from stlopt.envs.panda_model import compile_scene

    task = packaged_task("panda-3d")
    env = task.make_env("panda").env
    low = task.from_unit(np.array([[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
                                   [1, 1, 1, 1, 1, 0, 1, 1, 0, 1, 1, 0],
                                   [0, 1, 0, 0, 0, 0, 1, 1, 0, 1, 0, 0]], dtype=float))
    plans = task.make_env("panda").inputs(low)
    filtered = env.simulate(plans).site
    full = type(env)(home=env.home, height=env.height)
    full.model = compile_scene(full_contacts=True)
    np.testing.assert_array_equal(full.simulate(plans).site, filtered)


def test_regions_with_a_z_extent_are_drawn_in_3d(tmp_path):
    import struct
    import zlib

    from stlopt.envs.panda_render import region_box

    half, mid = region_box({"x": (0.6, 0.7), "y": (0.1, 0.2)}, 0.4)
    assert half == pytest.approx([0.05, 0.05, 0.004]) and mid == pytest.approx([0.65, 0.15, 0.4])
    half, mid = region_box({"x": (0.5, 0.6), "y": (-0.1, 0.1), "z": (-np.inf, 0.38)}, 0.45)
    assert half[2] == pytest.approx(0.19) and mid[2] == pytest.approx(0.19)  # floor to 0.38
    assert region_box({"x": (0.5, 0.6)}, 0.4) is None

    task = packaged_task("panda-3d")
    env = task.make_env("panda")
    path = env.render(task.params_from(task.satisfying), tmp_path / "arm3d.png",
                      formula=task.formula, width=320, height=240)
    data = path.read_bytes()
    raw = zlib.decompress(data[data.index(b"IDAT") + 4: data.index(b"IEND") - 8])
    w, h = struct.unpack(">II", data[16:24])
    img = np.frombuffer(raw, dtype=np.uint8).reshape(h, 3 * w + 1)[:, 1:].reshape(h, w, 3)
    r, g, b = (img[..., i].astype(int) for i in range(3))
    assert ((r > g + 60) & (r > b + 60)).sum() > 40  # O, to avoid (red), a tall box
    assert ((g > r + 40) & (g > b + 40)).sum() > 100  # T (green), a box down to the floor


def test_an_arena_to_stay_in_is_drawn_as_edges_not_as_a_target():
    """Issue 26: a ``G box`` constraint was filled in a target's colour and hid the goal
    inside it. Now the goal is the first target colour, the obstacle red, and the arena
    only the four edges of its slab at the plane's height, around both."""
    from stlopt.envs.panda_render import _AVOID, _COLORS, _STAY, scene_items
    from stlopt.stl import parse
    from stlopt.tasks.regions import regions

    f = parse("F[6,10] (x > 0.6 & x < 0.7 & y > 0.1 & y < 0.2) "
              "& G[0,10] !(x > 0.3 & x < 0.4 & y > 0 & y < 0.1) "
              "& G[0,10] (x > 0.2 & x < 0.9 & y > -0.3 & y < 0.3)")
    items, tall = scene_items(regions(f), 0.4)
    boxes = [(a, b, c) for k, a, b, c in items if k == "box"]
    edges = [(a, b) for k, a, b, c in items if k == "edge" and c == _STAY]
    assert [c for *_, c in boxes] == [_COLORS[0], _AVOID] and not tall
    assert boxes[0][1] == pytest.approx([0.65, 0.15, 0.4])
    assert len(edges) == len(items) - 2 == 4
    corners = {tuple(np.round(p, 9)) for e in edges for p in e}
    assert corners == {(x, y, 0.404) for x in (0.2, 0.9) for y in (-0.3, 0.3)}


def test_a_round_goal_is_a_cylinder_of_its_radius():
    from stlopt.envs.panda_render import _COLORS, scene_items
    from stlopt.stl import parse
    from stlopt.tasks.regions import regions

    f = parse("F[0, 5] (x - 0.6) * (x - 0.6) + (y - 0.1) * (y - 0.1) < 0.0025")
    (item,), tall = scene_items(regions(f), 0.4)
    kind, size, mid, color = item
    assert kind == "cylinder" and color == _COLORS[0] and not tall
    assert size[:2] == pytest.approx([0.05, 0.004]) and mid == pytest.approx([0.6, 0.1, 0.4])
