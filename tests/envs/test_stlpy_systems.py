"""stlpy's double integrator and unicycle (issue 22): the vectorised rollouts against the
state-space recursions they replace, their gradients, their registry entries, and the
waypoint-tracking variants' bounds."""

import numpy as np
import pytest
import torch

from stlopt.envs import ENVIRONMENTS
from stlopt.envs.double_integrator import (
    DoubleIntegratorEnv,
    DoubleIntegratorWaypointsEnv,
    control_names,
)
from stlopt.envs.unicycle import UnicycleEnv, UnicycleWaypointsEnv
from stlopt.tasks.parameterization import WaypointPlan


def _state_space(x0, u):
    """stlpy's DoubleIntegrator(2) written out: x+ = A x + B u, y = C x + D u."""
    eye, z = np.eye(2), np.zeros((2, 2))
    A = np.block([[eye, eye], [z, eye]])
    B = np.block([[z], [eye]])
    C = np.block([[eye, z], [z, eye], [z, z]])
    D = np.block([[z], [z], [eye]])
    x, ys = np.array(x0, dtype=float), []
    for k in range(u.shape[0]):
        ys.append(C @ x + D @ u[k])
        x = A @ x + B @ u[k]
    return np.array(ys).T  # 6 x (T + 1)


def test_double_integrator_is_stlpys_state_space():
    rng = np.random.default_rng(0)
    T = 12
    u = rng.uniform(-0.5, 0.5, size=(T + 1, 2))
    env = DoubleIntegratorEnv(start=(1.0, 2.0), steps=T)
    tr = env.run(u.reshape(-1))
    want = _state_space([1.0, 2.0, 0.0, 0.0], u)
    got = np.stack([tr[c] for c in ("x", "y", "vx", "vy", "ux", "uy")])
    assert tr.T == T + 1 and tr.dt == 1.0
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_double_integrator_batch_equals_single_runs():
    rng = np.random.default_rng(1)
    env = DoubleIntegratorEnv(start=(0.5, -1.0), steps=5)
    P = rng.normal(size=(4, 12))
    tb = env.run_batch(P)
    assert tb.batch_shape == (4,)
    for i in range(4):
        np.testing.assert_allclose(tb["y"][i], env.run(P[i])["y"], atol=1e-12)


def test_double_integrator_gradient_is_the_step_count():
    """x[T] = x0 + sum_k (T - 1 - k) ux_k: the final position's gradient, by hand."""
    T = 6
    env = DoubleIntegratorEnv(steps=T)
    p = torch.zeros(2 * (T + 1), dtype=torch.float64, requires_grad=True)
    env.run(p)["x"][-1].backward()
    g = p.grad.reshape(T + 1, 2)
    np.testing.assert_allclose(g[:, 0].numpy(), [max(T - 1 - k, 0) for k in range(T + 1)])
    np.testing.assert_allclose(g[:, 1].numpy(), 0.0)


def test_double_integrator_refuses_a_wrong_shape():
    env = DoubleIntegratorEnv(steps=3)
    with pytest.raises(ValueError, match=r"expected N x 8 controls .*got shape \(2, 7\)"):
        env.run_batch(np.zeros((2, 7)))


def test_registry_entries_name_one_control_per_input_per_step():
    assert control_names(1) == ("ux0", "uy0", "ux1", "uy1")
    di = ENVIRONMENTS["double-integrator"]
    assert di.param_names_for(di.resolve_settings({"steps": 2})) == (
        "ux0", "uy0", "ux1", "uy1", "ux2", "uy2")
    uni = ENVIRONMENTS["unicycle"]
    assert uni.param_names_for(uni.resolve_settings({"steps": 1})) == (
        "v0", "omega0", "v1", "omega1")
    assert di.differentiable and di.batched
    assert ENVIRONMENTS["double-integrator-waypoints"].inputs == "waypoints"
    with pytest.raises(ValueError, match="steps"):
        di.resolve_settings({"steps": 2.5})


def _plan(durations, points):
    return WaypointPlan(np.asarray(durations, dtype=float), np.asarray(points, dtype=float),
                        ("x", "y"))


