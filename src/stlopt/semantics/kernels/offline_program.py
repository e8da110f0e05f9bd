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
    EXPR0,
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
def _max(x, v):  # pragma: no cover
    return x if x > v else v


@njit(cache=True, nogil=True, inline="always")
def _min(x, v):  # pragma: no cover
    return x if x < v else v


def _make_ahead(better):  # one source, a kernel each for max and min (no flag per sample)
    @njit(cache=True, nogil=True)
    def ahead(x, w, i0, out, g):  # pragma: no cover
        """Future windows: ``out[i - i0]`` = max (min) of ``x[i .. i + w - 1]`` clipped
        at the end of ``x``, for ``i0 <= i < i0 + len(out) <= len(x)``. Van Herk /
        Gil-Werman with the backward pass fused with the output: per block of ``w``, the
        next block's running values forward into ``g``, then this block backward, each
        output as it passes. (Views in, not offsets into one buffer, and the operator
        fixed per kernel: LLVM then keeps the loops tight.)"""
        cn = x.shape[0]
        i1 = i0 + out.shape[0]
        q = i0 // w
        while q * w < i1:
            s = q * w
            e = min(s + w, cn)  # this block's end
            gl = min(e + w, cn) - e  # the next block's length
            if gl > 0:
                acc = x[e]
                g[0] = acc
                for t in range(1, gl):
                    acc = better(x[e + t], acc)
                    g[t] = acc
            acc = x[e - 1]
            top = min(e, i1)
            for i in range(e - 1, top - 1, -1):  # past the last output: no output
                acc = better(x[i], acc)
            low = max(s, i0)
            if gl == 0:  # the last block: windows end at the data's end
                for i in range(top - 1, low - 1, -1):
                    acc = better(x[i], acc)
                    out[i - i0] = acc
            else:  # output i reads g up to i + w - 1 - e (clipped), none at a block start
                for i in range(top - 1, max(low, s + 1) - 1, -1):
                    acc = better(x[i], acc)
                    out[i - i0] = better(g[min(i + w - 1 - e, gl - 1)], acc)
                if low == s:  # a full block (a next one follows): its window is itself
                    out[s - i0] = better(x[s], acc)
            q += 1

    return ahead


def _make_behind(better):
    @njit(cache=True, nogil=True)
    def behind(x, w, e0, out, hh):  # pragma: no cover
        """Past windows: ``out[e - e0]`` = max (min) of ``x[e - w + 1 .. e]`` clipped at
        0, for ``e0 <= e < e0 + len(out) <= len(x)``: `ahead` mirrored (the previous
        block backward into ``hh``, then this block forward)."""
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
                    acc = better(x[t], acc)
                    hh[t - ps] = acc
            acc = x[s]
            for i in range(s, min(e, e1)):
                acc = better(x[i], acc)
                if i >= e0:
                    st = i - w + 1  # the window's start: in the previous block, or clipped
                    out[i - e0] = better(hh[st - ps], acc) if 0 <= st < s else acc
            q += 1

    return behind


_ahead_max, _ahead_min = _make_ahead(_max), _make_ahead(_min)
_behind_max, _behind_min = _make_behind(_max), _make_behind(_min)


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
        stop = max(k0, min(h, cn + cs - a))  # the first output with no data
        _slide(x, w, k0 + a - cs, buf[o:o + stop - k0], is_max, True, g)
        _fill(buf[o + stop - k0:o + h - k0], empty)
    else:  # output k reads x up to e = k - a - cs; before the data: empty
        first = min(h, max(k0, a + cs))  # the first output with data
        _fill(buf[o:o + first - k0], empty)
        _slide(x, w, first - a - cs, buf[o + first - k0:o + h - k0], is_max, False, g)


