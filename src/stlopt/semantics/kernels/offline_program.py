"""The compiled kernel of the fused offline program (numba): space robustness of a whole
signal in cache-sized blocks.

`offline.OfflineProgram` compiles a formula into the node table of the streaming
monitor (`streaming._Compiler`: children before parents, shared sub-formulas one row)
and this kernel runs it block by block over the output samples: for a block ``[bs, be)``
it first finds the sample range each node must cover (`_ranges`: the evaluator's own
ranges, clipped at the trace's ends, the hull where a sub-formula is shared), then
computes the nodes in order, each into its own buffer, and copies the root's values
out. A block's buffers are a few hundred kilobytes, so every intermediate value is
written and read in cache: one pass over the channels in memory instead of one per node
(the evaluator's NumPy route writes each node's whole signal to memory and reads it
back).

Windows (F, G, O, H, prev) are van Herk / Gil-Werman block pairs, three comparisons a
sample whatever the window; until, release, since and trigger scan each output's window
and stop once the running inner value can no longer change the outer one (exact: min
and max select an operand). Every value is one of the evaluator's floats (predicates
use its order of operations, `monitor_program.predicate`), so the signal equals the
evaluator's sample for sample.
"""

# numba compiles these loops: plain comparisons, no tuple membership
# ruff: noqa: SIM109
from __future__ import annotations

import numpy as np
from numba import njit

from .monitor_program import (
    ALWAYS,
    AND,
    BOFF,
    C0,
    C1,
    EVENTUALLY,
    HISTORICALLY,
    KOFF,
    NK,
    NOT,
    ONCE,
    OR,
    PRED,
    PREV,
    RELEASE,
    SINCE,
    SPREV,
    TRIGGER,
    UNTIL,
    A,
    B,
    predicate,
)

INF = np.inf


@njit(cache=True, nogil=True, inline="always")
def _ask(lo, hi, c, lo_c, hi_c):  # pragma: no cover
    """Node ``c`` must cover ``[lo_c, hi_c)`` too (nothing when that is empty)."""
    if lo_c < hi_c:
        if lo_c < lo[c]:
            lo[c] = lo_c
        if hi_c > hi[c]:
            hi[c] = hi_c


@njit(cache=True, nogil=True)
def _ranges(nodes, kids, T, bs, be, lo, hi):  # pragma: no cover
    """Each node's sample range for the root's outputs ``[bs, be)``, parents first: the
    ranges the evaluator's walker asks of its children (docs in `evaluator._Walker.run`),
    the hull of them where a node is shared; ``lo >= hi`` where a node is not needed."""
    N = nodes.shape[0]
    for n in range(N):
        lo[n] = T
        hi[n] = 0
    lo[N - 1] = bs
    hi[N - 1] = be
    for n in range(N - 1, -1, -1):
        k0, h = lo[n], hi[n]
        if k0 >= h:
            continue
        op, c0, c1, a, b = nodes[n, 0], nodes[n, C0], nodes[n, C1], nodes[n, A], nodes[n, B]
        if op == NOT:
            _ask(lo, hi, c0, k0, h)
        elif op == AND or op == OR:
            for q in range(nodes[n, KOFF], nodes[n, KOFF] + nodes[n, NK]):
                _ask(lo, hi, kids[q], k0, h)
        elif op == EVENTUALLY or op == ALWAYS:
            _ask(lo, hi, c0, min(k0 + a, T), min(h + b, T))
        elif op == ONCE or op == HISTORICALLY:
            _ask(lo, hi, c0, max(k0 - b, 0), max(h - a, 0))
        elif op == PREV or op == SPREV:
            _ask(lo, hi, c0, max(k0 - 1, 0), max(h - 1, 0))
        elif op == UNTIL or op == RELEASE:
            if k0 + a >= T:  # no offset inside the trace: the identity; phi as the walker
                _ask(lo, hi, c0, k0, h)
            else:
                _ask(lo, hi, c0, k0, min(h + b, T))
                _ask(lo, hi, c1, k0 + a, min(h + b, T))
        elif op == SINCE or op == TRIGGER:
            if h - 1 - a < 0:  # no offset inside the trace
                _ask(lo, hi, c0, min(k0 + 1, h), h)
            else:
                _ask(lo, hi, c0, min(max(k0 - b + 1, 0), h), h)
                _ask(lo, hi, c1, max(k0 - b, 0), h - a)


@njit(cache=True, nogil=True, inline="always")
def _better(x, v, is_max):  # pragma: no cover
    if is_max:
        return x if x > v else v
    return x if x < v else v


