"""The vector monitor's kernel (numba): one formula's program over N episodes in lock step.

`vector_streaming.VectorProgram` lays every node's values out as rows of global steps
(the steps of the whole vector, not of one episode) by episodes, so each node's work at a
step is one tight loop over the N episodes: no per-episode call, no data-dependent wedge
walk. Episode e's sample k is global step ``start[e] + k``; a node of delay d emits, at
global step g, the values at global index ``g - d`` of every episode (those before an
episode's start are garbage that no valid value reads, or masked to the identity where
a past operator would read them).

Windows (eventually, always, once, historically, both sides of since and trigger) are
van Herk / Gil-Werman blocks of the window's length on the global index: the running
extreme of the current block (``P``) and the suffix extremes of the previous one
(``S``, computed when a block completes, O(w) once per w steps), so a window's extreme
is ``P`` or ``max(P, S[q + 1])``: O(1) per step and episode, 3 comparisons. A block's
boundaries are the same for every episode, so the completion is one (w x N) loop. A
reset sets an episode's ``P`` and ``S`` to the identity (everything before its start is
out of every window). Until and release scan their window, O(b). Min and max select
one of their operands, so every value is one of the offline signal's floats.
"""

# numba compiles these loops: plain comparisons, no tuple membership
# ruff: noqa: SIM109
from __future__ import annotations

from numba import njit

from .monitor_program import (
    ALWAYS,
    AND,
    BOFF,
    C0,
    C1,
    CAP,
    EVENTUALLY,
    HISTORICALLY,
    INF,
    KOFF,
    NK,
    NOT,
    ONCE,
    OP,
    PRED,
    PREV,
    RELEASE,
    SINCE,
    SPREV,
    TRIGGER,
    UNTIL,
    W1,
    W2,
    A,
    B,
    D,
    _pick,
    predicates,
)


@njit(cache=True, nogil=True)
def _slide(vals, nodes, P, S, prow, soff, w, c, i, lower, start, out):  # pragma: no cover
    """Child ``c``'s values at global index ``i`` enter a window of ``w`` samples
    (block state ``P[prow]``, previous block's suffixes ``S[soff : soff + w]``);
    ``out[e]`` the extreme of indices ``i - w + 1 .. i`` of each episode, the indices
    before its start counting as the identity."""
    ident = INF if lower else -INF
    q = i % w
    base, mask = nodes[c, BOFF], nodes[c, CAP] - 1
    r = base + (i & mask)
    for e in range(out.shape[0]):
        x = vals[r, e] if i >= start[e] else ident
        p = x if q == 0 else _pick(P[prow, e], x, lower)
        P[prow, e] = p
        out[e] = _pick(p, S[soff + q + 1, e], lower) if q < w - 1 else p
    if q == w - 1:  # the block is complete: its suffix extremes, for the next block
        bs = i - q
        for j in range(w - 1, -1, -1):
            gi = bs + j
            r = base + (gi & mask)
            for e in range(out.shape[0]):
                x = vals[r, e] if gi >= start[e] else ident
                S[soff + j, e] = x if j == w - 1 else _pick(S[soff + j + 1, e], x, lower)


@njit(cache=True, nogil=True)
def _write(vals, nodes, n, gk, row):  # pragma: no cover
    r = nodes[n, BOFF] + (gk & (nodes[n, CAP] - 1))
    for e in range(row.shape[0]):
        vals[r, e] = row[e]


@njit(cache=True, nogil=True)
def _local(vals, nodes, kids, pv, j, n, gk, start, row):  # pragma: no cover
    """Predicates, negation, and / or, prev: no window."""
    op, c0 = nodes[n, OP], nodes[n, C0]
    N = row.shape[0]
    if op == PRED:
        for e in range(N):
            row[e] = pv[n, j * N + e]
        return
    if op == NOT:
        r = nodes[c0, BOFF] + (gk & (nodes[c0, CAP] - 1))
        for e in range(N):
            row[e] = -vals[r, e]
        return
    if op == PREV or op == SPREV:
        r = nodes[c0, BOFF] + ((gk - 1) & (nodes[c0, CAP] - 1))
        first = INF if op == PREV else -INF
        for e in range(N):
            row[e] = vals[r, e] if gk - 1 >= start[e] else first
        return
    ko, nk = nodes[n, KOFF], nodes[n, NK]
    c = kids[ko]
    r = nodes[c, BOFF] + (gk & (nodes[c, CAP] - 1))
    for e in range(N):
        row[e] = vals[r, e]
    for q in range(1, nk):
        c = kids[ko + q]
        r = nodes[c, BOFF] + (gk & (nodes[c, CAP] - 1))
        for e in range(N):
            row[e] = _pick(row[e], vals[r, e], op == AND)


