"""Compiled sequential scans (numba): avg's sums of running maxima over sliding
windows, the unbounded strict until of min/max semantics, and smooth's Boltzmann-mean
windows (`boltzmann_windows`, documented there), all O(T).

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

__all__ = ["boltzmann_windows", "running_max_sums", "unbounded_until"]

_kernels: dict[str, object] = {}


def _compiled(fn):  # numba is imported (and the kernel compiled or loaded) on first use
    if fn.__name__ not in _kernels:
        from numba import njit

        if not _kernels:  # the kernels' helpers first: kernels call them by global name
            for helper in (_bz_add, _bz_meet):
                globals()[helper.__name__] = njit(cache=True, nogil=True)(helper)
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


def boltzmann_windows(x: np.ndarray, k: float, w: int, n: int) -> np.ndarray:
    """The Boltzmann mean ``sum r exp(k r) / sum exp(k r)`` over each window ``x[i :
    i + w]`` (``i < n``, clipped at the end of ``x``) along the last axis: -inf for a
    window without a finite or +inf value (empty, or -inf only: no weight), +inf for
    one that holds +inf, NaN for one that holds NaN.

    Blocks of ``w`` samples: window ``i`` in block ``j`` is the suffix of block j from
    ``i`` and a prefix of block j+1. Each part is a state ``(M, S, D)``: its largest
    value, ``S = sum exp(k (r - M))`` and ``D = sum (r - M) exp(k (r - M))``, always
    referenced to the largest value of the samples it holds (the running suffix
    maximum, the running prefix maximum); the two parts meet at the larger of their
    maxima, the window's own. So every weight is relative to a value of the window
    (the largest has weight 1), each term of ``D`` lies in ``[-1/(k e), 0]``, nothing
    cancels, and ``M + D / S`` is within a few ulps of the exact mean whatever else
    the block holds; the result is clamped to the window's [min, max] (where the
    exact mean lies), which only ever moves it by rounding. O(T), three ``exp`` a
    sample."""
    T = x.shape[-1]
    rows = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, T)
    out = np.empty((rows.shape[0], n))
    if n:
        _compiled(_boltzmann_windows)(rows, float(k), int(w), out)
    return out.reshape(*x.shape[:-1], n)


def _bz_add(M, S, D, lo, fl, v, k):  # pragma: no cover - compiled by numba
    """The state (max, sum, weighted sum, min, flags) with sample ``v`` added."""
    if v != v:
        fl |= 1
    elif v == np.inf:
        fl |= 2
    elif v > -np.inf:
        if v <= M:
            d = v - M
            f = np.exp(k * d)
            if f > 0.0:
                S += f
                D += d * f
        else:  # a new maximum: the state moves to it
            d = M - v
            f = np.exp(k * d)
            if f > 0.0:
                D = f * (D + d * S)
                S = f * S + 1.0
            else:
                D = 0.0
                S = 1.0
            M = v
        if v < lo:
            lo = v
    return M, S, D, lo, fl


def _bz_meet(M, S, D, PM, PS, PD, k):  # pragma: no cover - compiled by numba
    """Two states met at the larger maximum (``PS > 0``)."""
    if S == 0.0:
        return PM, PS, PD
    if PM <= M:
        d = PM - M
        f = np.exp(k * d)
        if f > 0.0:
            S += f * PS
            D += f * (PD + d * PS)
        return M, S, D
    d = M - PM
    f = np.exp(k * d)
    if f > 0.0:
        return PM, PS + f * S, PD + f * (D + d * S)
    return PM, PS, PD


def _boltzmann_windows(rows, k, w, out):  # pragma: no cover - compiled by numba
    T = rows.shape[1]
    n = out.shape[1]
    m = min(w, T)  # a block's samples inside the trace
    sM = np.empty(m)  # suffix states of the current block, and their min and flags
    sS = np.empty(m)
    sD = np.empty(m)
    sL = np.empty(m)
    sF = np.empty(m, dtype=np.int64)  # bit 0: NaN inside, bit 1: +inf inside
    for r in range(rows.shape[0]):
        x = rows[r]
        for b in range(0, n, w):
            e = min(b + w, T)  # block [b, e); windows from b to min(b + w, n)
            M, S, D, lo, fl = -np.inf, 0.0, 0.0, np.inf, 0
            for p in range(e - 1, b - 1, -1):
                M, S, D, lo, fl = _bz_add(M, S, D, lo, fl, x[p], k)
                q = p - b
                sM[q], sS[q], sD[q], sL[q], sF[q] = M, S, D, lo, fl
            # the prefix of the next block [e, e + q), grown one sample per window
            PM, PS, PD, Plo, Pfl = -np.inf, 0.0, 0.0, np.inf, 0
            for q in range(min(w, n - b)):
                i = b + q
                if i >= T:
                    out[r, i] = -np.inf
                    continue
                if q > 0 and e + q - 1 < T:
                    PM, PS, PD, Plo, Pfl = _bz_add(PM, PS, PD, Plo, Pfl, x[e + q - 1], k)
                M, S, D, lo, fl = sM[q], sS[q], sD[q], sL[q], sF[q] | Pfl
                if fl & 1:
                    out[r, i] = np.nan
                    continue
                if fl & 2:
                    out[r, i] = np.inf
                    continue
                if PS > 0.0:
                    M, S, D = _bz_meet(M, S, D, PM, PS, PD, k)
                    if Plo < lo:
                        lo = Plo
                if S == 0.0:
                    out[r, i] = -np.inf
                    continue
                v = M + D / S
                out[r, i] = lo if v < lo else (M if v > M else v)
    return out
