"""Acquisition functions on NumPy GPs, and their maximisation on the unit box.

- `log_ei`: analytic log expected improvement of one GP (BoTorch's LogEI, computed
  stably far below the incumbent, where EI itself underflows and plain EI gives an
  optimiser nothing to climb);
- `CompositeLogEI`: expected improvement of a *composed* objective g(f_1, ..., f_m),
  each part f_k its own GP and g the metric's AND / OR (Astudillo and Frazier's
  EI-CF, 2019). The expectation is a quasi-Monte Carlo average over fixed normal
  base samples (common random numbers, so the acquisition is a smooth function of x
  that a gradient method can polish), and the improvement's max(., 0) is a softplus
  of temperature ``tau`` taken in log space, as in qLogEI (Ament et al., 2023), so
  candidates whose every sample falls short are still ranked by how close they come;
- `maximize`: candidates from a scrambled Sobol design and from perturbations of the
  best observations (all coordinates, or a random few: in 9 dimensions most of the
  gain is in moving a few parameters), the best few polished by L-BFGS-B on
  finite-difference gradients computed in one vectorised call.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import minimize
from scipy.special import erfcx, log_ndtr
from scipy.stats import norm, qmc

from .gp import GP

__all__ = ["log_ei", "CompositeLogEI", "candidates", "maximize", "normal_base_samples",
           "log_mean_softplus"]

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _log_h(z: np.ndarray) -> np.ndarray:
    """log(phi(z) + z Phi(z)): the log of EI / sigma at standardised improvement z."""
    z = np.asarray(z, dtype=float)
    out = np.empty_like(z)
    hi = z > -1.0
    zh = z[hi]
    out[hi] = np.log(np.exp(-0.5 * zh * zh - _LOG_SQRT_2PI) + zh * np.exp(log_ndtr(zh)))
    zl = -z[~hi]  # > 1
    # phi(z) (1 - |z| Phi(z) / phi(z)), with Phi(z) / phi(z) = sqrt(pi / 2) erfcx(|z| / sqrt 2)
    inner = -zl * math.sqrt(math.pi / 2.0) * erfcx(zl / math.sqrt(2.0))
    far = zl > 1e4  # 1 + inner ~ 1 / z^2, beyond float precision there
    low = np.where(far, -2.0 * np.log(zl), np.log1p(np.where(far, 0.0, inner)))
    out[~hi] = -0.5 * zl * zl - _LOG_SQRT_2PI + low
    return out


def log_ei(gp: GP, X: np.ndarray, best: float) -> np.ndarray:
    """Log expected improvement over ``best`` at the rows of ``X``."""
    mean, var = gp.predict(X)
    sigma = np.sqrt(var)
    return np.log(sigma) + _log_h((mean - best) / sigma)


def normal_base_samples(n: int, m: int, seed: int) -> np.ndarray:
    """``n x m`` scrambled-Sobol standard normal samples (fixed per suggestion)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # n need not be a power of 2
        u = qmc.Sobol(m, scramble=True, seed=seed).random(n)
    return norm.ppf(np.clip(u, 1e-10, 1 - 1e-10))


def log_sigmoid(x: np.ndarray) -> np.ndarray:
    """log(1 / (1 + e^-x)), finite for every finite x (about x where e^-x overflows)."""
    return -np.logaddexp(0.0, -np.asarray(x, dtype=float))


def _log_softplus(x: np.ndarray) -> np.ndarray:
    """log(log(1 + e^x)), exact where e^x underflows (there it is x)."""
    out = np.array(x, dtype=float)
    mid = x > -30.0
    out[mid] = np.log(np.logaddexp(0.0, x[mid]))
    return out


class CompositeLogEI:
    """Log of E[softplus_tau(g(f_1(x), ..., f_m(x)) - best)] by quasi-Monte Carlo."""

    def __init__(self, gps: Sequence[GP], combine: Callable[[np.ndarray], np.ndarray],
                 best: float, base: np.ndarray, tau: float) -> None:
        self.gps, self.combine, self.best = list(gps), combine, float(best)
        self.base, self.tau = base, float(tau)  # base: S x m

    def __call__(self, X: np.ndarray) -> np.ndarray:
        stats = [gp.predict(X) for gp in self.gps]
        mean = np.stack([s[0] for s in stats], axis=-1)  # N x m
        sd = np.sqrt(np.stack([s[1] for s in stats], axis=-1))
        Z = mean[:, None, :] + sd[:, None, :] * self.base[None, :, :]  # N x S x m
        return log_mean_softplus(np.asarray(self.combine(Z), dtype=float), self.best,
                                 self.tau)