def test_double_integrator_waypoints_bounded_and_arriving():
    env = DoubleIntegratorWaypointsEnv(start=(1.0, 2.0), steps=40, u_max=0.5)
    tr = env.run(_plan([8.0, 8.0], [[3.0, 2.5], [7.5, 8.5]]))
    for c in ("ux", "uy"):
        assert np.abs(tr[c]).max() <= 0.5 + 1e-12
    # the plan ends at 16 s; 24 steps later the double pole at 0.5 has settled
    assert tr["x"][-1] == pytest.approx(7.5, abs=1e-3)
    assert tr["y"][-1] == pytest.approx(8.5, abs=1e-3)
    # the controls it applied, rolled out by the controls environment, give its trace
    u = np.stack([tr["ux"], tr["uy"]], axis=-1).reshape(-1)
    again = DoubleIntegratorEnv(start=(1.0, 2.0), steps=40).run(u)
    np.testing.assert_allclose(again["x"], tr["x"], atol=1e-12)


def test_double_integrator_waypoints_saturate_an_impossible_plan():
    """A 1 s jump of 10 m needs accelerations far beyond 0.5: they are clipped."""
    env = DoubleIntegratorWaypointsEnv(steps=10, u_max=0.5)
    tr = env.run(_plan([1.0], [[10.0, 0.0]]))
    assert np.abs(tr["ux"]).max() == pytest.approx(0.5)
    assert tr["x"][2] <= 0.5 + 1e-12  # two steps at most 0.5 each: x[2] = u0 <= 0.5


def test_double_integrator_waypoints_torch_gradient_matches_finite_differences():
    env = DoubleIntegratorWaypointsEnv(start=(1.0, 2.0), steps=15, u_max=5.0)

    def final_x(d, pts):
        tr = env.run(WaypointPlan(d, pts, ("x", "y")))
        return tr["x"][-5]

    d = torch.tensor([5.0, 6.0], dtype=torch.float64)
    pts = torch.tensor([[3.0, 4.0], [6.0, 7.0]], dtype=torch.float64, requires_grad=True)
    final_x(d, pts).backward()
    eps = 1e-6
    bumped = pts.detach().clone()
    bumped[0, 0] += eps
    fd = (final_x(d, bumped) - final_x(d, pts.detach())) / eps
    assert pts.grad[0, 0].item() == pytest.approx(fd.item(), rel=1e-4, abs=1e-8)


def _euler(x0, u, dt):
    """stlpy's Unicycle.f: x+ = x + dt (v cos th, v sin th, omega)."""
    x, out = np.array(x0, dtype=float), []
    for v, w in u:
        out.append(x.copy())
        x = x + dt * np.array([v * np.cos(x[2]), v * np.sin(x[2]), w])
    return np.array(out).T


def test_unicycle_is_stlpys_forward_euler():
    rng = np.random.default_rng(2)
    T = 15
    u = np.stack([rng.uniform(0, 10, T + 1), rng.uniform(-5, 5, T + 1)], axis=-1)
    env = UnicycleEnv(start=(1.0, 2.0, 0.3), steps=T, dt=0.1)
    tr = env.run(u.reshape(-1))
    assert tr.dt == pytest.approx(0.1) and tr.T == T + 1
    want = _euler([1.0, 2.0, 0.3], u, 0.1)
    np.testing.assert_allclose(np.stack([tr["x"], tr["y"], tr["theta"]]), want, atol=1e-12)


def test_unicycle_torch_gradient_matches_finite_differences():
    env = UnicycleEnv(start=(1.0, 2.0, 0.0), steps=8, dt=0.1)
    rng = np.random.default_rng(3)
    p0 = rng.uniform(-1, 3, size=18)
    p = torch.tensor(p0, requires_grad=True)
    env.run(p)["y"][-1].backward()
    eps = 1e-6
    for i in (0, 1, 7):
        q = p0.copy()
        q[i] += eps
        fd = (env.run(q)["y"][-1] - env.run(p0)["y"][-1]) / eps
        assert p.grad[i].item() == pytest.approx(fd, rel=1e-4, abs=1e-8)


def test_unicycle_waypoints_steers_within_its_bounds():
    env = UnicycleWaypointsEnv(start=(1.0, 2.0, 0.0), steps=15, dt=0.1, v_max=10.0,
                               omega_max=5.0)
    tr = env.run(_plan([0.6, 0.6], [[3.0, 6.0], [7.5, 8.5]]))
    # its controls, recovered from the trace, stay within the bounds
    v = np.hypot(np.diff(tr["x"]), np.diff(tr["y"])) / 0.1
    w = np.diff(tr["theta"]) / 0.1
    assert v.max() <= 10.0 + 1e-9 and np.abs(w).max() <= 5.0 + 1e-9
    # and it gets near the final waypoint (0.3 s after the plan ends)
    assert np.hypot(tr["x"][-1] - 7.5, tr["y"][-1] - 8.5) < 0.75
