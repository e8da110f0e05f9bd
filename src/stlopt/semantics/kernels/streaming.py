"""Space robustness online, as a compiled flat program: the monitor's fast route.

Min and max are the aggregations whose sliding windows can be kept exactly in O(1)
amortised time with a monotonic wedge (Lemire's "ascending minima"), so this route
serves space robustness on every formula: predicates, negation, and / or, eventually,
always, once, historically, prev / sprev and since / trigger in O(1) amortised per
sample and node; until and release in O(b) per sample (each output scans its window,
as their nested windows are not one sliding min / max). `Program` compiles the formula
once into a node table run by the numba kernel of `monitor_program` (one call per
update or chunk, not a Python call per node); each node emits its value at sample
``k`` once its sub-formula's horizon has arrived, and past operators add no delay.
Predicates use the evaluator's order of operations on float64, and min / max return
one of their operands, so the values are the offline signal's, bit for bit (checked by
the monitor's differential tests). Memory: each node keeps the values its parent still
reads, and its wedges; buffers grow with the samples received up to that bound, so a
formula with an enormous horizon costs memory only for the samples it has seen.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...errors import EvaluationError
from ...stl.ast import (
    Abs,
    Always,
    And,
    BinOp,
    Const,
    Eventually,
    Expr,
    Formula,
    Historically,
    Neg,
    Not,
    Once,
    Or,
    Predicate,
    Prev,
    Release,
    Since,
    Trigger,
    Until,
    Var,
    fold,
)
from ...stl.printer import to_text
from ...stl.transforms import channels as formula_channels
from ..evaluator import sample_offsets

__all__ = ["streamable", "build", "Program"]

# column and opcode numbers: the same as monitor_program's (which imports numba)
(OP, D, C0, C1, A, B, BOFF, CAP, W1, W1CAP, W2, W2CAP, KOFF, NK, EXPR0, EXPR1) = range(16)
NCOL = 16
(PRED, NOT, AND, OR, EVENTUALLY, ALWAYS, ONCE, HISTORICALLY, PREV, SPREV, SINCE, TRIGGER,
 UNTIL, RELEASE) = range(14)
E_VAR, E_CONST, E_ADD, E_SUB, E_MUL, E_DIV, E_NEG, E_ABS = range(8)
_UNARY = {Eventually: EVENTUALLY, Always: ALWAYS, Once: ONCE, Historically: HISTORICALLY}
_BINARY = {Since: SINCE, Trigger: TRIGGER, Until: UNTIL, Release: RELEASE}
_ARITH = {"+": E_ADD, "-": E_SUB, "*": E_MUL, "/": E_DIV}
_LIMIT = 2**62  # a buffer never needs more (offsets are capped there)
_ENTRY: Any = None  # the one-sample kernel's compiled entry point (`Program._bind`)


def _pow2(n: int) -> int:
    """The least power of two >= ``n`` (ring indices are masks)."""
    return 1 << max(int(n) - 1, 0).bit_length()


def streamable(f: Formula) -> bool:
    """Whether ``f`` has only the operators this route keeps: every operator now."""
    return isinstance(f, Formula)


class _Compiler:
    """The node table of a formula, built by `fold` (the traversal every transform
    uses), children first: a node's row comes after its children's, so the kernel runs
    rows in order. Equal sub-formulas share one row (``memo``)."""

    def __init__(self, where: dict[str, int], dt: float) -> None:
        self.where, self.dt = where, dt
        self.rows: list[list[int]] = []
        self.kids: list[int] = []
        self.eops: list[int] = []
        self.eargs: list[int] = []
        self.consts: list[float] = []
        self.texts: list[str] = []  # each node's formula text, for error messages
        self.memo: dict[Formula, int] = {}
        self.depth = 1

    def expr(self, e: Expr, depth: int) -> int:
        """Emit ``e`` in postfix; returns the stack depth it needs."""
        if isinstance(e, Var):
            self.eops.append(E_VAR)
            self.eargs.append(self.where[e.name])
            return depth + 1
        if isinstance(e, Const):
            self.eops.append(E_CONST)
            self.eargs.append(len(self.consts))
            self.consts.append(float(e.value))
            return depth + 1
        if isinstance(e, (Neg, Abs)):
            need = self.expr(e.operand, depth)
            self.eops.append(E_NEG if isinstance(e, Neg) else E_ABS)
            self.eargs.append(0)
            return need
        assert isinstance(e, BinOp)
        need = max(self.expr(e.left, depth), self.expr(e.right, depth + 1))
        self.eops.append(_ARITH[e.op])
        self.eargs.append(0)
        return need

    def node(self, g: Formula, ids: tuple[int, ...]) -> int:
        """The row of ``g`` whose children have rows ``ids``."""
        if g in self.memo:
            return self.memo[g]
        rows = self.rows
        row = [0] * NCOL
        if isinstance(g, Predicate):
            row[OP] = PRED
            row[EXPR0] = len(self.eops)
            first, second = (g.lhs, g.rhs) if g.op in (">", ">=") else (g.rhs, g.lhs)
            self.depth = max(self.depth, self.expr(first, 0), self.expr(second, 1))
            self.eops.append(E_SUB)
            self.eargs.append(0)
            row[EXPR1] = len(self.eops)
        elif isinstance(g, (And, Or)):
            row[OP] = AND if isinstance(g, And) else OR
            row[KOFF], row[NK] = len(self.kids), len(ids)
            self.kids.extend(ids)
            row[D] = max(rows[i][D] for i in ids)
        elif isinstance(g, (Not, Prev)):
            row[OP] = NOT if isinstance(g, Not) else PREV if g.weak else SPREV
            row[C0] = ids[0]
            row[D] = rows[ids[0]][D]
        elif type(g) in _UNARY:
            row[OP], row[C0] = _UNARY[type(g)], ids[0]
            row[A], row[B] = sample_offsets(g.interval, self.dt)
            row[D] = rows[ids[0]][D] + (row[B] if row[OP] in (EVENTUALLY, ALWAYS) else 0)
        else:
            row[OP], row[C0], row[C1] = _BINARY[type(g)], ids[0], ids[1]
            row[A], row[B] = sample_offsets(g.interval, self.dt)
            row[D] = max(rows[ids[0]][D], rows[ids[1]][D]) + (
                row[B] if row[OP] in (UNTIL, RELEASE) else 0)
        row[D] = min(row[D], _LIMIT)
        rows.append(row)
        self.texts.append(to_text(g))
        self.memo[g] = len(rows) - 1
        return len(rows) - 1


def _ring_needs(rows: list[list[int]], kids: list[int]) -> tuple[list[int], ...]:
    """How much of each ring each node needs: its value ring the lag of its parents'
    reads plus one, its wedges their windows plus two."""
    n = len(rows)
    need_v = [1] * n
    need_w1 = [0] * n
    need_w2 = [0] * n

    def lag(c: int, back: int, parent: list[int]) -> None:
        need_v[c] = min(max(need_v[c], parent[D] - rows[c][D] + back + 1), _LIMIT)

    for i, r in enumerate(rows):
        op, a, b = r[OP], r[A], r[B]
        if op in (NOT,):
            lag(r[C0], 0, r)
        elif op in (AND, OR):
            for c in kids[r[KOFF]:r[KOFF] + r[NK]]:
                lag(c, 0, r)
        elif op in (EVENTUALLY, ALWAYS):  # reads the child's newest value, k + b
            lag(r[C0], -b, r)
            need_w1[i] = min(b + 2, _LIMIT)
        elif op in (ONCE, HISTORICALLY):
            lag(r[C0], a, r)
            need_w1[i] = min(b - a + 2, _LIMIT)
        elif op in (PREV, SPREV):
            lag(r[C0], 1, r)
        elif op in (SINCE, TRIGGER):
            lag(r[C0], a, r)
            lag(r[C1], a, r)
            need_w1[i] = min(a + 2, _LIMIT)
            need_w2[i] = min(b - a + 2, _LIMIT)
        elif op in (UNTIL, RELEASE):
            lag(r[C0], 0, r)
            lag(r[C1], 0, r)
    return need_v, need_w1, need_w2


class Program:
    """``f`` compiled for the kernel; `feed` runs a chunk (channels x samples)."""

    def __init__(self, f: Formula, dt: float, keep: int = 1) -> None:
        """``keep``: how many of the latest samples to keep (`recent`)."""
        self.channels = tuple(sorted(formula_channels(f)))
        self._where = {c: i for i, c in enumerate(self.channels)}
        code = _Compiler(self._where, dt)
        root = fold(f, code.node)
        rows = code.rows
        if root != len(rows) - 1:  # the root shared with a sub-formula: cannot happen
            raise AssertionError("the root must be the last node")  # pragma: no cover
        n = len(rows)
        self.texts = code.texts
        self._depth = code.depth
        self.nodes = np.array(rows, dtype=np.int64).reshape(n, NCOL)
        self.kids = np.array(code.kids or [0], dtype=np.int64)
        self.eops = np.array(code.eops or [0], dtype=np.int64)
        self.eargs = np.array(code.eargs or [0], dtype=np.int64)
        self.econst = np.array(code.consts or [0.0], dtype=np.float64)
        self._stack1 = np.empty((self._depth + 1, 1))
        self.delay = int(self.nodes[-1, D])
        self._need = _ring_needs(rows, code.kids)
        self.nvals = np.zeros(n, dtype=np.int64)
        self.ws = np.zeros((n, 4), dtype=np.int64)  # wedge head / tail counters
        is_trigger = self.nodes[:, OP] == TRIGGER
        self.sstate = np.where(is_trigger, math.inf, -math.inf)  # unbounded since
        self.received = 0
        self._caps = ([0] * n, [0] * n, [0] * n)
        self.buf = np.zeros(0)
        self.widx = np.zeros(0, dtype=np.int64)
        self.wval = np.zeros(0)
        self._keep = min(max(int(keep), 1), _LIMIT)
        self.ring = np.zeros((len(self.channels), 0))
        self._room = -1  # samples the buffers hold room for
        self._chunk = 1  # the longest chunk the rings hold room for
        self._pv1 = np.empty((n, 1))  # scratch of one-sample updates
        self._out1 = np.empty(1)
        self.x1 = np.zeros((len(self.channels), 1))  # the one sample of `feed1`
        self._grow(16, 1)

    def recent(self, count: int) -> dict[str, np.ndarray]:
        """The last ``count`` samples of each channel (at most `keep`), oldest first."""
        cap = self.ring.shape[1]
        count = min(count, self.received, cap)
        idx = np.arange(self.received - count, self.received) % max(cap, 1)
        return {c: self.ring[i, idx] for i, c in enumerate(self.channels)}

    @property
    def memory(self) -> int:
        """Values held: each node's ring of recent values (those its parents still
        read) and the entries of its wedges."""
        rings = np.minimum(self.nvals, np.array(self._need[0], dtype=np.int64)).sum()
        wedges = (self.ws[:, 1] - self.ws[:, 0]).sum() + (self.ws[:, 3] - self.ws[:, 2]).sum()
        return int(rings + wedges)

    def _grow(self, total: int, chunk: int) -> None:
        """Re-lay the rings for ``total`` samples received in chunks of at most
        ``chunk``: a value ring holds its reads' lag plus a chunk (the kernel runs node
        by node over the chunk), a wedge its window, and neither more than the samples
        seen; capacities double, so re-laying is O(1) amortised."""
        old_caps = self._caps
        self._chunk = chunk
        full = ([min(need + chunk, _LIMIT) for need in self._need[0]], *self._need[1:])
        caps = tuple([_pow2(min(need, max(2 * old, total + 2, 4))) if need else 0
                      for need, old in zip(needs, olds, strict=True)]
                     for needs, olds in zip(full, old_caps, strict=True))
        nodes = self.nodes
        old_nodes = nodes.copy()
        voff = np.cumsum([0, *caps[0]])
        w1 = np.cumsum([0, *caps[1]])
        w2 = np.cumsum([0, *caps[2]]) + w1[-1]
        buf = np.zeros(int(voff[-1]))
        widx = np.zeros(int(w2[-1]), dtype=np.int64)
        wval = np.zeros(int(w2[-1]))
        for i in range(nodes.shape[0]):
            nodes[i, BOFF], nodes[i, CAP] = voff[i], caps[0][i]
            nodes[i, W1], nodes[i, W1CAP] = w1[i], max(caps[1][i], 1)
            nodes[i, W2], nodes[i, W2CAP] = w2[i], max(caps[2][i], 1)
            oc = old_caps[0][i]
            if oc:  # the last oc values, at their new places
                nv = int(self.nvals[i])
                ks = np.arange(max(0, nv - oc), nv)
                buf[voff[i] + ks % caps[0][i]] = self.buf[old_nodes[i, BOFF] + ks % oc]
            for slot, col, new_off, new_cap, old_cap in (
                    (0, W1, w1[i], caps[1][i], old_caps[1][i]),
                    (2, W2, w2[i], caps[2][i], old_caps[2][i])):
                if new_cap and old_cap:
                    ooff = old_nodes[i, col]
                    cnt = np.arange(int(self.ws[i, slot]), int(self.ws[i, slot + 1]))
                    widx[new_off + cnt % new_cap] = self.widx[ooff + cnt % old_cap]
                    wval[new_off + cnt % new_cap] = self.wval[ooff + cnt % old_cap]
        self.buf, self.widx, self.wval, self._caps = buf, widx, wval, caps
        old_ring = self.ring
        rcap = _pow2(min(self._keep, max(2 * old_ring.shape[1], total + 2, 4)))
        ring = np.zeros((len(self.channels), rcap))
        if old_ring.shape[1]:
            ks = np.arange(max(0, self.received - old_ring.shape[1]), self.received)
            ring[:, ks % rcap] = old_ring[:, ks % old_ring.shape[1]]
        self.ring = ring
        # samples received up to which every ring still has room (full ones always do)
        self._room = min((c - 2 for cs, needs in zip(caps, full, strict=True)
                          for c, need in zip(cs, needs, strict=True) if c < need),
                         default=_LIMIT)
        if rcap < self._keep:  # (a power of two at least keep is enough)
            self._room = min(self._room, rcap - 2)
        self._bind()

    def feed(self, X: np.ndarray) -> np.ndarray:
        """Run the chunk ``X`` (channels in `channels` order x samples, finite): the
        root's new values, in sample order. A predicate that is not finite raises
        `EvaluationError` before any state changes."""
        m = X.shape[1]
        if m == 1:
            self.x1[:, 0] = X[:, 0]
            return self._out1[:self.feed1()].copy()
        if self.received + m > self._room or m > self._chunk:  # a new layout, same state
            self._grow(self.received + m, max(m, self._chunk))
        pv, out, stack = (np.empty((self.nodes.shape[0], m)), np.empty(m),
                          np.empty((self._depth + 1, m)))
        count, node, j, division = self._kernel().step(
            self.nodes, self.kids, self.eops, self.eargs, self.econst, stack, X, pv,
            self.received, self.buf, self.nvals, self.widx, self.wval, self.ws, self.sstate,
            out, self.ring)
        if node >= 0:
            raise self._error(X, node, j, division)
        self.received += m
        return out[:count]

    def feed1(self) -> int:
        """Run the one sample in `x1` (the monitor's fast path: no allocation, one
        kernel call): how many values came out, in ``_out1[:count]``."""
        if self.received + 1 > self._room:
            self._grow(self.received + 1, self._chunk)
        a = self._args1
        b = self._args2
        count, node, j, division = self._step(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7],
                                              self.received, b[0], b[1], b[2], b[3], b[4],
                                              b[5], b[6], b[7])
        if node >= 0:
            raise self._error(self.x1, node, j, division)
        self.received += 1
        return count

    def _kernel(self) -> Any:
        from . import monitor_program

        return monitor_program

    def _bind(self) -> None:
        """The kernel's arguments for one-sample updates (after each re-layout), and
        its compiled entry point for exactly their types: called directly, it skips the
        dispatcher's type resolution (a third of a one-sample update's kernel call)."""
        self._args1 = (self.nodes, self.kids, self.eops, self.eargs, self.econst,
                       self._stack1, self.x1, self._pv1)
        self._args2 = (self.buf, self.nvals, self.widx, self.wval, self.ws, self.sstate,
                       self._out1, self.ring)
        global _ENTRY
        if _ENTRY is None:
            from numba import typeof

            step = self._kernel().step
            sig = tuple(typeof(a) for a in (*self._args1, 0, *self._args2))
            try:
                step.compile(sig)
                _ENTRY = step.overloads[sig].entry_point
            except Exception:  # pragma: no cover - a numba without overloads: dispatch
                _ENTRY = step
        self._step = _ENTRY

    def _error(self, X: np.ndarray, node: int, j: int, division: int) -> EvaluationError:
        sample = {c: float(X[i, j]) for i, c in enumerate(self.channels)}
        why = "a division by zero or overflow" if division else "it overflows float64"
        return EvaluationError(f"predicate {self.texts[node]!r} is not finite on the sample "
                               f"{sample} (sample {self.received + j}: {why})")


def build(f: Formula, dt: float, keep: int = 1) -> Program:
    """The compiled program of ``f``, keeping the last ``keep`` samples."""
    return Program(f, dt, keep)
