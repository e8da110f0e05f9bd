"""Sliding-window kernels over the last (time) axis, for any associative operator.

A window operator of a metric is a monoid: states (tuples of arrays) with an
associative ``combine`` and an identity state. The windowed value at sample ``i`` is
the combination of the states at ``i .. i + w - 1``; positions past the end of the
data hold the identity state, which is exactly how the robustness *signal* clips
windows at the trace end (docs/semantics.md section 1.5): an empty window finishes to the
operator's identity, and a clipped window counts only the samples it has (AGM's mean
divides by that count, not by ``w``).

The van Herk / Gil-Werman scheme gives O(T) whatever ``w`` is: cut the padded
signal into blocks of ``w``, take running combinations forward (prefix) and backward
(suffix) inside each block, and every window is one block's suffix combined with the
next block's prefix. How the running combinations are taken depends on the case:

- one-array monoids with a NumPy ufunc (max, min, logaddexp, add) and enough blocks:
  across blocks, one ufunc call per position in the block (3w calls over T/w
  elements each), about twice as fast as ``ufunc.accumulate`` along short rows;
- the same with a native cumulative op (torch ``cummax``, ``logcumsumexp``,
  ``cumsum``; NumPy ``ufunc.accumulate``): along the block;
- exponentially weighted windows (LSE's log-sum-exp) on NumPy where every block spans
  at most 300/k: weights shifted by the block's largest value, plain cumulative sums
  (`kernels.soft_windows`).
Monoids whose state is not component-wise (smooth's (M, S, D) states, each referenced
to the largest of the samples it combines) bring their own window (smooth: a numba
scan on NumPy, `kernels.compiled.boltzmann_windows`; runs of 2^j samples on torch);
every path here is O(T). On torch, log-sum-exp kernels see finite values only
(`logsumexp_windows`, `LOG0`), so gradients stay finite at the infinities that
clipped windows hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias

import array_api_compat
import numpy as np

from .backend import is_torch

if TYPE_CHECKING:
    from .backend import Array, Namespace

__all__ = ["Op", "MAX", "MIN", "LOGADDEXP", "ADD", "Monoid", "sliding", "sliding_max",
           "sliding_min", "pad_to", "window_view", "logsumexp", "logsumexp_windows",
           "LOG0"]

# A finite stand-in for log(0) = -inf inside torch's log-sum-exp kernels: exp of it
# underflows to 0 next to any real term, and unlike -inf (whose backward pass is
# exp(-inf - -inf) = NaN, even under a zero upstream gradient) it keeps gradients
# finite. Results are mapped back to +-inf by `where`, which cuts their gradient.
LOG0 = -1e300

# Across-blocks costs ~3w ufunc calls of T/w elements: worth it only when both the
# call count is bounded and each call has enough elements to amortise its overhead.
_ACROSS_BLOCKS_MAX_W = 1024
_ACROSS_BLOCKS_MIN_B = 64

State: TypeAlias = "tuple[Array, ...]"


def _np_logaddexp(a: Array, b: Array, out: np.ndarray | None = None) -> np.ndarray:
    """``log(exp(a) + exp(b))`` as max + log1p(exp(-|a - b|)): the same value as
    ``np.logaddexp`` (within an ulp) at about a third of its cost, whose scalar loop
    dominated LSE and smooth at T = 1e6. Writes ``out`` last, so it may alias ``a``."""
    m = np.maximum(a, b)
    with np.errstate(invalid="ignore"):
        d = np.subtract(a, b)
        np.abs(d, out=d)
        np.negative(d, out=d)
        np.exp(d, out=d)
        np.log1p(d, out=d)
    res = np.add(m, d, out=out)
    inf = np.isinf(m)  # inf - inf above is nan: an infinite max is the answer
    if inf.any():
        res[inf] = m[inf]
    return res


@dataclass(frozen=True)
class Op:
    """A one-array associative operator with identity and its native kernels, carried
    as functions (no dispatch on the name, which only labels it).

    ``ufunc`` is NumPy's (its ``accumulate`` scans along a block); ``apply`` is the
    elementwise combine used everywhere else on NumPy (defaults to the ufunc);
    ``torch_combine`` and ``torch_cum`` are torch's elementwise combine and scan;
    ``reduce_last`` reduces a non-empty last axis on either backend."""

    name: str
    identity: float
    ufunc: np.ufunc
    torch_cum: Callable[[Array], Array]
    torch_combine: Callable[[Array, Array], Array]
    reduce_last: Callable[[Namespace, Array], Array]
    apply: Callable[..., Array] | None = None
    idempotent: bool = False  # a op a = a (min, max): overlapping halves are harmless

    def np_apply(self, a: Array, b: Array, out: Array | None = None) -> Array:
        return (self.apply or self.ufunc)(a, b, out=out)

    def combine(self, xp: Namespace, a: Array, b: Array) -> Array:
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return self.np_apply(a, b)
        return self.torch_combine(a, b)

    def reduce(self, xp: Namespace, x: Array) -> Array:
        """The operator over the last axis (the identity for an empty axis)."""
        if x.shape[-1] == 0:
            return xp.full(x.shape[:-1], self.identity, dtype=x.dtype)
        return self.reduce_last(xp, x)


def logsumexp(xp: Namespace, x: Array) -> Array:
    """``log(sum(exp(x)))`` over the last axis, stable, exact for infinite entries
    (on torch with finite gradients: see `LOG0`)."""
    if is_torch(x):
        import torch

        if x.shape[-1] == 0:
            return torch.full(x.shape[:-1], -math.inf, dtype=x.dtype, device=x.device)
        top = torch.amax(x.detach(), dim=-1)
        safe = torch.where(torch.isfinite(x), x, LOG0)
        return torch.where(torch.isfinite(top), torch.logsumexp(safe, dim=-1), top)
    if x.shape[-1] == 0:
        return np.full(x.shape[:-1], -math.inf)
    m = np.max(x, axis=-1, keepdims=True)
    shift = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(x - shift), axis=-1)) + shift[..., 0]


def _torch(name: str) -> Callable[..., Array]:
    def call(*args: Array) -> Array:
        import torch

        return getattr(torch, name)(*args)

    return call


def _torch_cum(name: str) -> Callable[[Array], Array]:
    def call(x: Array) -> Array:
        import torch

        out = getattr(torch, name)(x, dim=-1)
        return out.values if name in ("cummax", "cummin") else out

    return call


def _torch_logaddexp(a: Array, b: Array) -> Array:
    """``logaddexp`` whose backward pass stays finite at infinite arguments (torch's
    gives NaN at two -inf): there the value is the larger argument, and so is the
    gradient's path."""
    import torch

    fin = torch.isfinite(a) & torch.isfinite(b)
    if bool(fin.all()):  # the common case (no clipped window): one kernel
        return torch.logaddexp(a, b)
    both = torch.logaddexp(torch.where(fin, a, 0.0), torch.where(fin, b, 0.0))
    return torch.where(fin, both, torch.maximum(a, b))