@njit(cache=True, nogil=True)
def _since(vals, nodes, P, S, sstate, n, gk, start, row, tmp):  # pragma: no cover
    """Since / trigger: ``min(H[0,a) phi, O[a,b] psi, S(k - a))``, the unbounded since
    ``S(m) = max(psi(m), min(phi(m), S(m - 1)))`` per episode (`monitor_program`)."""
    c0, c1, a, b = nodes[n, C0], nodes[n, C1], nodes[n, A], nodes[n, B]
    since = nodes[n, OP] == SINCE
    big = INF if since else -INF
    nn = nodes.shape[0]
    N = row.shape[0]
    for e in range(N):
        row[e] = big
    if a > 0 and gk >= 0:  # H[0, a) phi: phi on (k - a, k]
        _slide(vals, nodes, P, S, n, nodes[n, W1], a, c0, gk, since, start, tmp)
        for e in range(N):
            row[e] = tmp[e]
    m = gk - a
    if m < 0:
        for e in range(N):
            row[e] = _pick(row[e], -big, since)
        return
    _slide(vals, nodes, P, S, nn + n, nodes[n, W2], b - a + 1, c1, m, not since, start, tmp)
    r0 = nodes[c0, BOFF] + (m & (nodes[c0, CAP] - 1))
    r1 = nodes[c1, BOFF] + (m & (nodes[c1, CAP] - 1))
    for e in range(N):
        sv = -big
        if m >= start[e]:
            prev = sstate[n, e] if m > start[e] else -big
            sv = _pick(_pick(prev, vals[r0, e], since), vals[r1, e], not since)
            sstate[n, e] = sv
        row[e] = _pick(_pick(row[e], tmp[e], since), sv, since)


@njit(cache=True, nogil=True)
def _until(vals, nodes, n, gk, row, run):  # pragma: no cover
    """Until / release: each value scans its window, O(b)."""
    c0, c1, a, b = nodes[n, C0], nodes[n, C1], nodes[n, A], nodes[n, B]
    until = nodes[n, OP] == UNTIL
    N = row.shape[0]
    for e in range(N):
        row[e] = -INF if until else INF
        run[e] = INF if until else -INF
    for jj in range(b + 1):
        if jj >= a:
            r = nodes[c1, BOFF] + ((gk + jj) & (nodes[c1, CAP] - 1))
            for e in range(N):
                row[e] = _pick(row[e], _pick(run[e], vals[r, e], until), not until)
        if jj < b:
            r = nodes[c0, BOFF] + ((gk + jj) & (nodes[c0, CAP] - 1))
            for e in range(N):
                run[e] = _pick(run[e], vals[r, e], until)


@njit(cache=True, nogil=True)
def step_lockstep(nodes, kids, eops, eargs, econst, stack, X, pv, g0, start, vals, P, S,
                  sstate, out, got, row, tmp):  # pragma: no cover
    """``m`` global steps from ``g0`` (``X``: channels x (m N), column ``j N + e``
    episode e's sample at step ``g0 + j``): the predicates of every column first (an
    error returned before any change), then each step's program over all episodes.
    Episode e's new root values go to ``out[e, got[e]:]``. Returns (-1, -1, 0) or
    (node, column, division)."""
    node, col, division = predicates(nodes, eops, eargs, econst, X, pv, stack)
    if node >= 0:
        return node, col, division
    N = start.shape[0]
    nn = nodes.shape[0]
    for j in range(X.shape[1] // N):
        g = g0 + j
        for n in range(nn):
            op = nodes[n, OP]
            gk = g - nodes[n, D]
            if op == EVENTUALLY or op == ALWAYS or op == ONCE or op == HISTORICALLY:
                lower = op == ALWAYS or op == HISTORICALLY
                future = op == EVENTUALLY or op == ALWAYS
                a, b = nodes[n, A], nodes[n, B]
                i = gk + b if future else gk - a  # the newest index the window reads
                if i < 0:
                    for e in range(N):
                        row[e] = INF if lower else -INF
                else:
                    _slide(vals, nodes, P, S, n, nodes[n, W1], b - a + 1, nodes[n, C0], i,
                           lower, start, row)
            elif op == SINCE or op == TRIGGER:
                _since(vals, nodes, P, S, sstate, n, gk, start, row, tmp)
            elif op == UNTIL or op == RELEASE:
                _until(vals, nodes, n, gk, row, tmp)
            else:
                _local(vals, nodes, kids, pv, j, n, gk, start, row)
            _write(vals, nodes, n, gk, row)
        gk = g - nodes[nn - 1, D]
        r = nodes[nn - 1, BOFF] + (gk & (nodes[nn - 1, CAP] - 1))
        for e in range(N):
            if gk >= start[e]:
                out[e, got[e]] = vals[r, e]
                got[e] += 1
    return -1, -1, 0