@njit(cache=True, nogil=True)
def _bounded(nodes, buf, lo, hi, T, n, g, u):  # pragma: no cover
    """Until / release (forward) and since / trigger (backward) in O(n) whatever the
    window, by min and max distributing over each other (`MinMaxSemantics.until`):
    ``phi U[a,b] psi (k) = min(G[0,a) phi (k), F[a,b] psi (k), U(k + a))`` with the
    unbounded strict until ``U(m) = max(psi(m), min(phi(m), U(m + 1)))`` over the samples
    this block holds (any that hold the window give the same minimum); since mirrored,
    ``min(H(0,a] phi (k), O[a,b] psi (k), S(k - a))``; release and trigger dual."""
    op, c0, c1, a, b = nodes[n, 0], nodes[n, C0], nodes[n, C1], nodes[n, A], nodes[n, B]
    k0, h = lo[n], hi[n]
    out = buf[nodes[n, BOFF]:nodes[n, BOFF] + h - k0]
    until = op == UNTIL or op == SINCE  # inner AND (min), outer OR (max)
    empty = -INF if until else INF
    if op == UNTIL or op == RELEASE:
        if k0 + a >= T:  # no offset inside the trace
            _fill(out, empty)
            return
        ps, pe = k0 + a, min(h + b, T)  # psi's samples: output k's offsets start at k + a
        first, m = k0, min(h - k0, pe - ps)  # outputs [k0, k0 + m) have some offset
    else:
        if h - 1 - a < 0:
            _fill(out, empty)
            return
        ps, pe = max(k0 - b, 0), h - a  # output k's offsets end at k - a
        first = min(h, max(k0, a))  # outputs before `first` have none
        m = h - first
    _fill(out[:first - k0], empty)
    _fill(out[first - k0 + m:], empty)
    dst = out[first - k0:first - k0 + m]
    psi = _view(nodes, buf, lo, c1, ps, pe)
    w = min(b - a + 1, pe - ps)
    if op == UNTIL or op == RELEASE:  # F[a, b] psi (k): psi from k + a
        _slide(psi, w, 0, dst, until, True, g)
        phi = _view(nodes, buf, lo, c0, ps, pe)
        acc = psi[pe - ps - 1]
        for i in range(pe - ps - 1, -1, -1):  # U backward from the last sample held
            if i < pe - ps - 1:
                acc = _max(psi[i], _min(phi[i], acc)) if until else _min(psi[i], _max(phi[i], acc))
            if i < m:
                dst[i] = _min(acc, dst[i]) if until else _max(acc, dst[i])
        if a > 0:  # G[0, a) phi (k): phi from k, clipped at the trace's end
            phi = _view(nodes, buf, lo, c0, k0, min(h + b, T))
            _slide(phi, a, first - k0, u[:m], not until, True, g)
            _meet(dst, u[:m], until)
        return
    _slide(psi, w, first - a - ps, dst, until, False, g)  # O[a, b] psi (k): up to k - a
    phi = _view(nodes, buf, lo, c0, ps + 1, pe)  # (phi at ps is not read: nor held)
    acc = psi[0]
    for j in range(pe - ps):  # S forward from the first sample held
        if j > 0:
            x = phi[j - 1]
            acc = _max(psi[j], _min(x, acc)) if until else _min(psi[j], _max(x, acc))
        i = ps + j + a - first  # the output whose offsets end here
        if 0 <= i < m:
            dst[i] = _min(acc, dst[i]) if until else _max(acc, dst[i])
    if a > 0:  # H(0, a] phi (k): phi at k - a + 1 .. k
        q = max(k0 - b + 1, 0)
        phi = _view(nodes, buf, lo, c0, q, h)
        _slide(phi, a, first - q, u[:m], not until, False, g)
        _meet(dst, u[:m], until)


@njit(cache=True, nogil=True)
def _neg(dst, src):  # pragma: no cover
    for k in range(dst.shape[0]):
        dst[k] = -src[k]


@njit(cache=True, nogil=True)
def _copy(dst, src):  # pragma: no cover
    for k in range(dst.shape[0]):
        dst[k] = src[k]


_SHORT = 5  # windows up to this many samples: shifted passes (`_short_ahead`)


@njit(cache=True, nogil=True)
def _short_ahead(x, w, i0, out, is_max):  # pragma: no cover
    """`ahead` for short windows: ``out`` from ``x[i0 ..]``, met with each shift of it
    up to ``w - 1`` (clipped at the end of ``x``)."""
    m = out.shape[0]
    _copy(out, x[i0:i0 + m])
    for d in range(1, w):
        top = min(m, x.shape[0] - i0 - d)  # outputs whose shift d is inside x
        if top <= 0:
            break
        if is_max:
            _meet_max(out[:top], x[i0 + d:i0 + d + top])
        else:
            _meet_min(out[:top], x[i0 + d:i0 + d + top])


@njit(cache=True, nogil=True)
def _slide(x, w, start, out, is_max, ahead, g):  # pragma: no cover
    """The one dispatch of the window kernels: ``out`` = the max (min) over windows of
    ``w`` samples of ``x``, ahead from ``x[start]`` (`ahead`, short windows as shifted
    passes) or behind, ending at ``x[start]`` (`behind`)."""
    if out.shape[0] == 0:
        return
    if ahead and w <= _SHORT:
        _short_ahead(x, w, start, out, is_max)
    elif ahead and is_max:
        _ahead_max(x, w, start, out, g)
    elif ahead:
        _ahead_min(x, w, start, out, g)
    elif w == 1:
        _copy(out, x[start:start + out.shape[0]])
    elif is_max:
        _behind_max(x, w, start, out, g)
    else:
        _behind_min(x, w, start, out, g)


