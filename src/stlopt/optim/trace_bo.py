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
- under a metric other than space (``feasible``, on by default), the improvement counts
  only on sampled traces that satisfy the specification (their space robustness > 0,
  softly): a constrained EI, whose first search, before any evaluation satisfies, is
  the space robustness's EI. A soft metric's maximiser need not satisfy (smooth
  robustness counts samples: under ``G !obstacle`` its best can graze the obstacle),
  and a run is judged by how often it satisfies, so the metric decides only among
  executions that satisfy. Under space robustness the two are one (its improvement
  over a satisfying best satisfies), so space runs are as without it. A sampled trace
  counts as satisfying only above the most the coarse grid has overestimated an
  evaluation's space robustness so far (``calibrate``, on): the grid reads fewer
  samples per window, and a specification that holds by a hair is satisfied on the
  grid by executions that are not.
- before the first success of a specification that holds by a choice (``A | B``
  reached through ``&``, ``|`` and ``F``; ``branches``, on): the whole and each choice
  searched as problems of their own, the greatest EI wins, so that a branch an obstacle
  blocks does not hold the run while the other is never tried.

Told the trace of each evaluation (the run loop does it: ``needs_trace``) and
composed with the run's `TraceObjective` (``compose_trace``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from scipy.stats import qmc

from ..stl import Formula
from ..stl.transforms import branches
from .acquisition import candidates, log_mean_softplus, log_sigmoid, normal_base_samples
from .bo import BayesOpt
from .gp import SharedGP, fit_gp_shared
from .trace_objective import TraceObjective

__all__ = ["TraceBO"]