@njit(cache=True, nogil=True)
def _ahead(x, w, i0, out, is_max, g):  # pragma: no cover
    """Future windows: ``out[i - i0]`` = max (min) of ``x[i .. i + w - 1]`` clipped at
    the end of ``x``, for ``i0 <= i < i0 + len(out) <= len(x)``. Van Herk / Gil-Werman
    with the backward pass fused with the output: per block of ``w``, the next block's
    running values forward into ``g``, then this block backward, each output as it
    passes. (Views in, not offsets into one buffer: LLVM then vectorises the loops.)"""
    cn = x.shape[0]
    i1 = i0 + out.shape[0]
    q = i0 // w
    while q * w < i1:
        s = q * w
        e = min(s + w, cn)  # this block's end
        ne = min(e + w, cn)  # the next one's
        if ne > e:
            acc = x[e]
            g[0] = acc
            for t in range(e + 1, ne):
                acc = _better(x[t], acc, is_max)
                g[t - e] = acc
        acc = x[e - 1]
        for i in range(e - 1, max(s, i0) - 1, -1):
            acc = _better(x[i], acc, is_max)
            if i < i1:
                j = min(i + w - 1, cn - 1)
                out[i - i0] = _better(g[j - e], acc, is_max) if j >= e else acc
        q += 1


@njit(cache=True, nogil=True)
def _behind(x, w, e0, out, is_max, hh):  # pragma: no cover
    """Past windows: ``out[e - e0]`` = max (min) of ``x[e - w + 1 .. e]`` clipped at 0,
    for ``e0 <= e < e0 + len(out) <= len(x)``: `_ahead` mirrored (the previous block
    backward into ``hh``, then this block forward)."""
    e1 = e0 + out.shape[0]
    q = e0 // w
    while q * w < e1:
        s = q * w
        e = min(s + w, x.shape[0])
        ps = s - w  # the previous block's start (>= 0 from the second block on)
        if ps >= 0:
            acc = x[s - 1]
            hh[w - 1] = acc
            for t in range(s - 2, ps - 1, -1):
                acc = _better(x[t], acc, is_max)
                hh[t - ps] = acc
        acc = x[s]
        for i in range(s, min(e, e1)):
            acc = _better(x[i], acc, is_max)
            if i >= e0:
                st = i - w + 1  # the window's start: in the previous block, or clipped
                out[i - e0] = _better(hh[st - ps], acc, is_max) if 0 <= st < s else acc
        q += 1


@njit(cache=True, nogil=True)
def _fill(out, v):  # pragma: no cover
    for k in range(out.shape[0]):
        out[k] = v


@njit(cache=True, nogil=True)
def _window(nodes, buf, lo, hi, T, n, g):  # pragma: no cover
    """F / G (future windows) and O / H / prev (past ones) of node ``n`` on its range."""
    op, c = nodes[n, 0], nodes[n, C0]
    k0, h = lo[n], hi[n]
    if op == PREV or op == SPREV:
        a = b = 1
    else:
        a, b = nodes[n, A], nodes[n, B]
    future = op == EVENTUALLY or op == ALWAYS
    is_max = op == EVENTUALLY or op == ONCE or op == SPREV
    empty = -INF if is_max else INF
    if future:
        cs, ce = min(k0 + a, T), min(h + b, T)
    else:
        cs, ce = max(k0 - b, 0), max(h - a, 0)
    cn = ce - cs
    w = b - a + 1
    if w > cn:
        w = max(cn, 1)
    o = nodes[n, BOFF]
    x0 = nodes[c, BOFF] + cs - lo[c]
    x = buf[x0:x0 + cn]
    if future:  # output k reads x from i = k + a - cs on; past the data: empty
        i0 = k0 + a - cs
        stop = max(k0, min(h, cn + cs - a))  # the first output with no data
        if stop > k0:
            _ahead(x, w, i0, buf[o:o + stop - k0], is_max, g)
        _fill(buf[o + stop - k0:o + h - k0], empty)
    else:  # output k reads x up to e = k - a - cs; before the data: empty
        first = min(h, max(k0, a + cs))  # the first output with data
        _fill(buf[o:o + first - k0], empty)
        if h > first:
            _behind(x, w, first - a - cs, buf[o + first - k0:o + h - k0], is_max, g)