MAX = Op("max", -math.inf, np.maximum, _torch_cum("cummax"), _torch("maximum"),
         lambda xp, x: xp.max(x, axis=-1), idempotent=True)
MIN = Op("min", math.inf, np.minimum, _torch_cum("cummin"), _torch("minimum"),
         lambda xp, x: xp.min(x, axis=-1), idempotent=True)
LOGADDEXP = Op("logaddexp", -math.inf, np.logaddexp, _torch_cum("logcumsumexp"),
               _torch_logaddexp, logsumexp, _np_logaddexp)
ADD = Op("add", 0.0, np.add, _torch_cum("cumsum"), _torch("add"),
         lambda xp, x: xp.sum(x, axis=-1))


@dataclass(frozen=True)
class Monoid:
    """States are tuples of arrays. ``ops`` set: the combine is component-wise with
    those operators (fast kernels); else ``combine`` is a function of two states."""

    identity: tuple[float, ...]
    ops: tuple[Op, ...] | None = None
    combine_fn: Callable[[Namespace, State, State], State] | None = None

    def combine(self, xp: Namespace, a: State, b: State) -> State:
        if self.ops is not None:
            return tuple(op.combine(xp, u, v) for op, u, v in zip(self.ops, a, b, strict=True))
        assert self.combine_fn is not None
        return self.combine_fn(xp, a, b)