def log_mean_softplus(values: np.ndarray, best: float, tau: float,
                      log_weight: np.ndarray | None = None) -> np.ndarray:
    """log of the mean over the last axis of softplus_tau(values - best): a Monte Carlo
    log EI from samples ``values`` (N x S) of the composed objective. ``log_weight``
    (N x S) multiplies each sample's improvement in log space: a soft indicator of a
    constraint holds for a constrained EI (the improvement counts only where it holds)."""
    logs = _log_softplus((values - best) / tau) + math.log(tau)
    if log_weight is not None:
        logs = logs + log_weight
    top = logs.max(axis=1, keepdims=True)
    return (top[:, 0] + np.log(np.exp(logs - top).mean(axis=1)))


def candidates(dim: int, *, rng: np.random.Generator, X: np.ndarray, Y: np.ndarray,
               n_raw: int, n_local: int) -> np.ndarray:
    """``n_raw`` Sobol points of ``[0, 1]^dim`` and ``n_local`` perturbations of the
    five best rows of ``X`` (by ``Y``, mostly the best) at scales 0.01-0.3 of the box,
    half of them in all coordinates and half in a random few."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        raw = qmc.Sobol(dim, scramble=True, seed=rng).random(n_raw)
    order = np.argsort(-np.asarray(Y))[: min(5, len(Y))]
    centres = np.asarray(X)[order]
    pick = np.minimum(rng.geometric(0.5, n_local) - 1, len(centres) - 1)  # mostly the best
    scale = np.array([0.01, 0.05, 0.15, 0.3])[rng.integers(0, 4, n_local)]
    step = rng.normal(size=(n_local, dim)) * scale[:, None]
    few = rng.uniform(size=(n_local, dim)) < min(1.0, 2.0 / dim)
    few[np.arange(n_local), rng.integers(0, dim, n_local)] = True
    mask = np.where((np.arange(n_local) % 2 == 0)[:, None], True, few)
    local = np.clip(centres[pick] + step * mask, 0.0, 1.0)
    return np.vstack([raw, local])


def maximize(acq: Callable[[np.ndarray], np.ndarray], dim: int, *, rng: np.random.Generator,
             X: np.ndarray, Y: np.ndarray, n_raw: int = 512, n_local: int = 512,
             restarts: int = 3, maxiter: int = 40) -> np.ndarray:
    """A maximiser of ``acq`` (vectorised over rows) on ``[0, 1]^dim``.

    Candidates: ``n_raw`` Sobol points and ``n_local`` perturbations of the five best
    observations ``X`` (by ``Y``) at scales 0.01-0.3 of the box; the ``restarts`` best
    candidates are polished by L-BFGS-B and the best point found is returned."""
    cand = candidates(dim, rng=rng, X=X, Y=Y, n_raw=n_raw, n_local=n_local)
    values = acq(cand)
    values = np.where(np.isfinite(values), values, -np.inf)
    best_x, best_v = cand[int(np.argmax(values))], float(np.max(values))
    h = 1e-6
    eye = np.eye(dim) * h

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        v = acq(np.vstack([x, x + eye]))
        if not np.all(np.isfinite(v)):
            return 1e30, np.zeros(dim)
        return -float(v[0]), -(v[1:] - v[0]) / h

    for i in np.argsort(-values)[:restarts]:
        if not math.isfinite(values[i]):
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(fun, cand[i], jac=True, method="L-BFGS-B",
                           bounds=[(0.0, 1.0)] * dim, options={"maxiter": maxiter})
        if math.isfinite(res.fun) and -res.fun > best_v:
            best_x, best_v = np.clip(res.x, 0.0, 1.0), -float(res.fun)
    return np.asarray(best_x, dtype=float)

