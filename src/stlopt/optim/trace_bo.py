"""Trace-level composite Bayesian optimisation: model the trace, compose the formula.

`cbo` models the values of a formula's top-level parts, which helps only where the
specification is a conjunction of windows; under ``G F``, until or reach-and-stay the
parts are as rough as the whole. What every specification shares is that its value is
a known function of the trace (Astudillo and Frazier's composite functions, 2019,
with the STL robustness as the outer function). So this optimiser models the trace:

- the channels the formula reads on a coarse grid of their own samples
  (`TraceObjective`), reduced by principal components to the few directions in which
  the observed traces differ (their count grows with the data, up to ``components``);
- one GP per component score sharing one kernel (`gp.fit_gp_shared`: a matrix-normal
  model whose output covariance is the traces' own), fitted by MAP and warm-started;
- the acquisition: expected improvement of the metric's robustness of sampled traces
  (trace = mean + sampled scores x components), by quasi-Monte Carlo in log space as
  `cbo`'s. Candidates (Sobol points and perturbations of the best observations, the
  perturbations confined to a trust region in 12 or more dimensions) are screened
  with a few samples, and the best few scored with many.

Told the trace of each evaluation (the run loop does it: ``needs_trace``) and
composed with the run's `TraceObjective` (``compose_trace``).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from scipy.stats import qmc

from .acquisition import candidates, log_mean_softplus, normal_base_samples
from .bo import BayesOpt
from .gp import SharedGP, fit_gp_shared
from .trace_objective import TraceObjective

__all__ = ["TraceBO"]

_VARIANCE_KEPT = 1.0 - 1e-6  # the share of the traces' variance the components keep


class _TraceGP:
    """The posterior of whole traces: the shared GP's mean for the samples that vary
    (the constant ones as observed) and its variance in standardised units."""

    def __init__(self, gp: SharedGP, keep: np.ndarray, V: np.ndarray, root: np.ndarray) -> None:
        self.gp, self.keep, self.const = gp, keep, V[0].copy()

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean, var = self.gp.predict(X)
        out = np.broadcast_to(self.const, (len(mean), self.const.size)).copy()
        if self.keep.any():
            out[:, self.keep] = mean
        return out, var


class TraceBO(BayesOpt):
    name = "tbo"
    needs_trace = True

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None, n_init: int = 5,
                 raw_samples: int = 256, local_samples: int = 768, screen_samples: int = 8,
                 mc_samples: int = 64, finalists: int = 32, components: int = 32,
                 batch: int = 1, warm_start: bool = True) -> None:
        super().__init__(dim, seed=seed, x0=x0, n_init=n_init, num_restarts=0,
                         raw_samples=raw_samples, local_samples=local_samples, batch=batch,
                         warm_start=warm_start)
        self.screen_samples, self.mc_samples = screen_samples, mc_samples
        self.finalists, self.components = finalists, components
        self.V: list[np.ndarray] = []  # the reduced traces told
        self.objective: TraceObjective | None = None
        self._theta: np.ndarray | None = None

    def compose_trace(self, objective: TraceObjective) -> None:
        self.objective = objective

    def tell(self, x: np.ndarray, y: float, grad: Any = None, trace: Any = None) -> None:
        if trace is None:
            raise ValueError("tbo is told the trace of every evaluation (the run loop does it)")
        super().tell(x, y)
        self.V.append(self._objective().reduce(trace))

    def _objective(self) -> TraceObjective:
        if self.objective is None:
            raise RuntimeError("tbo: compose_trace() was not called (the run loop does it)")
        return self.objective

    # the model ----------------------------------------------------------------------
    def _model(self, X: np.ndarray, V: np.ndarray) -> tuple[SharedGP, np.ndarray]:
        """The matrix-normal GP of the traces: one kernel over the parameters, fitted
        to every trace sample (each standardised), and the traces' own covariance
        across samples (its square root: k x D) for the errors."""
        start = self._theta if self.warm_start else None
        keep = V.std(axis=0) > 1e-9 * max(1.0, float(np.abs(V).max()))
        gp = fit_gp_shared(X, V[:, keep] if keep.any() else V[:, :1], start=start)
        self._theta = gp.theta
        R = V - V.mean(axis=0)
        _, S, Vt = np.linalg.svd(R, full_matrices=False)
        k = max(1, min(self.components, int((1e-9 * max(S[0], 1e-300) < S).sum())))
        root = (S[:k, None] * Vt[:k]) / np.sqrt(max(len(V) - 1, 1))
        return _TraceGP(gp, keep, V, root), root

    def _samples(self, model: _TraceGP, root: np.ndarray, Xc: np.ndarray,
                 base: np.ndarray) -> np.ndarray:
        """Robustness of sampled traces: N candidates x S base samples."""
        mean, var = model.predict(Xc)  # N x D, N
        noise = base[:, : root.shape[0]] @ root  # S x D
        traces = mean[:, None, :] + np.sqrt(var)[:, None, None] * noise[None, :, :]
        return self._objective()(traces)

    def _propose(self, q: int) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        n_seen = len(self.X)
        while len(out) < q and n_seen + len(out) < len(self.initial):
            out.append(self.initial[n_seen + len(out)].copy())
        if len(out) == q:
            return out
        if n_seen == 0:  # nothing to model yet: more of the design
            return out + list(self._sobol(q - len(out), n_seen))
        rng = np.random.default_rng([self.seed, n_seen])
        X, V = np.array(self.X), np.array(self.V)
        seen = self._objective()(V)  # the observed traces' values on the model's grid
        for x in out:  # initial points still pending: believed at the model's mean
            X, V, seen = self._believe_trace(X, V, seen, x)
        while len(out) < q:
            x = self._suggest(X, V, seen, rng)
            out.append(x)
            if len(out) < q:
                X, V, seen = self._believe_trace(X, V, seen, x)
        return out

    def _sobol(self, n: int, n_seen: int) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return qmc.Sobol(self.dim, scramble=True,
                             seed=np.random.default_rng([self.seed, n_seen])).random(n)

    def _suggest(self, X: np.ndarray, V: np.ndarray, seen: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
        gp, root = self._model(X, V)
        best = float(seen.max())
        cand = candidates(self.dim, rng=rng, X=X, Y=seen, n_raw=self.raw_samples,
                          n_local=self.local_samples)
        k = root.shape[0]
        seed = int(rng.integers(2**31))
        screen = normal_base_samples(self.screen_samples, k, seed)
        tau = 1e-3 * max(float(np.std(seen)), 1e-9)
        rough = log_mean_softplus(self._samples(gp, root, cand, screen), best, tau)
        rough = np.where(np.isfinite(rough), rough, -np.inf)
        top = np.argsort(-rough)[: self.finalists]
        fine = normal_base_samples(self.mc_samples, k, seed + 1)
        score = log_mean_softplus(self._samples(gp, root, cand[top], fine), best, tau)
        score = np.where(np.isfinite(score), score, -np.inf)
        return np.asarray(cand[top[int(np.argmax(score))]], dtype=float)

    def _believe_trace(self, X: np.ndarray, V: np.ndarray, seen: np.ndarray, x: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The observations with ``x`` added at the model's mean trace (kriging believer)."""
        gp, _ = self._model(X, V)
        mean, _ = gp.predict(x[None, :])
        v = mean[0]
        value = self._objective()(v[None, :])
        return np.vstack([X, x]), np.vstack([V, v]), np.concatenate([seen, value])
