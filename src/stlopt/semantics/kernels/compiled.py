"""Compiled sequential scans (numba): avg's sums of running maxima over sliding
windows, and the unbounded strict until of min/max semantics, both O(T).

Sums of running maxima (avg robustness's kernel):

For windows ``[k, k + N_k)`` with ``N_k = min(w, T - k)``, ``S(k)`` is the sum over
the window of the running maximum from its start, ``sum_j max(p_k .. p_j)``, for a
signal ``p >= 0``. The sum is not a monoid (appending a sample raises every later
term of the run), so the block scheme of `windows.py` does not apply; what does is
the next-larger-value structure of the signal, which needs a stack scan: a
sequential loop, compiled with numba. No array formulation of that scan is known to
us that stays O(T) (pointer jumping on the next-larger chain can take w rounds).

Blocks of ``w`` samples: a window starting at ``k`` in block ``i`` covers the rest
of block ``i`` and a prefix of block ``i + 1``, so ``S(k) = A(k) + B(k)``:
``A(k) = p_k (R(k) - k) + A(R(k))`` (``R`` the next strictly larger sample inside the
block, from the stack), and with ``c_k`` the block's suffix maximum from ``k`` and
``P`` the next block's prefix maxima, ``B(k) = c_k t + sum_{j >= t} P_j`` where ``t``
counts the prefix maxima ``<= c_k``, found by a merge (``c_k`` only grows as ``k``
moves left). Every sum adds non-negative terms of the window itself, except one
difference of the next block's prefix sums, whose terms are window terms too: the
rounding error stays relative to the window's own values, whatever lies outside.
"""

from __future__ import annotations

import numpy as np

__all__ = ["running_max_sums", "unbounded_until"]

_kernels: dict[str, object] = {}


def _compiled(fn):  # numba is imported (and the kernel compiled or loaded) on first use
    if fn.__name__ not in _kernels:
        from numba import njit

        _kernels[fn.__name__] = njit(cache=True, nogil=True)(fn)
    return _kernels[fn.__name__]


def running_max_sums(p: np.ndarray, w: int, n: int) -> np.ndarray:
    """``S(k)`` for ``k < min(n, T)`` of each row of ``p`` (``... x T``, finite,
    ``>= 0``); a row's result has ``min(n, T)`` entries."""
    rows = np.ascontiguousarray(p, dtype=np.float64).reshape(-1, p.shape[-1])
    m = min(n, p.shape[-1])
    out = np.empty((rows.shape[0], m))
    kernel = _compiled(_running_max_sums)
    for i in range(rows.shape[0]):
        kernel(rows[i], w, m, out[i])
    return out.reshape(*p.shape[:-1], m)


def unbounded_until(phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``U(i) = max over t >= 0 of min(psi[i + t], min phi[i .. i + t - 1])`` along the
    last axis (``t`` up to the end of ``psi``; ``phi`` at least as long), by the
    backward recursion ``U(i) = max(psi[i], min(phi[i], U(i + 1)))``. NaN-free input."""
    m = psi.shape[-1]
    P = np.ascontiguousarray(np.broadcast_to(phi[..., :m], psi.shape), dtype=np.float64)
    Q = np.ascontiguousarray(psi, dtype=np.float64)
    rows_p, rows_q = P.reshape(-1, m), Q.reshape(-1, m)
    out = np.empty(rows_q.shape)
    kernel = _compiled(_unbounded_until)
    for i in range(rows_q.shape[0]):
        kernel(rows_p[i], rows_q[i], out[i])
    return out.reshape(psi.shape)


def _unbounded_until(phi, psi, out):  # pragma: no cover - compiled by numba
    u = -np.inf
    for i in range(psi.shape[0] - 1, -1, -1):
        inner = phi[i] if phi[i] < u else u
        u = psi[i] if psi[i] > inner else inner
        out[i] = u
    return out


def _running_max_sums(p, w, n, out):  # pragma: no cover - compiled by numba
    T = p.shape[0]
    A = np.empty(w)
    c = np.empty(w)
    stack = np.empty(w, dtype=np.int64)
    P = np.empty(w)
    CP = np.empty(w + 1)
    for b in range(0, n, w):
        e = min(b + w, T)  # this block is [b, e)
        # A and the suffix maxima c, backwards with a stack of larger values
        top = 0
        for k in range(e - 1, b - 1, -1):
            v = p[k]
            while top > 0 and p[stack[top - 1]] <= v:
                top -= 1
            if top > 0:
                r = stack[top - 1]
                A[k - b] = v * (r - k) + A[r - b]
            else:
                A[k - b] = v * (e - k)
            stack[top] = k
            top += 1
            c[k - b] = v if k == e - 1 else max(v, c[k - b + 1])
        # the next block's prefix maxima and their prefix sums
        s = e
        m = min(s + w, T) - s
        CP[0] = 0.0
        run = 0.0
        for j in range(m):
            run = max(run, p[s + j]) if j > 0 else p[s]
            P[j] = run
            CP[j + 1] = CP[j] + run
        # B by a merge: t = number of prefix maxima <= c_k grows as k moves left
        t = 0
        for k in range(min(e, n) - 1, b - 1, -1):
            ck = c[k - b]
            while t < m and P[t] <= ck:
                t += 1
            L = min(k - b, m)  # next-block samples inside the window of k
            tt = min(t, L)
            out[k] = A[k - b] + ck * tt + (CP[L] - CP[tt])
    return out
