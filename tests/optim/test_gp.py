"""The NumPy GP and acquisitions of bo / cbo against BoTorch, the reference they replace."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import approx_fprime
from scipy.stats import norm

from stlopt.optim import make_optimizer
from stlopt.optim.acquisition import (
    CompositeLogEI,
    _log_h,
    log_ei,
    maximize,
    normal_base_samples,
)
from stlopt.optim.gp import GP, _Objective, fit_gp, prior_mode

torch = pytest.importorskip("torch")
botorch = pytest.importorskip("botorch")


def _data(n=30, d=9, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, d))
    y = np.sin(3 * X[:, 0]) + X[:, 1] ** 2 - np.abs(X[:, 2] - 0.5)
    return X, y


def _botorch_gp(X, y):
    from botorch.fit import fit_gpytorch_mll
    from botorch.models import SingleTaskGP
    from botorch.models.transforms.outcome import Standardize
    from gpytorch.mlls import ExactMarginalLogLikelihood

    model = SingleTaskGP(torch.tensor(X), torch.tensor(y)[:, None],
                         outcome_transform=Standardize(m=1))
    fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
    return model.eval()


def _ours_at(model, X, y) -> GP:
    """Our GP with BoTorch's fitted hyperparameters and constant mean."""
    from scipy.linalg import cho_solve, cholesky, solve_triangular

    ls = model.covar_module.lengthscale.detach().numpy().ravel()
    noise = float(model.likelihood.noise.item())
    c = float(model.mean_module.constant.item())
    ys = (y - y.mean()) / y.std(ddof=1)
    theta = np.r_[np.log(ls), math.log(noise)]
    Kf = np.exp(-0.5 * (((X[:, None] - X[None]) / ls) ** 2).sum(-1))
    L = cholesky(Kf + noise * np.eye(len(X)), lower=True)
    alpha = cho_solve((L, True), ys - c)
    Linv = solve_triangular(L, np.eye(len(X)), lower=True)
    return GP(X, theta, float(y.mean()), float(y.std(ddof=1)), c, Linv, alpha, 0.0, True)


def test_the_objective_gradient_is_the_objective_derivative():
    X, y = _data()
    obj = _Objective(X, (y - y.mean()) / y.std(ddof=1))
    theta = prior_mode(9) + np.random.default_rng(1).normal(0, 0.3, 10)
    _, grad = obj(theta)
    numeric = approx_fprime(theta, lambda t: obj(t)[0], 1e-6)
    np.testing.assert_allclose(grad, numeric, atol=1e-6)


def test_the_posterior_is_botorchs_at_the_same_hyperparameters():
    X, y = _data()
    model = _botorch_gp(X, y)
    ours = _ours_at(model, X, y)
    Xs = np.random.default_rng(2).uniform(size=(50, 9))
    with torch.no_grad():
        post = model.posterior(torch.tensor(Xs))
    mean, var = ours.predict(Xs)
    np.testing.assert_allclose(mean, post.mean.numpy().ravel(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(var, post.variance.numpy().ravel(), rtol=0, atol=1e-9)


def test_the_fit_is_at_least_as_good_as_botorchs_under_the_same_objective():
    for seed in range(3):
        X, y = _data(n=20 + 10 * seed, seed=seed)
        obj = _Objective(X, (y - y.mean()) / y.std(ddof=1))
        model = _botorch_gp(X, y)
        theirs = np.r_[np.log(model.covar_module.lengthscale.detach().numpy().ravel()),
                       math.log(model.likelihood.noise.item())]
        ours = fit_gp(X, y)
        assert ours.converged
        assert ours.objective >= -obj(theirs)[0] - 1e-6
        # the same optimum: the relevant lengthscales agree
        np.testing.assert_allclose(ours.lengthscales[:3], np.exp(theirs[:3]), rtol=0.05)
        # and a warm start from it stays there
        again = fit_gp(X, y, start=ours.theta)
        assert again.objective == pytest.approx(ours.objective, abs=1e-9)


def test_log_ei_is_botorchs_log_ei_including_far_below_the_incumbent():
    from botorch.acquisition import LogExpectedImprovement

    X, y = _data()
    model = _botorch_gp(X, y)
    ours = _ours_at(model, X, y)
    Xs = np.random.default_rng(3).uniform(size=(40, 9))
    for best in (float(y.max()), float(y.max()) + 5.0, float(y.max()) + 50.0):
        with torch.no_grad():
            ref = LogExpectedImprovement(model, best_f=best)(torch.tensor(Xs)[:, None, :])
        got = log_ei(ours, Xs, best)
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, ref.numpy(), rtol=1e-6, atol=1e-6)


def test_log_h_is_the_closed_form_where_that_is_representable():
    z = np.array([-30.0, -8.0, -3.0, -1.0, -0.5, 0.0, 0.7, 4.0])
    exact = np.log(norm.pdf(z) + z * norm.cdf(z))
    np.testing.assert_allclose(_log_h(z), exact, rtol=1e-9)
    assert np.all(np.diff(_log_h(np.array([-1e6, -1e5, -1e4, -1e3]))) > 0)


def test_composite_ei_with_one_part_is_ei():
    X, y = _data()
    gp = fit_gp(X, y)
    Xs = np.random.default_rng(4).uniform(size=(20, 9))
    best = float(y.max())
    acq = CompositeLogEI([gp], lambda Z: Z[..., 0], best, normal_base_samples(4096, 1, 0),
                         tau=1e-6)
    np.testing.assert_allclose(np.exp(acq(Xs)), np.exp(log_ei(gp, Xs, best)), rtol=0.02,
                               atol=1e-4)


def test_composite_ei_composes_the_parts_samples():
    """E[max(min(f1, f2) - best, 0)] by the acquisition against a direct Monte Carlo."""
    X, y = _data()
    g1, g2 = fit_gp(X, y), fit_gp(X, -y + X[:, 3])
    x = np.random.default_rng(5).uniform(size=(1, 9))
    best = 0.0
    acq = CompositeLogEI([g1, g2], lambda Z: Z.min(axis=-1), best,
                         normal_base_samples(8192, 2, 1), tau=1e-6)
    (m1,), (v1,) = g1.predict(x)
    (m2,), (v2,) = g2.predict(x)
    rng = np.random.default_rng(6)
    s = np.minimum(m1 + math.sqrt(v1) * rng.normal(size=400_000),
                   m2 + math.sqrt(v2) * rng.normal(size=400_000))
    assert math.exp(acq(x)[0]) == pytest.approx(np.maximum(s - best, 0).mean(), rel=0.03)


def test_maximize_finds_a_known_maximum():
    target = np.array([0.2, 0.8, 0.55])
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(10, 3))
    x = maximize(lambda P: -((P - target) ** 2).sum(-1), 3, rng=rng, X=X,
                 Y=-((X - target) ** 2).sum(-1))
    np.testing.assert_allclose(x, target, atol=1e-4)


