"""Exact Gaussian-process regression in NumPy, sized for black-box STL optimisation.

Why not BoTorch here: with at most a few hundred observations in a handful of
dimensions, a GP is a 60 x 60 Cholesky factorisation; BoTorch spends its time on
torch and autograd around it (0.3-0.7 s per suggestion on the paper task against
~0.03 s here), which made a 60-evaluation BO run take 35 s. This module computes the
same model in closed form:

- the model of BoTorch's default `SingleTaskGP` (0.12 and later): outcomes
  standardised, a constant mean, an RBF kernel with one lengthscale per input and no
  output scale, Gaussian noise; the priors of Hvarfner et al. (2024), lengthscales
  LogNormal(sqrt(2) + log(d) / 2, sqrt(3)) bounded below by 0.025 and noise variance
  LogNormal(-4, 1) bounded below by 1e-4;
- hyperparameters by maximum a posteriori (marginal likelihood plus log priors)
  with L-BFGS-B on analytic gradients, in log space; the constant mean is solved in
  closed form (generalised least squares) at every step, which is its exact optimum;
- warm starts: a fit can start from the previous fit's hyperparameters, and from the
  priors' modes, keeping the better; after a few observations the previous optimum
  is already close, so refits take a few iterations.

`tests/optim/test_gp.py` checks the posterior against BoTorch's at the same
hyperparameters, and the fitted objective against BoTorch's fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular
from scipy.optimize import minimize

__all__ = ["GP", "SharedGP", "fit_gp", "fit_gp_shared", "prior_mode"]

_MIN_LENGTHSCALE = 0.025
_MIN_NOISE = 1e-4
_NOISE_PRIOR = (-4.0, 1.0)  # LogNormal(loc, scale) of the noise variance


def _lengthscale_prior(dim: int) -> tuple[float, float]:
    return math.sqrt(2.0) + 0.5 * math.log(dim), math.sqrt(3.0)


def prior_mode(dim: int) -> np.ndarray:
    """The log hyperparameters ``[log lengthscales..., log noise]`` at the priors'
    modes (BoTorch's initial values)."""
    mu, s = _lengthscale_prior(dim)
    mode_l = max(math.exp(mu - s * s), _MIN_LENGTHSCALE)
    mode_n = max(math.exp(_NOISE_PRIOR[0] - _NOISE_PRIOR[1] ** 2), _MIN_NOISE)
    return np.array([math.log(mode_l)] * dim + [math.log(mode_n)])


@dataclass
class GP:
    """A fitted GP on ``X`` (n x d, the unit box) for one outcome ``y`` (n,)."""

    X: np.ndarray
    theta: np.ndarray  # log lengthscales (d) and log noise variance
    y_mean: float
    y_std: float
    constant: float  # the mean function, standardised units
    Linv: np.ndarray  # inverse of the Cholesky factor of K + noise I (a matmul per query)
    alpha: np.ndarray  # (K + noise I)^-1 (y_standardised - constant)
    objective: float  # the log posterior density reached (per observation)
    converged: bool

    @property
    def lengthscales(self) -> np.ndarray:
        return np.exp(self.theta[:-1])

    @property
    def noise(self) -> float:
        return float(np.exp(self.theta[-1]))

    def predict(self, Xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance of the latent function at ``Xs`` (m x d), in the
        outcome's own units (no observation noise: the simulator is deterministic)."""
        Ks = _rbf(np.atleast_2d(Xs), self.X, self.lengthscales)
        mean = self.constant + Ks @ self.alpha
        V = Ks @ self.Linv.T
        var = np.clip(1.0 - np.einsum("ij,ij->i", V, V), 1e-12, None)
        return self.y_mean + self.y_std * mean, (self.y_std**2) * var


def _rbf(A: np.ndarray, B: np.ndarray, ls: np.ndarray) -> np.ndarray:
    a, b = A / ls, B / ls
    sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.exp(-0.5 * np.clip(sq, 0.0, None))


class _Objective:
    """The negative log posterior of the hyperparameters and its gradient."""

    def __init__(self, X: np.ndarray, y: np.ndarray) -> None:
        self.X, self.y = X, y
        self.n, self.d = X.shape
        self.D2 = (X[:, None, :] - X[None, :, :]) ** 2  # n x n x d
        self.ls_prior = _lengthscale_prior(self.d)

    def factor(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        ls, noise = np.exp(theta[:-1]), math.exp(theta[-1])
        Kf = np.exp(-0.5 * (self.D2 / (ls * ls)).sum(-1))
        K = Kf + noise * np.eye(self.n)
        L = cholesky(K, lower=True, check_finite=False)
        one = np.ones(self.n)
        Ki1 = cho_solve((L, True), one, check_finite=False)
        Kiy = cho_solve((L, True), self.y, check_finite=False)
        c = float(one @ Kiy / (one @ Ki1))
        return Kf, L, Kiy - c * Ki1, c

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            Kf, L, alpha, c = self.factor(theta)
        except np.linalg.LinAlgError:
            return 1e10, np.zeros_like(theta)
        r = self.y - c
        loglik = (-0.5 * r @ alpha - np.log(np.diag(L)).sum()
                  - 0.5 * self.n * math.log(2.0 * math.pi))
        Kinv = cho_solve((L, True), np.eye(self.n), check_finite=False)
        return self._posterior(theta, loglik, np.outer(alpha, alpha) - Kinv, Kf)

    def _posterior(self, theta: np.ndarray, loglik: float, W: np.ndarray, Kf: np.ndarray
                   ) -> tuple[float, np.ndarray]:
        """The negative log posterior and its gradient from the likelihood and ``W`` =
        alpha alpha^T - K^-1 (the likelihood's gradient kernel): the priors and the
        per-observation scale, shared by the single and the shared-kernel fits."""
        ls2 = np.exp(2.0 * theta[:-1])
        noise = math.exp(theta[-1])
        grad = np.empty_like(theta)
        grad[:-1] = 0.5 * np.einsum("ij,ijk->k", W * Kf, self.D2) / ls2
        grad[-1] = 0.5 * noise * np.trace(W)
        mu, s = self.ls_prior
        u = theta[:-1]
        logprior = float((-u - (u - mu) ** 2 / (2 * s * s)).sum())
        grad[:-1] += -1.0 - (u - mu) / (s * s)
        nmu, ns = _NOISE_PRIOR
        v = theta[-1]
        logprior += -v - (v - nmu) ** 2 / (2 * ns * ns)
        grad[-1] += -1.0 - (v - nmu) / (ns * ns)
        # per observation, as gpytorch's marginal log likelihood is
        return -(loglik + logprior) / self.n, -grad / self.n


def fit_gp(X: np.ndarray, y: np.ndarray, *, start: np.ndarray | None = None,
           maxiter: int = 200) -> GP:
    """The MAP GP on ``(X, y)``; ``start`` (a previous fit's ``theta``) is tried beside
    the priors' modes, and the better optimum is kept."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float).reshape(-1)
    n, d = X.shape
    y_mean = float(y.mean())
    y_std = float(y.std(ddof=1)) if n > 1 else 1.0
    if not math.isfinite(y_std) or y_std < 1e-12:
        y_std = 1.0
    ys = (y - y_mean) / y_std
    obj = _Objective(X, ys)
    bounds = [(math.log(_MIN_LENGTHSCALE), math.log(1e3))] * d + [(math.log(_MIN_NOISE), 0.0)]
    starts = [prior_mode(d)] if start is None else [np.asarray(start, dtype=float)]
    if start is not None:
        starts.append(prior_mode(d))
    best = None
    for s0 in starts:
        s0 = np.clip(s0, [b[0] for b in bounds], [b[1] for b in bounds])
        res = minimize(obj, s0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": maxiter})
        if best is None or res.fun < best.fun:
            best = res
        if start is not None and res.success:
            break  # a warm start that converged is kept: the previous optimum moved little
    assert best is not None
    theta = best.x
    try:
        _, L, alpha, c = obj.factor(theta)
    except np.linalg.LinAlgError:  # only at the bounds' extremes: more noise
        theta = theta.copy()
        theta[-1] = max(theta[-1], math.log(1e-2))
        _, L, alpha, c = obj.factor(theta)
    Linv = solve_triangular(L, np.eye(n), lower=True, check_finite=False)
    return GP(X, theta, y_mean, y_std, c, Linv, alpha, -float(best.fun), bool(best.success))


_SLOPE_PRIOR_VAR = 100.0  # the linear trend's slopes: N(0, 100), standardised units per box


def _basis(X: np.ndarray, trend: bool) -> np.ndarray:
    """The mean function's basis: a constant, and the coordinates for a linear trend."""
    one = np.ones((len(X), 1))
    return np.hstack([one, X]) if trend else one


class _SharedObjective(_Objective):
    """The negative log posterior of one kernel shared by ``m`` standardised outcome
    columns (the columns' likelihoods add up; the priors count once). The mean is a
    GLS constant per column or, with ``trend``, a linear function of the inputs with a
    ridge prior on its slopes (universal kriging): far from the data the prediction
    follows the trend instead of falling back to a constant, which matters where the
    outcome is nearly linear in the inputs (a trace sample in waypoint coordinates).
    The coefficients are profiled out at their optimum, so the gradient in the kernel's
    hyperparameters is the usual one (the envelope theorem)."""

    def __init__(self, X: np.ndarray, Y: np.ndarray, trend: bool = False) -> None:
        super().__init__(X, Y)
        self.m = Y.shape[1]
        self.H = _basis(X, trend)
        self.ridge = np.full(self.H.shape[1], 1.0 / _SLOPE_PRIOR_VAR)
        self.ridge[0] = 0.0  # a flat prior on the constant

    def factor(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
        ls, noise = np.exp(theta[:-1]), math.exp(theta[-1])
        Kf = np.exp(-0.5 * (self.D2 / (ls * ls)).sum(-1))
        L = cholesky(Kf + noise * np.eye(self.n), lower=True, check_finite=False)
        KiH = cho_solve((L, True), self.H, check_finite=False)
        KiY = cho_solve((L, True), self.y, check_finite=False)
        A = self.H.T @ KiH + np.diag(self.ridge)
        beta = np.linalg.solve(A, self.H.T @ KiY)  # p x m
        return Kf, L, KiY - KiH @ beta, beta

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            Kf, L, alpha, beta = self.factor(theta)
        except np.linalg.LinAlgError:
            return 1e10, np.zeros_like(theta)
        R = self.y - self.H @ beta
        loglik = (-0.5 * float((R * alpha).sum()) - self.m * np.log(np.diag(L)).sum()
                  - 0.5 * self.n * self.m * math.log(2.0 * math.pi)
                  - 0.5 * float((self.ridge[:, None] * beta * beta).sum())) / self.m
        Kinv = cho_solve((L, True), np.eye(self.n), check_finite=False)
        return self._posterior(theta, loglik, (alpha @ alpha.T) / self.m - Kinv, Kf)


@dataclass
class SharedGP:
    """GPs of ``m`` outcomes (n x m, standardised per column) with one kernel: the
    posterior variance is one number per query point, in each column's units times
    that column's scale."""

    X: np.ndarray
    theta: np.ndarray
    y_mean: np.ndarray  # m
    y_std: np.ndarray  # m
    beta: np.ndarray  # p x m: the mean's coefficients (standardised units)
    Linv: np.ndarray
    alpha: np.ndarray  # n x m
    trend: bool = False  # the mean is linear in the inputs (else a constant)

    @property
    def lengthscales(self) -> np.ndarray:
        return np.exp(self.theta[:-1])

    def predict(self, Xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior means (N x m, outcome units) and the standardised variance (N)."""
        Xs = np.atleast_2d(Xs)
        Ks = _rbf(Xs, self.X, self.lengthscales)
        mean = _basis(Xs, self.trend) @ self.beta + Ks @ self.alpha
        V = Ks @ self.Linv.T
        var = np.clip(1.0 - np.einsum("ij,ij->i", V, V), 1e-12, None)
        return self.y_mean + self.y_std * mean, var


def fit_gp_shared(X: np.ndarray, Y: np.ndarray, *, start: np.ndarray | None = None,
                  maxiter: int = 200, trend: bool = False) -> SharedGP:
    """The MAP kernel shared by the columns of ``Y`` (n x m); as `fit_gp` otherwise
    (``trend``: a linear mean, see `_SharedObjective`)."""
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    n, d = X.shape
    y_mean = Y.mean(axis=0)
    y_std = Y.std(axis=0, ddof=1) if n > 1 else np.ones(Y.shape[1])
    y_std = np.where(np.isfinite(y_std) & (y_std > 1e-12), y_std, 1.0)
    obj = _SharedObjective(X, (Y - y_mean) / y_std, trend)
    bounds = [(math.log(_MIN_LENGTHSCALE), math.log(1e3))] * d + [(math.log(_MIN_NOISE), 0.0)]
    starts = [prior_mode(d)] if start is None else [np.asarray(start, dtype=float),
                                                    prior_mode(d)]
    best = None
    for s0 in starts:
        s0 = np.clip(s0, [b[0] for b in bounds], [b[1] for b in bounds])
        res = minimize(obj, s0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": maxiter})
        if best is None or res.fun < best.fun:
            best = res
        if start is not None and res.success:
            break
    assert best is not None
    theta = best.x
    try:
        _, L, alpha, c = obj.factor(theta)
    except np.linalg.LinAlgError:
        theta = theta.copy()
        theta[-1] = max(theta[-1], math.log(1e-2))
        _, L, alpha, c = obj.factor(theta)
    Linv = solve_triangular(L, np.eye(n), lower=True, check_finite=False)
    return SharedGP(X, theta, y_mean, y_std, np.asarray(c), Linv, alpha, trend)
