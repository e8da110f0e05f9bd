"""Trace-level composite Bayesian optimisation: model the trace, compose the formula.

`cbo` models the values of a formula's top-level parts, which helps only where the
specification is a conjunction of windows; under ``G F``, until or reach-and-stay the
parts are as rough as the whole. What every specification shares is that its value is
a known function of the trace (Astudillo and Frazier's composite functions, 2019,
with the STL robustness as the outer function). So this optimiser models the trace:

- the channels the formula reads on a coarse grid of their own samples
  (`TraceObjective`: about 100 samples over the horizon, every window end point kept);
- per block of time (``blocks``), one GP shared by the block's samples (`gp.fit_gp_shared`,
  each sample standardised, MAP-fitted and warm-started), so that each stretch of the
  trace has the lengthscales of the parameters it depends on; the errors of a sampled
  trace are correlated across samples by the observed traces' own covariance (its
  leading ``components`` directions), scaled by each block's posterior variance: a
  matrix-normal model, cheap in the trace's length;
- the acquisition: expected improvement of the metric's robustness of sampled traces,
  by quasi-Monte Carlo in log space as `cbo`'s. Candidates (Sobol points and
  perturbations of the best observations) are screened with a few samples, and the best
  few (``finalists``) scored with many.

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
    """The posterior of whole traces: per time block, a shared GP's mean for the
    samples that vary (the constant ones as observed) and its variance, spread to the
    block's samples (standardised units)."""

    def __init__(self, parts: list[tuple[SharedGP, np.ndarray]], V: np.ndarray) -> None:
        self.parts, self.const = parts, V[0].copy()

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.broadcast_to(self.const, (len(X), self.const.size)).copy()
        var = np.zeros_like(out)
        for gp, cols in self.parts:
            mean, v = gp.predict(X)
            out[:, cols] = mean
            var[:, cols] = v[:, None]
        return out, var


class TraceBO(BayesOpt):
    name = "tbo"
    needs_trace = True

    def __init__(self, dim: int, *, seed: int, x0: np.ndarray | None = None, n_init: int = 5,
                 raw_samples: int = 256, local_samples: int = 768, screen_samples: int = 8,
                 mc_samples: int = 64, finalists: int = 32, components: int = 32,
                 blocks: int = 4, trend: bool = False, prior_share: float = 0.0,
                 prior_time: float = 1.0, batch: int = 1, warm_start: bool = True) -> None:
        super().__init__(dim, seed=seed, x0=x0, n_init=n_init, num_restarts=0,
                         raw_samples=raw_samples, local_samples=local_samples, batch=batch,
                         warm_start=warm_start)
        self.screen_samples, self.mc_samples = screen_samples, mc_samples
        self.finalists, self.components, self.blocks = finalists, components, blocks
        self.prior_share, self.prior_time, self.trend = prior_share, prior_time, trend
        self.V: list[np.ndarray] = []  # the reduced traces told
        self.objective: TraceObjective | None = None
        self._theta: list[np.ndarray] | None = None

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
    def _model(self, X: np.ndarray, V: np.ndarray) -> tuple[_TraceGP, np.ndarray]:
        """The matrix-normal GP of the traces: per block of time, one kernel over the
        parameters fitted to every varying sample of the block (each standardised), so
        that each stretch of the trace finds the parameters it depends on (a waypoint
        moves its own part of the path); the traces' own covariance across samples
        (its square root: k x D) correlates the errors."""
        starts = self._theta if self.warm_start else None
        scale = max(1.0, float(np.abs(V).max()))
        keep = V.std(axis=0) > 1e-9 * scale
        parts, thetas = [], []
        for b, cols in enumerate(self._blocks(V.shape[1])):
            cols = cols[keep[cols]]
            if cols.size == 0:
                continue
            start = starts[b] if starts is not None and b < len(starts) else None
            gp = fit_gp_shared(X, V[:, cols], start=start, trend=self.trend)
            parts.append((gp, cols))
            thetas.append(gp.theta)
        self._theta = thetas if len(thetas) == len(self._blocks(V.shape[1])) else None
        R = V - V.mean(axis=0)
        _, S, Vt = np.linalg.svd(R, full_matrices=False)
        k = max(1, min(self.components, int((1e-9 * max(S[0], 1e-300) < S).sum())))
        root = (S[:k, None] * Vt[:k]) / np.sqrt(max(len(V) - 1, 1))
        if self.prior_share > 0:
            root = np.vstack([np.sqrt(1 - self.prior_share) * root,
                              np.sqrt(self.prior_share) * self._prior_root(V)])
        return _TraceGP(parts, V), root

    def _prior_root(self, V: np.ndarray) -> np.ndarray:
        """A square root (D x D) of a prior covariance of trace errors: smooth in time
        within each channel (squared-exponential, ``prior_time`` seconds), scaled by
        each sample's spread over the observed traces. Blended into the traces' own
        covariance, it lets sampled traces move in directions no observed pair of
        traces differs in (the other branch of a disjunction, a region not yet seen)."""
        obj = self._objective()
        t = np.arange(obj.samples) * obj.dt
        K = np.exp(-0.5 * ((t[:, None] - t[None, :]) / self.prior_time) ** 2)
        L = np.linalg.cholesky(K + 1e-6 * np.eye(obj.samples))
        sigma = V.std(axis=0, ddof=1) if len(V) > 1 else np.zeros(V.shape[1])
        out = np.zeros((V.shape[1], V.shape[1]))
        for c in range(len(obj.names)):
            cols = slice(c * obj.samples, (c + 1) * obj.samples)
            out[cols, cols] = L.T * sigma[cols][None, :]
        return out

    def _blocks(self, size: int) -> list[np.ndarray]:
        """The columns of each time block: the reduced vector is channel-major, so a
        column's sample index is its position within its channel's samples."""
        samples = self._objective().samples
        which = (np.arange(size) % samples) * self.blocks // samples
        return [np.flatnonzero(which == b) for b in range(self.blocks)]

    def _samples(self, model: _TraceGP, root: np.ndarray, Xc: np.ndarray,
                 base: np.ndarray) -> np.ndarray:
        """Robustness of sampled traces: N candidates x S base samples."""
        mean, var = model.predict(Xc)  # N x D, N
        noise = base[:, : root.shape[0]] @ root  # S x D
        traces = mean[:, None, :] + np.sqrt(var)[:, None, :] * noise[None, :, :]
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