def _sphere(x):
    return -float(((x - 0.3) ** 2).sum())


def test_bo_ask_batch_gives_distinct_points_deterministically():
    def run(q):
        opt = make_optimizer("bo", 3, seed=4, n_init=3, batch=q)
        for _ in range(3):
            for x in opt.ask_batch():
                opt.tell(x, _sphere(x))
        return np.array(opt.X)

    a, b = run(2), run(2)
    np.testing.assert_array_equal(a, b)
    batch = a[3:5]
    assert not np.allclose(batch[0], batch[1])
    one = run(1)
    np.testing.assert_array_equal(one[:3], a[:3])  # the design does not depend on q
    with pytest.raises(ValueError, match="at least 1 point"):
        make_optimizer("bo", 3, seed=0).ask_batch(0)


def test_bo_closes_in_on_a_smooth_maximum():
    opt = make_optimizer("bo", 4, seed=0)
    for _ in range(30):
        x = opt.ask()
        opt.tell(x, _sphere(x))
    assert max(opt.Y) > -1e-3


@pytest.mark.parametrize("trend", [False, True])
def test_shared_objective_gradient_matches_finite_differences(trend):
    from stlopt.optim.gp import _SharedObjective

    rng = np.random.default_rng(3)
    X = rng.uniform(size=(12, 3))
    Y = np.column_stack([np.sin(4 * X[:, 0]), X @ [1.0, -2.0, 0.5], rng.normal(size=12)])
    obj = _SharedObjective(X, (Y - Y.mean(0)) / Y.std(0), trend)
    theta = np.array([-1.0, -0.5, 0.3, -4.0])
    _, grad = obj(theta)
    h = 1e-6
    fd = [(obj(theta + h * e)[0] - obj(theta - h * e)[0]) / (2 * h) for e in np.eye(4)]
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-7)


def test_one_column_shared_gp_is_the_single_gp():
    from stlopt.optim.gp import fit_gp, fit_gp_shared

    rng = np.random.default_rng(1)
    X = rng.uniform(size=(15, 2))
    y = np.sin(3 * X[:, 0]) + X[:, 1]
    single, shared = fit_gp(X, y), fit_gp_shared(X, y[:, None])
    Xs = rng.uniform(size=(5, 2))
    np.testing.assert_allclose(shared.theta, single.theta, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(shared.predict(Xs)[0][:, 0], single.predict(Xs)[0], rtol=1e-5)


def test_a_linear_trend_extrapolates_a_linear_outcome():
    """Far from the data a constant mean falls back to the average; the trend follows
    the line (what a trace sample does in the waypoint coordinates)."""
    from stlopt.optim.gp import fit_gp_shared

    rng = np.random.default_rng(0)
    X = rng.uniform(0.0, 0.3, size=(8, 2))
    Y = (2.0 * X[:, 0] - X[:, 1])[:, None]
    far = np.array([[1.0, 0.0]])
    lin = fit_gp_shared(X, Y, trend=True).predict(far)[0][0, 0]
    flat = fit_gp_shared(X, Y, trend=False).predict(far)[0][0, 0]
    assert abs(lin - 2.0) < 0.1 < abs(flat - 2.0)
