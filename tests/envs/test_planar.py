import numpy as np
import pytest
import torch

import stlopt
from stlopt.envs import Environment
from stlopt.envs.planar import PlanarEnv
from stlopt.envs.profile import waypoint_profile
from stlopt.episodes import SATISFYING
from stlopt.tasks import paper_task


@pytest.fixture(scope="module")
def task():
    return paper_task()


def test_protocol_and_trace_layout(task):
    env = task.make_env("planar")
    assert isinstance(env, Environment)
    tr = env.run(task.nominal)
    assert tr.names == ("x", "y") and tr.T == 1601 and tr.dt == pytest.approx(0.01)
    assert tr.bounds == {"x": (0.30, 0.75), "y": (-0.35, 0.35)}
    assert tr["x"][0] == 0.5 and tr["y"][0] == 0.0  # starts at rest at home


def test_nominal_violates_and_hand_made_set_satisfies(task):
    env = task.make_env("planar")
    nominal = env.run(task.nominal)
    assert not stlopt.satisfied(task.formula, nominal)
    assert stlopt.robustness(task.formula, nominal) < 0
    good = env.run(task.params_from(SATISFYING))
    assert stlopt.satisfied(task.formula, good)
    assert stlopt.robustness(task.formula, good) == pytest.approx(0.05, abs=1e-3)


def test_matches_a_fine_euler_integration():
    """The FFT convolution equals the ODE p'' = wn^2 (r - p) - 2 zeta wn p'."""
    p = paper_task().params_from(SATISFYING)
    env = PlanarEnv(duration=6.0)
    tr = env.run(p)
    h = 2e-5
    n = round(6.0 / h)
    t = np.arange(n + 1) * h
    ref = waypoint_profile(np.array([0.5, 0.0]), p[3:].reshape(3, 2), p[:3], t)
    x, v = np.array([0.5, 0.0]), np.zeros(2)
    out = np.empty((2, 601))
    every = round(0.01 / h)
    for k in range(n + 1):
        if k % every == 0:
            out[:, k // every] = x
        v = v + h * (64.0 * (ref[:, k] - x) - 2 * 0.7 * 8.0 * v)
        x = x + h * v
    assert np.abs(out - np.stack([tr["x"], tr["y"]])).max() < 2e-5


def test_within_a_micrometre_of_the_ode():
    """The README's "within 1 um": against an adaptive high-order solver of the same ODE
    (DOP853, rtol 1e-11) with the continuous reference, over the whole 16 s episode."""
    from scipy.integrate import solve_ivp

    p = paper_task().params_from(SATISFYING)
    tr = PlanarEnv().run(p)
    home, waypoints, durations = np.array([0.5, 0.0]), p[3:].reshape(3, 2), p[:3]

    def rhs(t, s):
        r = waypoint_profile(home, waypoints, durations, np.array([t]))[:, 0]
        return np.concatenate([s[2:], 64.0 * (r - s[:2]) - 2 * 0.7 * 8.0 * s[2:]])

    sol = solve_ivp(rhs, (0.0, 16.0), np.array([0.5, 0.0, 0.0, 0.0]), t_eval=tr.t,
                    method="DOP853", rtol=1e-11, atol=1e-13, max_step=0.01)
    assert sol.success
    err = np.abs(sol.y[:2] - np.stack([tr["x"], tr["y"]])).max()
    assert 0 < err < 1e-6, err


def test_batch_equals_loop_and_seeded_noise():
    env = PlanarEnv(noise=0.5)
    rng = np.random.default_rng(0)
    task = paper_task()
    P = task.from_unit(rng.uniform(size=(5, 9)))
    batch = env.run_batch(P, seed=3)
    assert batch.batch_shape == (5,)
    clean = PlanarEnv().run_batch(P)
    for i in range(5):
        one = PlanarEnv().run(P[i])
        np.testing.assert_allclose(clean["x"][i], one["x"], atol=1e-12)
    again = env.run_batch(P, seed=3)
    np.testing.assert_array_equal(batch["x"], again["x"])  # same seed, same trace
    other = env.run_batch(P, seed=4)
    assert np.abs(other["x"] - batch["x"]).max() > 1e-4  # noise does something
    assert np.abs(batch["x"] - clean["x"]).max() > 1e-4


def test_torch_equals_numpy_and_has_gradients():
    task = paper_task()
    env = task.make_env("planar")
    p = task.params_from(SATISFYING)
    ref = env.run(p)
    pt = torch.tensor(p, requires_grad=True)
    tr = env.run(pt)
    np.testing.assert_allclose(tr["x"].detach().numpy(), ref["x"], atol=1e-12)
    value = stlopt.robustness(task.formula, tr, "smooth")
    value.backward()
    assert torch.isfinite(pt.grad).all() and (pt.grad != 0).any()
    # the gradient agrees with finite differences of the NumPy pipeline
    i, eps = 4, 1e-6  # y1
    hi, lo = p.copy(), p.copy()
    hi[i] += eps
    lo[i] -= eps
    fd = (stlopt.robustness(task.formula, env.run(hi), "smooth")
          - stlopt.robustness(task.formula, env.run(lo), "smooth")) / (2 * eps)
    assert pt.grad[i].item() == pytest.approx(fd, rel=1e-4)


def test_bad_parameters():
    env = PlanarEnv()
    with pytest.raises(ValueError, match=r"3 per segment\), got 4 parameters"):
        env.run(np.zeros(4))
    with pytest.raises(ValueError, match=r"expected a batch .* got batch shape \(\)"):
        env.run_batch(np.zeros(9))
    with pytest.raises(ValueError, match=r"expected one plan, got batch shape \(2,\)"):
        env.run(np.zeros((2, 9)))
