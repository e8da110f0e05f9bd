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
refused leaves the monitor as it was. Ring capacities are powers of two (an index is
``k & (cap - 1)``, no division).
"""

# numba compiles these loops: plain comparisons, no tuple membership
# ruff: noqa: SIM108, SIM109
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
def _push(widx, wval, off, mask, ws, n, slot, i, v, keep_max):  # pragma: no cover
    head = ws[n, slot]
    tail = ws[n, slot + 1]
    while tail > head:  # an equal newer value replaces the older: it lasts longer
        p = off + ((tail - 1) & mask)
        if keep_max:
            if wval[p] > v:
                break
        elif wval[p] < v:
            break
        tail -= 1
    p = off + (tail & mask)
    widx[p] = i
    wval[p] = v
    ws[n, slot + 1] = tail + 1


@njit(cache=True, nogil=True)
def _front(widx, wval, off, mask, ws, n, slot, lo, empty):  # pragma: no cover
    head = ws[n, slot]
    tail = ws[n, slot + 1]
    while tail > head and widx[off + (head & mask)] < lo:
        head += 1
    ws[n, slot] = head
    if tail > head:
        return wval[off + (head & mask)]
    return empty


@njit(cache=True, nogil=True)
def predicate(nodes, eops, eargs, econst, n, X, j0, m, out, stack):  # pragma: no cover
    """Predicate node ``n`` on samples ``j0 .. j0 + m`` of the channels ``X`` (``X[c]``
    a 1-D array: rows of a matrix or a tuple of columns) into ``out[:m]``; ``stack``
    (depth x m or more) holds the expression's operands, one operation at a time over
    the samples, in the evaluator's order of operations. Returns (-1, 0) or, for a value
    or division that is not finite, (its sample - j0, 1 for a division). The one
    implementation of a predicate's arithmetic for the monitor and the offline program."""
    e0 = nodes[n, EXPR0]
    if nodes[n, EXPR1] - e0 == 3 and eops[e0 + 2] == E_SUB and (
            (eops[e0] == E_VAR and eops[e0 + 1] == E_CONST)
            or (eops[e0] == E_CONST and eops[e0 + 1] == E_VAR)):
        # the common x - c or c - x: one pass, the same operation
        var_first = eops[e0] == E_VAR
        col = X[eargs[e0] if var_first else eargs[e0 + 1]]
        c = econst[eargs[e0 + 1]] if var_first else econst[eargs[e0]]
        bad = False  # v - v is NaN where v is not finite: no branch, so the loop vectorises
        if var_first:
            for j in range(m):
                v = col[j0 + j] - c
                bad |= (v - v) != 0.0
                out[j] = v
        else:
            for j in range(m):
                v = c - col[j0 + j]
                bad |= (v - v) != 0.0
                out[j] = v
        return _first_bad(out, m, bad), 0
    top = 0
    for q in range(e0, nodes[n, EXPR1]):
        op = eops[q]
        if op == E_VAR:
            col = X[eargs[q]]
            for j in range(m):
                stack[top, j] = col[j0 + j]
            top += 1
        elif op == E_CONST:
            c = econst[eargs[q]]
            for j in range(m):
                stack[top, j] = c
            top += 1
        elif op == E_NEG:
            for j in range(m):
                stack[top - 1, j] = -stack[top - 1, j]
        elif op == E_ABS:
            for j in range(m):
                stack[top - 1, j] = abs(stack[top - 1, j])
        else:
            top -= 1
            if op == E_ADD:
                for j in range(m):
                    stack[top - 1, j] = stack[top - 1, j] + stack[top, j]
            elif op == E_SUB:
                for j in range(m):
                    stack[top - 1, j] = stack[top - 1, j] - stack[top, j]
            elif op == E_MUL:
                for j in range(m):
                    stack[top - 1, j] = stack[top - 1, j] * stack[top, j]
            else:
                for j in range(m):
                    r = stack[top, j]
                    if r == 0.0:
                        return j, 1
                    o = stack[top - 1, j] / r
                    if not np.isfinite(o):
                        return j, 1
                    stack[top - 1, j] = o
    bad = False
    for j in range(m):
        v = stack[0, j]
        bad |= (v - v) != 0.0
        out[j] = v
    return _first_bad(out, m, bad), 0