@njit(cache=True, nogil=True)
def _scan(nodes, buf, lo, hi, T, n):  # pragma: no cover
    """Until / release (forward) and since / trigger (backward): at each output the
    outer max (min) over offsets ``a .. b`` of ``min(psi, min of phi before it)``
    (the duals for release and trigger), stopping once the inner value is at or past
    the best: every later term is bounded by it."""
    op, c0, c1, a, b = nodes[n, 0], nodes[n, C0], nodes[n, C1], nodes[n, A], nodes[n, B]
    k0, h = lo[n], hi[n]
    out = buf[nodes[n, BOFF]:nodes[n, BOFF] + h - k0]
    until = op == UNTIL or op == SINCE  # inner AND, outer OR
    step = 1 if op == UNTIL or op == RELEASE else -1
    if (k0 + a >= T) if step == 1 else (h - 1 - a < 0):  # no offset inside the trace
        _fill(out, -INF if until else INF)
        return
    # phi and psi as seen from sample 0: phi[k] is buf[p0 + k] (views cannot start
    # before their buffer, so the offsets stay)
    p0, q0 = nodes[c0, BOFF] - lo[c0], nodes[c1, BOFF] - lo[c1]
    for k in range(k0, h):
        best = -INF if until else INF
        inner = INF if until else -INF
        j = 0
        while j <= b:
            idx = k + step * j
            if idx >= T or idx < 0:
                break
            if j >= a:
                y = buf[q0 + idx]
                if until:
                    t = y if y < inner else inner
                    best = t if t > best else best
                else:
                    t = y if y > inner else inner
                    best = t if t < best else best
            if j == b:
                break
            x = buf[p0 + idx]
            if until:
                inner = x if x < inner else inner
                if inner <= best:
                    break
            else:
                inner = x if x > inner else inner
                if inner >= best:
                    break
            j += 1
        out[k - k0] = best


@njit(cache=True, nogil=True)
def _neg(dst, src):  # pragma: no cover
    for k in range(dst.shape[0]):
        dst[k] = -src[k]


@njit(cache=True, nogil=True)
def _copy(dst, src):  # pragma: no cover
    for k in range(dst.shape[0]):
        dst[k] = src[k]


@njit(cache=True, nogil=True)
def _meet(dst, src, lower):  # pragma: no cover
    """``dst = min(dst, src)`` (``lower``) or max, element by element."""
    if lower:
        for k in range(dst.shape[0]):
            x, v = src[k], dst[k]
            dst[k] = x if x < v else v
    else:
        for k in range(dst.shape[0]):
            x, v = src[k], dst[k]
            dst[k] = x if x > v else v


@njit(cache=True, nogil=True, inline="always")
def _view(nodes, buf, lo, c, k0, h):  # pragma: no cover
    """Node ``c``'s values at samples ``[k0, h)`` (inside its range)."""
    o = nodes[c, BOFF] - lo[c]
    return buf[o + k0:o + h]


@njit(cache=True, nogil=True)
def _local(nodes, kids, buf, lo, hi, n):  # pragma: no cover
    """Negation and n-ary and / or of node ``n`` on its range."""
    op, k0, h = nodes[n, 0], lo[n], hi[n]
    dst = _view(nodes, buf, lo, n, k0, h)
    if op == NOT:
        _neg(dst, _view(nodes, buf, lo, nodes[n, C0], k0, h))
        return
    ko, nk = nodes[n, KOFF], nodes[n, NK]
    _copy(dst, _view(nodes, buf, lo, kids[ko], k0, h))
    for q in range(ko + 1, ko + nk):
        _meet(dst, _view(nodes, buf, lo, kids[q], k0, h), op == AND)


@njit(cache=True, nogil=True)
def run(nodes, kids, eops, eargs, econst, X, base, T, s, e, block, buf, stack, g, hh,
        lo, hi, out):  # pragma: no cover
    """The root's values at samples ``[s, e)`` of a trace of ``T`` samples into
    ``out[: e - s]``, in blocks of ``block`` outputs. ``X[c]`` holds channel ``c`` from
    sample ``base`` on, at least the samples the outputs read. Returns (-1, 0, 0) or,
    for a predicate that is not finite, (node, sample, 1 for a division)."""
    N = nodes.shape[0]
    for bs in range(s, e, block):
        be = min(bs + block, e)
        _ranges(nodes, kids, T, bs, be, lo, hi)
        for n in range(N):
            if lo[n] >= hi[n]:
                continue
            op = nodes[n, 0]
            if op == PRED:
                o = nodes[n, BOFF]
                j, division = predicate(nodes, eops, eargs, econst, n, X, lo[n] - base,
                                        hi[n] - lo[n], buf[o:], stack)
                if j >= 0:
                    return n, lo[n] + j, division
            elif (op == EVENTUALLY or op == ALWAYS or op == ONCE or op == HISTORICALLY
                  or op == PREV or op == SPREV):
                _window(nodes, buf, lo, hi, T, n, g)
            elif op == UNTIL or op == RELEASE or op == SINCE or op == TRIGGER:
                _scan(nodes, buf, lo, hi, T, n)
            else:
                _local(nodes, kids, buf, lo, hi, n)
        _copy(out[bs - s:be - s], _view(nodes, buf, lo, N - 1, bs, be))
    return -1, 0, 0
