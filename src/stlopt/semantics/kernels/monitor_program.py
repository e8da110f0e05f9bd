"""The compiled kernel of the streaming monitor (numba): one flat program per formula.

`streaming.Program` compiles a formula into a table of nodes (children before
parents) and this kernel runs it over a chunk of samples in one call, so the cost per
sample is a few array reads per node, not a Python call per node. Imported only when a
monitor is built (numba compiles it once and caches it on disk).

Every node emits its value at sample ``k`` at input sample ``k + d`` (``d`` its delay,
the horizon of its sub-formula in samples; past operators add none), into a ring
buffer of the values its parent still reads. Windows are monotonic wedges (Lemire's
ascending minima) in ring buffers: O(1) amortised per sample. Since and trigger use
the identity of `MinMaxSemantics.until` mirrored,
``phi S[a,b] psi (k) = min(H[0,a) phi (k), O[a,b] psi (k), S(k - a))`` with the
unbounded since ``S(m) = max(psi(m), min(phi(m), S(m - 1)))``: O(1) per sample too.
Until and release scan their window at each output: O(b) per sample. Min and max
select one of their operands, so every value is one of the offline signal's floats.

Two passes per chunk: the predicates of every sample first (stateless; an error is
returned before any state changes), then the temporal program. So a chunk that is
refused leaves the monitor as it was.
"""

# numba compiles these loops: plain comparisons, no tuple membership
# ruff: noqa: SIM102, SIM109
from __future__ import annotations

import numpy as np
from numba import njit

# node table columns
OP, D, C0, C1, A, B, BOFF, CAP, W1, W1CAP, W2, W2CAP, KOFF, NK, EXPR0, EXPR1 = range(16)
NCOL = 16
# node opcodes
(PRED, NOT, AND, OR, EVENTUALLY, ALWAYS, ONCE, HISTORICALLY, PREV, SPREV, SINCE, TRIGGER,
 UNTIL, RELEASE) = range(14)
# expression opcodes (a stack machine; the evaluator's order of operations)
E_VAR, E_CONST, E_ADD, E_SUB, E_MUL, E_DIV, E_NEG, E_ABS = range(8)
# wedge state columns: head and tail counters of wedge 1 and wedge 2
INF = np.inf


@njit(cache=True, nogil=True)
def _push(widx, wval, off, cap, ws, n, slot, i, v, keep_max):  # pragma: no cover
    head = ws[n, slot]
    tail = ws[n, slot + 1]
    while tail > head:  # an equal newer value replaces the older: it lasts longer
        p = off + (tail - 1) % cap
        if keep_max:
            if wval[p] > v:
                break
        elif wval[p] < v:
            break
        tail -= 1
    p = off + tail % cap
    widx[p] = i
    wval[p] = v
    ws[n, slot + 1] = tail + 1


@njit(cache=True, nogil=True)
def _front(widx, wval, off, cap, ws, n, slot, lo, empty):  # pragma: no cover
    head = ws[n, slot]
    tail = ws[n, slot + 1]
    while tail > head and widx[off + head % cap] < lo:
        head += 1
    ws[n, slot] = head
    if tail > head:
        return wval[off + head % cap]
    return empty


@njit(cache=True, nogil=True)
def predicates(nodes, eops, eargs, econst, X, pv, stack):  # pragma: no cover
    """Every predicate node's value on every sample of the chunk ``X`` (channels x m)
    into ``pv`` (nodes x m), with ``stack`` as deep as the deepest expression. Returns
    (-1, -1, 0) or, for the first value or division that is not finite, (node, sample
    in the chunk, 1 for a division)."""
    m = X.shape[1]
    for n in range(nodes.shape[0]):
        if nodes[n, OP] != PRED:
            continue
        e0, e1 = nodes[n, EXPR0], nodes[n, EXPR1]
        for j in range(m):
            top = 0
            for q in range(e0, e1):
                op = eops[q]
                if op == E_VAR:
                    stack[top] = X[eargs[q], j]
                    top += 1
                elif op == E_CONST:
                    stack[top] = econst[eargs[q]]
                    top += 1
                elif op == E_NEG:
                    stack[top - 1] = -stack[top - 1]
                elif op == E_ABS:
                    stack[top - 1] = abs(stack[top - 1])
                else:
                    r = stack[top - 1]
                    left = stack[top - 2]
                    top -= 1
                    if op == E_ADD:
                        stack[top - 1] = left + r
                    elif op == E_SUB:
                        stack[top - 1] = left - r
                    elif op == E_MUL:
                        stack[top - 1] = left * r
                    else:
                        if r == 0.0:
                            return n, j, 1
                        out = left / r
                        if not np.isfinite(out):
                            return n, j, 1
                        stack[top - 1] = out
            v = stack[0]
            if not np.isfinite(v):
                return n, j, 0
            pv[n, j] = v
    return -1, -1, 0