@njit(cache=True, nogil=True)
def _first_bad(out, m, bad):  # pragma: no cover
    """The first of ``out[:m]`` that is not finite (-1: none), looked for only when the
    branch-free pass saw one (``bad``)."""
    if bad:
        for j in range(m):
            if not np.isfinite(out[j]):
                return j
    return -1


@njit(cache=True, nogil=True)
def predicates(nodes, eops, eargs, econst, X, pv, stack):  # pragma: no cover
    """Every predicate node's value on every sample of the chunk ``X`` (channels x m)
    into ``pv`` (nodes x m). Returns (-1, -1, 0) or, for a value or division that is
    not finite, (node, sample in the chunk, 1 for a division)."""
    m = X.shape[1]
    for n in range(nodes.shape[0]):
        if nodes[n, OP] != PRED:
            continue
        j, division = predicate(nodes, eops, eargs, econst, n, X, 0, m, pv[n], stack)
        if j >= 0:
            return n, j, division
    return -1, -1, 0


@njit(cache=True, nogil=True)
def step(nodes, kids, eops, eargs, econst, stack, X, pv, s0, buf, nvals, widx, wval, ws,
         sstate, out, ring):  # pragma: no cover
    """One call per update: the predicates (an error returned before any change), then
    the program. Returns (values out, -1, -1, 0) or (0, node, sample, division)."""
    node, j, division = predicates(nodes, eops, eargs, econst, X, pv, stack)
    if node >= 0:
        return 0, node, j, division
    mask = ring.shape[1] - 1
    for j in range(X.shape[1]):  # the recent samples, for `held`
        for c in range(ring.shape[0]):
            ring[c, (s0 + j) & mask] = X[c, j]
    return run(nodes, kids, pv, s0, buf, nvals, widx, wval, ws, sstate, out), -1, -1, 0


@njit(cache=True, nogil=True, inline="always")
def _emit(nodes, n, buf, k, v, out, count):  # pragma: no cover
    """Node ``n``'s value ``v`` at sample ``k`` into its ring (and ``out`` for the root):
    the new count of root values."""
    buf[nodes[n, BOFF] + (k & (nodes[n, CAP] - 1))] = v
    if n == nodes.shape[0] - 1:
        out[count] = v
        return count + 1
    return count


@njit(cache=True, nogil=True, inline="always")
def _child(nodes, buf, c, k):  # pragma: no cover
    """Node ``c``'s value at sample ``k`` (its ring holds it: the reads' lags)."""
    return buf[nodes[c, BOFF] + (k & (nodes[c, CAP] - 1))]


@njit(cache=True, nogil=True, inline="always")
def _pick(v, x, lower):  # pragma: no cover
    """``min(v, x)`` (``lower``) or ``max(v, x)``, ``v`` kept on ties: one operand."""
    if lower:
        return x if x < v else v
    return x if x > v else v


@njit(cache=True, nogil=True)
def _local(nodes, kids, s0, m, buf, out, count, n):  # pragma: no cover
    """Negation, and / or, prev / sprev: no window (predicates are `run`'s)."""
    op, d, c0 = nodes[n, OP], nodes[n, D], nodes[n, C0]
    ko, nk = nodes[n, KOFF], nodes[n, NK]
    for j in range(m):
        k = s0 + j - d
        if k < 0:
            continue
        elif op == NOT:
            v = -_child(nodes, buf, c0, k)
        elif op == PREV or op == SPREV:
            if k >= 1:
                v = _child(nodes, buf, c0, k - 1)
            else:
                v = INF if op == PREV else -INF
        else:  # AND or OR
            v = _child(nodes, buf, kids[ko], k)
            for q in range(1, nk):
                v = _pick(v, _child(nodes, buf, kids[ko + q], k), op == AND)
        count = _emit(nodes, n, buf, k, v, out, count)
    return count


@njit(cache=True, nogil=True)
def _window(nodes, s0, m, buf, widx, wval, ws, out, count, n):  # pragma: no cover
    """Eventually / always (the child's newest value enters the wedge) and once /
    historically (the value ``a`` samples back enters it)."""
    op, d, c0, a, b = nodes[n, OP], nodes[n, D], nodes[n, C0], nodes[n, A], nodes[n, B]
    w1, m1 = nodes[n, W1], nodes[n, W1CAP] - 1
    future = op == EVENTUALLY or op == ALWAYS
    keep_max = op == EVENTUALLY or op == ONCE
    empty = -INF if keep_max else INF
    for j in range(m):
        s = s0 + j
        k = s - d
        if future:
            i = s - nodes[c0, D]  # the child's value at this sample
            if i < 0:
                continue
            _push(widx, wval, w1, m1, ws, n, 0, i, _child(nodes, buf, c0, i), keep_max)
            if k < 0:
                continue
            v = _front(widx, wval, w1, m1, ws, n, 0, k + a, empty)
        else:
            if k < 0:
                continue
            if k - a >= 0:
                _push(widx, wval, w1, m1, ws, n, 0, k - a, _child(nodes, buf, c0, k - a),
                      keep_max)
            v = _front(widx, wval, w1, m1, ws, n, 0, k - b, empty)
        count = _emit(nodes, n, buf, k, v, out, count)
    return count