@njit(cache=True, nogil=True)
def _meet(dst, src, lower):  # pragma: no cover
    if lower:
        _meet_min(dst, src)
    else:
        _meet_max(dst, src)


def _make_meet(better):
    @njit(cache=True, nogil=True)
    def meet(dst, src):  # pragma: no cover
        """``dst = min(dst, src)`` (max), element by element."""
        for k in range(dst.shape[0]):
            dst[k] = better(src[k], dst[k])

    return meet


_meet_min, _meet_max = _make_meet(_min), _make_meet(_max)


@njit(cache=True, nogil=True, inline="always")
def _view(nodes, buf, lo, c, k0, h):  # pragma: no cover
    """Node ``c``'s values at samples ``[k0, h)`` (inside its range)."""
    o = nodes[c, BOFF] - lo[c]
    return buf[o + k0:o + h]


def _make_meet_predicate(better):
    @njit(cache=True, nogil=True)
    def meet(dst, col, c, var_first):  # pragma: no cover
        """``dst = min(dst, col - c)`` (or ``c - col``; max for or): an inlined
        predicate, one pass, no buffer. Returns whether a value was not finite."""
        bad = False
        if var_first:
            for k in range(dst.shape[0]):
                v = col[k] - c
                bad |= (v - v) != 0.0
                dst[k] = better(v, dst[k])
        else:
            for k in range(dst.shape[0]):
                v = c - col[k]
                bad |= (v - v) != 0.0
                dst[k] = better(v, dst[k])
        return bad

    return meet


_meet_predicate_min, _meet_predicate_max = _make_meet_predicate(_min), _make_meet_predicate(_max)


@njit(cache=True, nogil=True)
def _local(nodes, kids, inline, eops, eargs, econst, X, base, buf, lo, hi, n, stack, g
           ):  # pragma: no cover
    """Negation and n-ary and / or of node ``n`` on its range; a kid marked ``inline``
    (``x - c`` or ``c - x`` read only by and / or) is computed here, from its channel.
    Returns (-1, 0, 0) or (kid, sample, division) for a kid that is not finite."""
    op, k0, h = nodes[n, 0], lo[n], hi[n]
    dst = _view(nodes, buf, lo, n, k0, h)
    if op == NOT:
        _neg(dst, _view(nodes, buf, lo, nodes[n, C0], k0, h))
        return -1, 0, 0
    ko, nk = nodes[n, KOFF], nodes[n, NK]
    for q in range(ko, ko + nk):
        c = kids[q]
        if not inline[c]:
            if q == ko:
                _copy(dst, _view(nodes, buf, lo, c, k0, h))
            else:
                _meet(dst, _view(nodes, buf, lo, c, k0, h), op == AND)
            continue
        bad = False
        if q == ko:
            bad = predicate(nodes, eops, eargs, econst, c, X, k0 - base, h - k0, dst,
                            stack)[0] >= 0
        else:
            e0 = nodes[c, EXPR0]
            var_first = inline[c] == 1
            col = X[eargs[e0] if var_first else eargs[e0 + 1]][k0 - base:h - base]
            const = econst[eargs[e0 + 1]] if var_first else econst[eargs[e0]]
            if op == AND:
                bad = _meet_predicate_min(dst, col, const, var_first)
            else:
                bad = _meet_predicate_max(dst, col, const, var_first)
        if bad:  # where: the predicate again, into scratch
            j, division = predicate(nodes, eops, eargs, econst, c, X, k0 - base, h - k0, g,
                                    stack)
            return c, k0 + j, division
    return -1, 0, 0


@njit(cache=True, nogil=True)
def run(nodes, kids, inline, eops, eargs, econst, X, base, T, s, e, block, buf, stack, g,
        u, lo, hi, out):  # pragma: no cover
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
                if inline[n]:  # its parents compute it
                    continue
                o = nodes[n, BOFF]
                j, division = predicate(nodes, eops, eargs, econst, n, X, lo[n] - base,
                                        hi[n] - lo[n], buf[o:], stack)
                if j >= 0:
                    return n, lo[n] + j, division
            elif (op == EVENTUALLY or op == ALWAYS or op == ONCE or op == HISTORICALLY
                  or op == PREV or op == SPREV):
                _window(nodes, buf, lo, hi, T, n, g)
            elif op == UNTIL or op == RELEASE or op == SINCE or op == TRIGGER:
                _bounded(nodes, buf, lo, hi, T, n, g, u)
            else:
                c, j, division = _local(nodes, kids, inline, eops, eargs, econst, X, base,
                                        buf, lo, hi, n, stack, g)
                if c >= 0:
                    return c, j, division
        _copy(out[bs - s:be - s], _view(nodes, buf, lo, N - 1, bs, be))
    return -1, 0, 0