def pad_to(xp: Namespace, x: Array, length: int, fill: float) -> Array:
    """``x`` cut or padded with ``fill`` along the last axis to exactly ``length``."""
    m = x.shape[-1]
    if m >= length:
        return x[..., :length]
    device = array_api_compat.device(x)
    pad = xp.full((*x.shape[:-1], length - m), fill, dtype=x.dtype, device=device)
    return xp.concat([x, pad], axis=-1)


def window_view(xp: Namespace, x: Array, w: int, n: int, fill: float) -> Array:
    """``... x n x w`` windows of ``x`` (a view where the backend allows), padded with
    ``fill`` past the end: row i is ``x[i : i + w]``."""
    padded = pad_to(xp, x, n + w - 1, fill)
    if n == 0:
        return xp.reshape(padded[..., :0], (*padded.shape[:-1], 0, w))
    if is_torch(padded):
        return padded.unfold(-1, w, 1)[..., :n, :]
    return np.lib.stride_tricks.sliding_window_view(padded, w, axis=-1)[..., :n, :]


# Few windows (a value at one time, the optimiser's case): reduce each window
# directly, O(n w), instead of scanning blocks that mostly lie outside the windows.
_DIRECT_MAX_N = 16


def _blocks(n: int, w: int) -> tuple[int, int]:
    blocks = math.ceil((n + w - 1) / w)
    return blocks, blocks * w


# ------------------------------------------------------------ one-array kernels
def _numpy_across_blocks(x: np.ndarray, w: int, n: int, op: Op) -> np.ndarray:
    uf = op.np_apply
    batch = x.shape[:-1]
    b, length = _blocks(n, w)
    m = min(x.shape[-1], length)
    # The result buffer first holds the padded input (one fresh T-sized array fewer:
    # at T = 1e6 zeroing new pages costs as much as the arithmetic). Column p of the
    # input is read before the output overwrites it.
    out = np.empty((*batch, length), dtype=x.dtype)
    out[..., :m] = x[..., :m]
    out[..., m:] = op.identity
    X = out.reshape(*batch, b, w)  # X[..., j, p] = x[j * w + p], then the result
    suffix = np.empty((*batch, w, b), dtype=x.dtype)  # suffix[..., p, j]
    suffix[..., w - 1, :] = X[..., :, w - 1]
    for p in range(w - 2, -1, -1):
        uf(suffix[..., p + 1, :], X[..., :, p], out=suffix[..., p, :])
    # window j*w+p (p >= 1): suffix of block j from p, prefix of block j+1 up to p-1.
    # The prefix is carried as one running row; the last block's p >= 1 windows start
    # at or past n and are never read.
    run = X[..., 1:, 0].copy()
    nxt = np.empty_like(run)
    X[..., :, 0] = suffix[..., 0, :]  # a window that starts a block is that block
    for p in range(1, w):
        uf(run, X[..., 1:, p], out=nxt)
        uf(suffix[..., p, : b - 1], run, out=X[..., : b - 1, p])
        run, nxt = nxt, run
    return out.reshape(*batch, length)[..., :n]


