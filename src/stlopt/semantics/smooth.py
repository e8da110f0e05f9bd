"""Smooth robustness (Gilpin, Kurtz & Lin 2020): Boltzmann mean for OR, LSE for AND.

``OR(r) = sum r_i exp(k_or r_i) / sum exp(k_or r_i)`` (a weighted mean, <= max),
``AND(r) = -(1/k_and) log sum exp(-k_and r_i)`` (<= min) (docs/semantics.md section 5.4). Both
under-approximate, so the value is sound only when negations sit on predicates: the
evaluator works on the negation normal form (``needs_nnf``).

Parameters are named by their role: ``k_or`` sharpens OR and eventually (the
Boltzmann mean), ``k_and`` AND and always (the log-sum-exp soft min). The old names,
the reverse of Gilpin et al.'s numbering, stay accepted as aliases by the registry
with the meaning they always had here: ``k1`` = ``k_or``, ``k2`` = ``k_and``.

Precision: every route evaluates the Boltzmann mean as ``ref + sum (r - ref) w /
sum w`` with ``w = exp(k (r - ref))`` and ``ref`` a largest value at hand (of the
arguments, the window, a block of the window), never from ``sum r exp(k r)``: each
term ``(r - ref) w`` lies in ``[-1/(k e), 0]``, so nothing cancels an offset-sized
quantity and the error stays a few ulps of the value whatever constant the values
sit at (``r`` near -1e30 gives -1e30, not -1). The routes:

- n-ary OR: directly, over the arguments' maximum (`_BoltzmannMax.reduce`);
- until / release: the monoid state ``(M, S, D)`` = (largest value, ``sum w``, ``sum
  (r - M) w``), rescaled on combination by ``exp(k (M_i - M))`` (`_combine`);
- a value at one time (few windows): each window directly over its maximum;
- NumPy signals whose blocks of ``w`` samples span at most 300/k: shifted running
  sums in blocks (`kernels.soft_windows`);
- elsewhere, and on torch: the block scheme in the log domain with each block's
  maximum as its reference (`_log_windows`), O(T).

Gradients (torch): infinities (the identities of clipped windows at the trace end)
never reach ``log``, ``exp`` or ``logcumsumexp`` in the backward pass: they are masked
before, and references are detached (the mean does not depend on them), so every
gradient is finite, and zero where a value does not depend on an input.
Claims (seed paper Table I): weakly smooth, sound, converges, scale-invariant; not
shadow-lifting.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .backend import chunked, is_torch, same_numpy
from .base import Aggregator, AggregatorSemantics
from .kernels.soft_windows import exp_weighted_windows
from .lse import soft_min
from .windows import (
    _DIRECT_MAX_N,
    LOG0,
    Monoid,
    State,
    pad_to,
    sliding_max,
    window_view,
)

__all__ = ["Smooth", "boltzmann"]


def _detach(x: Any) -> Any:
    return x.detach() if is_torch(x) else x


def _mean_over(xp: Any, X: Any, k: float, axis: int) -> Any:
    """The Boltzmann mean over ``axis`` of ``X``: ``M + sum (r - M) w / sum w`` with
    ``M`` the maximum; +inf if some value is +inf, -inf if every value is -inf (or
    none), and -inf values take no weight."""
    with np.errstate(invalid="ignore"):
        M = _detach(xp.max(X, axis=axis, keepdims=True))
        finite_m = xp.isfinite(M)
        ref = xp.where(finite_m, M, 0.0)
        valid = xp.isfinite(X) & finite_m
        y = xp.where(valid, X - ref, 0.0)  # <= 0
        w = xp.where(valid, xp.exp(k * y), 0.0)
        num = xp.sum(y * w, axis=axis)
        den = xp.sum(w, axis=axis)
        Mv = xp.squeeze(M, axis=axis)
        value = xp.squeeze(ref, axis=axis) + num / xp.where(den > 0, den, 1.0)
    return xp.where(xp.isfinite(Mv), value, Mv)


def _indicator(xp: Any, cond: Any, like: Any) -> Any:
    """``cond`` as 1.0 / 0.0 in ``like``'s dtype (torch's ``where`` of two Python
    scalars would give float32)."""
    return xp.where(cond, xp.ones_like(like), xp.zeros_like(like))


def _lift(xp: Any, r: Any, k: float) -> State:
    return r, _indicator(xp, r > -math.inf, r), xp.zeros_like(r)


def _combine(xp: Any, a: State, b: State, k: float) -> State:
    """``(M, S, D)`` states: largest value, ``sum exp(k (r - M))`` and ``sum (r - M)
    exp(k (r - M))`` (the empty set is ``(-inf, 0, 0)``)."""
    (m1, s1, d1), (m2, s2, d2) = a, b
    M = xp.maximum(m1, m2)

    def part(mi: Any, si: Any, di: Any) -> tuple[Any, Any]:
        # a finite gap to the new maximum; else the weight is 1 (this side holds the
        # maximum, +inf included) or 0 (-inf, or a finite side beside +inf)
        live = xp.isfinite(mi) & xp.isfinite(M) & (mi != M)
        gap = xp.where(live, mi - xp.where(live, M, 0.0), 0.0)
        f = xp.where(live, xp.exp(k * gap), _indicator(xp, mi == M, gap))
        return f * si, f * (di + gap * si)

    sa, da = part(m1, s1, d1)
    sb, db = part(m2, s2, d2)
    return M, sa + sb, da + db


def _finish(xp: Any, s: State) -> Any:
    M, S, D = s
    with np.errstate(invalid="ignore"):
        value = xp.where(xp.isfinite(M), M, 0.0) + D / xp.where(S > 0, S, 1.0)
    return xp.where(xp.isfinite(M), value, M)


def _cum_lse(xp: Any, X: Any, reverse: bool) -> Any:
    """Running log-sum-exp along the last axis (from the end with ``reverse``)."""
    if reverse:
        X = xp.flip(X, axis=-1)
    if is_torch(X):
        import torch

        out = torch.logcumsumexp(X, dim=-1)
    else:
        out = np.logaddexp.accumulate(X, axis=-1)
    return xp.flip(out, axis=-1) if reverse else out


def _lse_stack(xp: Any, parts: list[Any]) -> Any:
    """log sum exp of same-shaped arrays (terms at `LOG0` add nothing)."""
    top = _detach(parts[0])
    for p in parts[1:]:
        top = xp.maximum(top, _detach(p))
    total = sum(xp.exp(p - top) for p in parts)
    return top + xp.log(total)


def _log_windows(xp: Any, x: Any, k: float, w: int, n: int) -> Any:
    """The Boltzmann mean over each window of ``w`` samples (``n`` windows, clipped at
    the end of ``x``), O(T), differentiable: the block scheme of `windows.py` in the
    log domain, each block shifted by its own maximum ``c``. With ``y = r - c <= 0``
    and ``delta = 1/k``, running log-sum-exps inside each block of ``k y`` (the
    weights, sum S) and of ``k y + log(delta - y)`` (the weighted distances below ``c +
    delta``, sum D); a window that spans blocks j and j+1 rescales both to ``R =
    max(c_j, c_j+1)``, where every term of the distance is positive (no cancellation
    of offset-sized terms): ``mean = R + delta - exp(log D - log S)``. The ``delta``
    keeps every term's logarithm finite and smooth (at ``y = 0`` too, so a block's
    maximum, or a tie for it, gets its exact gradient with ``c`` and ``R`` held
    constant); it costs an absolute error of about ``eps / k``."""
    blocks = math.ceil((n + w - 1) / w)
    length = blocks * w
    raw = pad_to(xp, x, length, -math.inf)
    with np.errstate(invalid="ignore"):
        # window maxima decide the infinite cases: -inf = no weight at all, +inf
        # dominates, NaN propagates; the finite part ignores +inf values
        top = sliding_max(xp, _detach(raw), w, n)
        has_nan = bool(xp.any(xp.isnan(raw)))
        if has_nan:
            nan_in = sliding_max(xp, _indicator(xp, xp.isnan(raw), _detach(raw)), w, n) > 0
        valid = xp.isfinite(raw)
        X = xp.reshape(xp.where(valid, raw, -math.inf), (*raw.shape[:-1], blocks, w))
        V = xp.reshape(valid, X.shape)
        c_all = _detach(xp.max(X, axis=-1))  # ... x blocks; -inf for a block without values
        c = xp.where(xp.isfinite(c_all), c_all, 0.0)
        y = xp.where(V, X - c[..., None], 0.0)
        delta = 1.0 / k
        u = xp.where(V, k * y, LOG0)
        v = xp.where(V, k * y + xp.log(delta - y), LOG0)
        suf_u, suf_v = _cum_lse(xp, u, True), _cum_lse(xp, v, True)
        pre_u, pre_v = _cum_lse(xp, u, False), _cum_lse(xp, v, False)
        # windows that start a block: that block alone, reference c_j
        m0 = (c[..., None] + delta) - xp.exp(suf_v[..., :1] - suf_u[..., :1])
        if w > 1 and blocks > 1:
            cj, cn = c_all[..., :-1, None], c_all[..., 1:, None]
            R = xp.maximum(cj, cn)
            R = xp.where(xp.isfinite(R), R, 0.0)
            # a block without values adds nothing (its sums are LOG0): give it R, so that
            # it neither sets the reference nor brings an infinite rescaling
            cj = xp.where(xp.isfinite(cj), cj, R)
            cn = xp.where(xp.isfinite(cn), cn, R)
            ka, kb = k * (cj - R), k * (cn - R)  # <= 0
            la = xp.log(xp.where(cj < R, R - cj, 1.0))
            lb = xp.log(xp.where(cn < R, R - cn, 1.0))
            su, sv = suf_u[..., :-1, 1:], suf_v[..., :-1, 1:]
            pu, pv = pre_u[..., 1:, :-1], pre_v[..., 1:, :-1]
            log_s = _lse_stack(xp, [su + ka, pu + kb])
            log_d = _lse_stack(xp, [sv + ka, xp.where(cj < R, la + su + ka, LOG0),
                                    pv + kb, xp.where(cn < R, lb + pu + kb, LOG0)])
            m1 = (R + delta) - xp.exp(log_d - log_s)
            last = xp.full((*m1.shape[:-2], 1, w - 1), -math.inf, dtype=m1.dtype,
                           device=_device(m1))
            rest = xp.concat([m1, last], axis=-2)
            m = xp.concat([m0, rest], axis=-1)
        elif w > 1:  # one block: every window past the first starts beyond n
            fill = xp.full((*m0.shape[:-1], w - 1), -math.inf, dtype=m0.dtype,
                           device=_device(m0))
            m = xp.concat([m0, fill], axis=-1)
        else:
            m = m0
        m = xp.reshape(m, (*raw.shape[:-1], length))[..., :n]
        out = xp.where(xp.isfinite(top), m, top)
        if has_nan:
            out = xp.where(nan_in, math.nan, out)
    return out


def _device(x: Any) -> Any:
    import array_api_compat

    return array_api_compat.device(x)


@dataclass(frozen=True)
class _BoltzmannMax(Aggregator):
    k: float = 1.0

    def reduce(self, xp: Any, xs: Iterable[Any]) -> Any:
        xs = list(xs)
        if len(xs) == 1:
            return xs[0]
        if same_numpy(xs):  # in cache-sized column chunks
            return chunked(lambda *cols: _mean_over(np, np.stack(cols), self.k, 0), xs)
        return _mean_over(xp, xp.stack(list(xp.broadcast_arrays(*xs)), axis=0), self.k, 0)

    def window(self, xp: Any, x: Any, w: int, n: int) -> Any:
        if w <= 1:
            return pad_to(xp, x, n, -math.inf)
        if n <= _DIRECT_MAX_N:
            return _mean_over(xp, window_view(xp, x, w, n, -math.inf), self.k, -1)
        if isinstance(x, np.ndarray):
            fast = exp_weighted_windows(x, self.k, w, n, mean=True)
            if fast is not None:
                return fast
        return _log_windows(xp, x, self.k, w, n)


def boltzmann(k: float) -> Aggregator:
    monoid = Monoid((-math.inf, 0.0, 0.0), combine_fn=lambda xp, a, b: _combine(xp, a, b, k))
    return _BoltzmannMax(monoid, lambda xp, r: _lift(xp, r, k), _finish, k=k)


class Smooth(AggregatorSemantics):
    name = "smooth"
    needs_nnf = True

    def __init__(self, k_or: float = 10.0, k_and: float = 10.0) -> None:
        self.k_or, self.k_and = k_or, k_and
        self.conj = soft_min(k_and)
        self.disj = boltzmann(k_or)

    def __repr__(self) -> str:
        return f"Smooth(k_or={self.k_or}, k_and={self.k_and})"