_VARIANCE_KEPT = 1.0 - 1e-6  # the share of the traces' variance the components keep
# a candidate scorer: (candidates, base samples) -> log EI, and the probability each
# satisfies (None where the EI is not chance-constrained)
_Score = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray | None]]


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
                 prior_time: float = 1.0, feasible: bool = True, confidence: float = 0.8,
                 branches: bool = True, calibrate: bool = True, batch: int = 1,
                 warm_start: bool = True) -> None:
        super().__init__(dim, seed=seed, x0=x0, n_init=n_init, num_restarts=0,
                         raw_samples=raw_samples, local_samples=local_samples, batch=batch,
                         warm_start=warm_start)
        self.screen_samples, self.mc_samples = screen_samples, mc_samples
        self.finalists, self.components, self.blocks = finalists, components, blocks
        self.prior_share, self.prior_time, self.trend = prior_share, prior_time, trend
        self.feasible, self.confidence, self.branches = feasible, confidence, branches
        self.calibrate = calibrate
        self._branches: list[Formula] | None = None  # the specification and its choices
        self.V: list[np.ndarray] = []  # the reduced traces told
        self.ok: list[bool] = []  # whether each told trace satisfies (full resolution)
        self.full: list[float] = []  # constrained: each told trace's space robustness
        self.objective: TraceObjective | None = None
        self._theta: list[np.ndarray] | None = None

    def compose_trace(self, objective: TraceObjective) -> None:
        self.objective = objective

    def tell(self, x: np.ndarray, y: float, grad: Any = None, trace: Any = None) -> None:
        if trace is None:
            raise ValueError("tbo is told the trace of every evaluation (the run loop does it)")
        from ..semantics import satisfied

        super().tell(x, y)
        obj = self._objective()
        self.V.append(obj.reduce(trace))
        if self._constrained():  # one evaluation: space robustness's sign is satisfaction
            from ..semantics import robustness

            rho = float(robustness(obj.formula, trace, "space"))
            self.full.append(rho)
            # (at exactly 0 the comparison's strictness decides: the Boolean semantics)
            self.ok.append(rho > 0 if rho != 0 else bool(satisfied(obj.formula, trace)))
        else:
            self.ok.append(bool(satisfied(obj.formula, trace)))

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

    def _traces(self, model: _TraceGP, root: np.ndarray, Xc: np.ndarray,
                base: np.ndarray) -> np.ndarray:
        """Sampled reduced traces: N candidates x S base samples x D."""
        mean, var = model.predict(Xc)  # N x D, N
        noise = base[:, : root.shape[0]] @ root  # S x D
        return mean[:, None, :] + np.sqrt(var)[:, None, :] * noise[None, :, :]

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
        obj = self._objective()
        V = np.array(self.V)
        seen = _Seen(np.array(self.X), V, obj(V), obj.space(V) if self._constrained()
                     else None, np.array(self.ok))
        for x in out:  # initial points still pending: believed at the model's mean
            seen = self._believe_trace(seen, x)
        while len(out) < q:
            x = self._suggest(seen, rng)
            out.append(x)
            if len(out) < q:
                seen = self._believe_trace(seen, x)
        return out

    def _constrained(self) -> bool:
        return self.feasible and self._objective().metric != "space"

    def _sobol(self, n: int, n_seen: int) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return qmc.Sobol(self.dim, scramble=True,
                             seed=np.random.default_rng([self.seed, n_seen])).random(n)

    def _suggest(self, seen: _Seen, rng: np.random.Generator) -> np.ndarray:
        gp, root = self._model(seen.X, seen.V)
        obj = self._objective()
        if seen.rho is None:  # the metric's EI (space, or feasible=False)
            mode, ranked = "metric", seen.values
        elif seen.ok.any():  # the metric's EI among satisfying traces
            mode, ranked = "feasible", np.where(seen.ok, seen.values, -np.inf)
        else:  # no execution satisfies yet: find one by the space robustness's EI
            mode, ranked = "find", seen.rho
        if not seen.ok.any() and (mode == "find" or obj.metric == "space"):
            alternatives = self._alternatives()
            if len(alternatives) > 1:
                return self._suggest_branch(gp, root, seen, alternatives, rng)
        best = float(ranked.max())
        spread = seen.values if mode == "feasible" else ranked
        tau = 1e-3 * max(float(np.std(spread)), 1e-9)
        tau_rho = 1e-2 * max(float(np.std(seen.rho)), 1e-9) if seen.rho is not None else 1.0
        margin = self._margin(seen) if mode == "feasible" else 0.0

        def score(Xc: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
            """Each candidate's log EI, and (constrained) its probability to satisfy."""
            traces = self._traces(gp, root, Xc, base)
            p = None
            if mode == "find":
                out = log_mean_softplus(obj.space(traces), best, tau)
            elif mode == "feasible":  # the metric only where `_chance` reads its EI
                rho = obj.space(traces) - margin
                p = (rho > 0).mean(axis=1)
                sure = p >= self.confidence
                out = np.full(len(Xc), -np.inf)
                if sure.any():
                    out[sure] = log_mean_softplus(obj(traces[sure]), best, tau,
                                                  log_weight=log_sigmoid(rho[sure] / tau_rho))
            else:
                out = log_mean_softplus(obj(traces), best, tau)
            return np.where(np.isfinite(out), out, -np.inf), p

        return self._search(score, seen.X, ranked, root.shape[0], rng)[0]

    def _search(self, score: _Score, X: np.ndarray, ranked: np.ndarray, k: int,
                rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """The best candidate by ``score`` and its score: Sobol points and perturbations
        of the best rows of ``X`` by ``ranked``, screened with few trace samples, the
        ``finalists`` scored with many (under a chance constraint, `_chance` orders)."""
        cand = candidates(self.dim, rng=rng, X=X, Y=ranked, n_raw=self.raw_samples,
                          n_local=self.local_samples)
        seed = int(rng.integers(2**31))
        rough, p = score(cand, normal_base_samples(self.screen_samples, k, seed))
        top = (np.argsort(-rough) if p is None else self._chance(rough, p))[: self.finalists]
        fine, p = score(cand[top], normal_base_samples(self.mc_samples, k, seed + 1))
        i = int(np.argmax(fine)) if p is None else int(self._chance(fine, p)[0])
        return np.asarray(cand[top[i]], dtype=float), float(fine[i])

    def _alternatives(self) -> list[Formula]:
        """The specification and, where it holds by a choice among disjuncts, each
        choice (`stl.transforms.branches`); just the specification otherwise."""
        if self._branches is None:
            formula = self._objective().formula
            found = branches(formula) if self.branches else [formula]
            self._branches = [formula, *found] if len(found) > 1 else [formula]
        return self._branches

    def _suggest_branch(self, gp: _TraceGP, root: np.ndarray, seen: _Seen,
                        alternatives: list[Formula], rng: np.random.Generator
                        ) -> np.ndarray:
        """Before the first success of a specification with a choice (``A | B``): the
        space robustness's EI of the whole and of each choice as a problem of its own
        (its own best so far, candidates around its own best executions); the greatest
        EI wins. The whole's EI alone stays in the basin it found first: a branch that
        an obstacle blocks keeps improving by ever less while the other, never tried,
        has the room (either-or, where O blocks the way from A to C)."""
        obj = self._objective()
        picks = []
        for formula in alternatives:
            ranked = obj.value(seen.V, "space", {}, formula=formula)
            best = float(ranked.max())
            tau = 1e-3 * max(float(np.std(ranked)), 1e-9)

            def score(Xc: np.ndarray, base: np.ndarray, formula: Formula = formula,
                      best: float = best, tau: float = tau) -> tuple[np.ndarray, None]:
                rho = obj.value(self._traces(gp, root, Xc, base), "space", {}, formula=formula)
                out = log_mean_softplus(rho, best, tau)
                return np.where(np.isfinite(out), out, -np.inf), None

            picks.append(self._search(score, seen.X, ranked, root.shape[0], rng))
        return max(picks, key=lambda pick: pick[1])[0]

    def _margin(self, seen: _Seen) -> float:
        """How far the coarse grid's space robustness exceeded the full trace's on the
        evaluations so far (0 if never): a sampled trace counts as satisfying only
        above it. The grid's windows read fewer samples, so where a specification
        holds by a hair (patrol's path grazing its regions' edges) the grid says
        "satisfied" of executions that are not, and the chance constraint, trusting
        it, spends the run just outside the satisfying set."""
        if not self.calibrate or not self.full or seen.rho is None:
            return 0.0
        n = len(self.full)
        return max(0.0, float(np.max(seen.rho[:n] - np.asarray(self.full))))

    def _chance(self, log_ei: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The candidates' order under a chance constraint, best first: those that
        satisfy with probability >= ``confidence`` by EI, then the others by that
        probability. Constrained EI alone settles on the constraint's boundary when
        the metric and satisfaction pull apart (smooth robustness rises as a patrol
        path grazes its regions' edges), where half the evaluations fail."""
        sure = p >= self.confidence
        return np.lexsort((np.where(sure, log_ei, p), sure))[::-1]

    def _believe_trace(self, seen: _Seen, x: np.ndarray) -> _Seen:
        """The observations with ``x`` added at the model's mean trace (kriging believer)."""
        gp, _ = self._model(seen.X, seen.V)
        mean, _ = gp.predict(x[None, :])
        v = mean[0][None, :]
        obj = self._objective()
        rho = None if seen.rho is None else np.concatenate([seen.rho, obj.space(v)])
        ok = np.append(seen.ok, bool(obj.space(v)[0] > 0))
        return _Seen(np.vstack([seen.X, x]), np.vstack([seen.V, v]),
                     np.concatenate([seen.values, obj(v)]), rho, ok)


class _Seen(NamedTuple):
    """What the acquisition knows: parameters, reduced traces, their metric values and
    space robustness on the model's grid (``rho``: only where the EI is constrained),
    and whether each satisfies."""

    X: np.ndarray
    V: np.ndarray
    values: np.ndarray
    rho: np.ndarray | None
    ok: np.ndarray