def _along_blocks(xp: Namespace, x: Array, w: int, n: int, op: Op) -> Array:
    b, length = _blocks(n, w)
    padded = pad_to(xp, x, length, op.identity)
    shaped = (*padded.shape[:-1], b, w)
    if is_torch(x):
        cum = op.torch_cum
    else:
        def cum(v: Array) -> Array:
            return op.ufunc.accumulate(v, axis=-1)
    prefix = xp.reshape(cum(xp.reshape(padded, shaped)), padded.shape)
    # suffix combinations: running combinations of the reversed signal, reversed back
    rev = xp.flip(padded, axis=-1)
    suffix = xp.flip(xp.reshape(cum(xp.reshape(rev, shaped)), padded.shape), axis=-1)
    both = op.combine(xp, suffix[..., :n], prefix[..., w - 1 : w - 1 + n])
    if op.idempotent:  # the overlap at block starts is harmless
        return both
    return xp.where(_block_starts(xp, n, w, x), suffix[..., :n], both)


def _block_starts(xp: Namespace, n: int, w: int, like: Array) -> Array:
    """Windows that start a block are that block: its suffix alone (the prefix at
    ``i + w - 1`` would be the same block again, counted twice by a sum)."""
    return (xp.arange(n, device=array_api_compat.device(like)) % w) == 0


def sliding_op(xp: Namespace, x: Array, w: int, n: int, op: Op) -> Array:
    """``op`` over each window of ``w`` samples, ``n`` windows, identity past the end."""
    if w <= 1:
        return pad_to(xp, x, n, op.identity)
    if n <= _DIRECT_MAX_N:
        return op.reduce(xp, window_view(xp, x, w, n, op.identity))
    if isinstance(x, np.ndarray) and w <= _ACROSS_BLOCKS_MAX_W and n >= _ACROSS_BLOCKS_MIN_B * w:
        return _numpy_across_blocks(x, w, n, op)
    return _along_blocks(xp, x, w, n, op)


def logsumexp_windows(xp: Namespace, t: Array, w: int, n: int) -> Array:
    """``log sum exp`` of ``t`` over each window of ``w`` samples (``n`` windows,
    clipped at the end of ``t``): -inf for a window without a finite or +inf value,
    +inf for one that holds +inf. On torch the kernels see finite values only (±inf
    replaced by `LOG0`, the result mapped back by the window maximum), so gradients
    are finite everywhere; on NumPy, `sliding_op` (exact for infinite values)."""
    if not is_torch(t):
        return sliding_op(xp, t, w, n, LOGADDEXP)
    import torch

    if t.shape[-1] >= n + w - 1 and bool(torch.isfinite(t).all()):
        return sliding_op(xp, t, w, n, LOGADDEXP)  # no window clipped, no infinity
    top = sliding_max(xp, t.detach(), w, n)  # +-inf and NaN decide the value there
    _, length = _blocks(n, max(w, 1))
    safe = pad_to(xp, torch.where(torch.isfinite(t), t, LOG0), max(length, n + w - 1), LOG0)
    L = sliding_op(xp, safe, w, n, LOGADDEXP)
    return torch.where(torch.isfinite(top), L, top)


def sliding_max(xp: Namespace, x: Array, w: int, n: int) -> Array:
    """Max over each window of ``w`` samples, ``n`` windows, -inf past the end."""
    return sliding_op(xp, x, w, n, MAX)


def sliding_min(xp: Namespace, x: Array, w: int, n: int) -> Array:
    """Min over each window of ``w`` samples, ``n`` windows, +inf past the end."""
    return sliding_op(xp, x, w, n, MIN)


def sliding(xp: Namespace, states: State, w: int, n: int, mon: Monoid) -> State:
    """The monoid over each window of ``w`` states, ``n`` windows, identity past the end:
    component-wise, so only for monoids with ``ops`` (a monoid with a combined
    ``combine_fn``, smooth's (M, S, D) states, brings its own window)."""
    if mon.ops is None:
        raise TypeError("sliding() needs a monoid with per-component ops")
    return tuple(sliding_op(xp, s, w, n, op) for s, op in zip(states, mon.ops, strict=True))