@njit(cache=True, nogil=True)
def _since(nodes, s0, m, buf, widx, wval, ws, sstate, out, count, n):  # pragma: no cover
    """Since / trigger: ``min(H[0,a) phi, O[a,b] psi, S(k - a))`` (module docstring)."""
    d, c0, c1, a, b = nodes[n, D], nodes[n, C0], nodes[n, C1], nodes[n, A], nodes[n, B]
    w1, m1 = nodes[n, W1], nodes[n, W1CAP] - 1
    w2, m2 = nodes[n, W2], nodes[n, W2CAP] - 1
    since = nodes[n, OP] == SINCE
    big = INF if since else -INF  # the inner (AND) identity
    for j in range(m):
        k = s0 + j - d
        if k < 0:
            continue
        g = big
        if a > 0:  # phi on (k - a, k]
            _push(widx, wval, w1, m1, ws, n, 0, k, _child(nodes, buf, c0, k), not since)
            g = _front(widx, wval, w1, m1, ws, n, 0, k - a + 1, big)
        f = -big
        sv = -big
        if k - a >= 0:
            mm = k - a
            y = _child(nodes, buf, c1, mm)
            _push(widx, wval, w2, m2, ws, n, 2, mm, y, since)
            f = _front(widx, wval, w2, m2, ws, n, 2, k - b, -big)
            x = _child(nodes, buf, c0, mm)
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
        count = _emit(nodes, n, buf, k, v, out, count)
    return count


@njit(cache=True, nogil=True)
def _until(nodes, s0, m, buf, out, count, n):  # pragma: no cover
    """Until / release: each output scans its window, O(b)."""
    d, c0, c1, a, b = nodes[n, D], nodes[n, C0], nodes[n, C1], nodes[n, A], nodes[n, B]
    until = nodes[n, OP] == UNTIL
    for j in range(m):
        k = s0 + j - d
        if k < 0:
            continue
        best = -INF if until else INF
        run_ = INF if until else -INF
        for jj in range(b + 1):
            if jj >= a:
                y = _child(nodes, buf, c1, k + jj)
                if until:
                    t = y if y < run_ else run_
                    if t > best:
                        best = t
                else:
                    t = y if y > run_ else run_
                    if t < best:
                        best = t
            if jj < b:
                run_ = _pick(run_, _child(nodes, buf, c0, k + jj), until)
        count = _emit(nodes, n, buf, k, best, out, count)
    return count


@njit(cache=True, nogil=True)
def run(nodes, kids, pv, s0, buf, nvals, widx, wval, ws, sstate, out):  # pragma: no cover
    """The temporal program over the chunk whose predicate values are ``pv``, starting
    at input sample ``s0``; the root's new values into ``out``. Returns their count.
    Node by node over the whole chunk (children first), so each node's loop is tight;
    the rings hold a chunk more than the reads' lags."""
    m = pv.shape[1]
    count = 0
    for n in range(nodes.shape[0]):
        op = nodes[n, OP]
        if op == EVENTUALLY or op == ALWAYS or op == ONCE or op == HISTORICALLY:
            count = _window(nodes, s0, m, buf, widx, wval, ws, out, count, n)
        elif op == SINCE or op == TRIGGER:
            count = _since(nodes, s0, m, buf, widx, wval, ws, sstate, out, count, n)
        elif op == UNTIL or op == RELEASE:
            count = _until(nodes, s0, m, buf, out, count, n)
        elif op == PRED:  # most nodes: no call
            for j in range(m):
                count = _emit(nodes, n, buf, s0 + j, pv[n, j], out, count)
        else:
            count = _local(nodes, kids, s0, m, buf, out, count, n)
        produced = s0 + m - nodes[n, D]
        if produced > 0:
            nvals[n] = produced
    return count