@njit(cache=True, nogil=True)
def run(nodes, kids, pv, s0, buf, nvals, widx, wval, ws, sstate, out):  # pragma: no cover
    """The temporal program over the chunk whose predicate values are ``pv``, starting
    at input sample ``s0``; the root's new values into ``out``. Returns their count."""
    m = pv.shape[1]
    nn = nodes.shape[0]
    count = 0
    for j in range(m):
        s = s0 + j
        for n in range(nn):
            op = nodes[n, OP]
            k = s - nodes[n, D]
            c0 = nodes[n, C0]
            a = nodes[n, A]
            b = nodes[n, B]
            done = False
            v = 0.0
            if op == PRED:
                v = pv[n, j]
                done = True
            elif op == NOT:
                if k >= 0:
                    v = -buf[nodes[c0, BOFF] + k % nodes[c0, CAP]]
                    done = True
            elif op == AND or op == OR:
                if k >= 0:
                    ko = nodes[n, KOFF]
                    for q in range(nodes[n, NK]):
                        c = kids[ko + q]
                        x = buf[nodes[c, BOFF] + k % nodes[c, CAP]]
                        if q == 0:
                            v = x
                        elif op == AND:
                            if x < v:
                                v = x
                        elif x > v:
                            v = x
                    done = True
            elif op == EVENTUALLY or op == ALWAYS:
                i = s - nodes[c0, D]  # the child's newest value
                if i >= 0:
                    x = buf[nodes[c0, BOFF] + i % nodes[c0, CAP]]
                    _push(widx, wval, nodes[n, W1], nodes[n, W1CAP], ws, n, 0, i, x,
                          op == EVENTUALLY)
                    if k >= 0:
                        v = _front(widx, wval, nodes[n, W1], nodes[n, W1CAP], ws, n, 0, k + a,
                                   -INF if op == EVENTUALLY else INF)
                        done = True
            elif op == ONCE or op == HISTORICALLY:
                if k >= 0:
                    if k - a >= 0:
                        x = buf[nodes[c0, BOFF] + (k - a) % nodes[c0, CAP]]
                        _push(widx, wval, nodes[n, W1], nodes[n, W1CAP], ws, n, 0, k - a, x,
                              op == ONCE)
                    v = _front(widx, wval, nodes[n, W1], nodes[n, W1CAP], ws, n, 0, k - b,
                               -INF if op == ONCE else INF)
                    done = True
            elif op == PREV or op == SPREV:
                if k >= 0:
                    if k >= 1:
                        v = buf[nodes[c0, BOFF] + (k - 1) % nodes[c0, CAP]]
                    else:
                        v = INF if op == PREV else -INF
                    done = True
            elif op == SINCE or op == TRIGGER:
                if k >= 0:
                    c1 = nodes[n, C1]
                    since = op == SINCE
                    big = INF if since else -INF  # the inner (AND) identity
                    g = big
                    if a > 0:  # phi on (k - a, k]
                        x = buf[nodes[c0, BOFF] + k % nodes[c0, CAP]]
                        _push(widx, wval, nodes[n, W1], nodes[n, W1CAP], ws, n, 0, k, x,
                              not since)
                        g = _front(widx, wval, nodes[n, W1], nodes[n, W1CAP], ws, n, 0,
                                   k - a + 1, big)
                    f = -big
                    sv = -big
                    if k - a >= 0:
                        mm = k - a
                        y = buf[nodes[c1, BOFF] + mm % nodes[c1, CAP]]
                        _push(widx, wval, nodes[n, W2], nodes[n, W2CAP], ws, n, 2, mm, y, since)
                        f = _front(widx, wval, nodes[n, W2], nodes[n, W2CAP], ws, n, 2, k - b,
                                   -big)
                        x = buf[nodes[c0, BOFF] + mm % nodes[c0, CAP]]
                        prev = sstate[n]
                        if since:
                            inner = x if x < prev else prev
                            sv = y if y > inner else inner
                        else:
                            inner = x if x > prev else prev
                            sv = y if y < inner else inner
                        sstate[n] = sv
                    if since:
                        v = g if g < f else f
                        v = v if v < sv else sv
                    else:
                        v = g if g > f else f
                        v = v if v > sv else sv
                    done = True
            elif op == UNTIL or op == RELEASE:
                if k >= 0:
                    c1 = nodes[n, C1]
                    until = op == UNTIL
                    best = -INF if until else INF
                    run_ = INF if until else -INF
                    bo0, cp0 = nodes[c0, BOFF], nodes[c0, CAP]
                    bo1, cp1 = nodes[c1, BOFF], nodes[c1, CAP]
                    for jj in range(b + 1):
                        if jj >= a:
                            y = buf[bo1 + (k + jj) % cp1]
                            if until:
                                t = y if y < run_ else run_
                                if t > best:
                                    best = t
                            else:
                                t = y if y > run_ else run_
                                if t < best:
                                    best = t
                        if jj < b:
                            x = buf[bo0 + (k + jj) % cp0]
                            if until:
                                if x < run_:
                                    run_ = x
                            elif x > run_:
                                run_ = x
                    v = best
                    done = True
            if done:
                buf[nodes[n, BOFF] + k % nodes[n, CAP]] = v
                nvals[n] = k + 1
                if n == nn - 1:
                    out[count] = v
                    count += 1
    return count
