"""Space robustness signals by the fused offline program: the evaluator's fast route for
``at="all"`` on NumPy float64 traces, and the chunked log evaluator's kernel.

The program is the streaming monitor's node table (`streaming._Compiler`, the one
compiler of formulas into rows) run by `offline_program.run` block by block, each
block's intermediate values in cache (that module's docstring says how). Its buffers
are sized here once per formula and block: a node's buffer holds the block plus what
the windows above it add (``hi_off - lo_off``), capped at the trace length.

The block is at least twice the formula's reach (horizon plus past), so that the
samples recomputed at each block's edges stay a fraction of those it emits.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ...errors import EvaluationError
from ...stl.ast import Formula, fold
from ...stl.transforms import channels as formula_channels
from .streaming import (
    ALWAYS,
    AND,
    BOFF,
    C0,
    C1,
    E_CONST,
    E_SUB,
    E_VAR,
    EVENTUALLY,
    EXPR0,
    EXPR1,
    HISTORICALLY,
    KOFF,
    NK,
    NOT,
    ONCE,
    OP,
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
    _Compiler,
)

__all__ = ["OfflineProgram", "BLOCK"]

BLOCK = 1 << 13  # outputs per block: a node's buffer is 64 KiB, a formula's a few hundred


def _offsets(rows: list[list[int]], kids: list[int]) -> tuple[list[int], list[int]]:
    """Each node's sample range relative to a block of outputs ``[bs, be)``, before
    clipping at the trace's ends: ``[bs + lo_off, be + hi_off)``, the hull over the
    parents that read it (`offline_program._ranges` with unclipped indices)."""
    n = len(rows)
    lo: list[int | None] = [None] * n
    hi: list[int | None] = [None] * n
    lo[-1] = hi[-1] = 0

    def ask(c: int, lo_c: int, hi_c: int) -> None:
        lo[c] = lo_c if lo[c] is None else min(lo[c], lo_c)
        hi[c] = hi_c if hi[c] is None else max(hi[c], hi_c)

    for i in range(n - 1, -1, -1):
        r, k0, h = rows[i], lo[i], hi[i]
        if k0 is None or h is None:  # pragma: no cover - every row is reached from the root
            continue
        op, a, b = r[OP], r[A], r[B]
        if op in (NOT,):
            ask(r[C0], k0, h)
        elif op in (AND, OR):
            for c in kids[r[KOFF]:r[KOFF] + r[NK]]:
                ask(c, k0, h)
        elif op in (EVENTUALLY, ALWAYS):
            ask(r[C0], k0 + a, h + b)
        elif op in (ONCE, HISTORICALLY):
            ask(r[C0], k0 - b, h - a)
        elif op in (PREV, SPREV):
            ask(r[C0], k0 - 1, h - 1)
        elif op in (UNTIL, RELEASE):
            ask(r[C0], k0, h + b)
            ask(r[C1], k0 + a, h + b)
        elif op in (SINCE, TRIGGER):
            ask(r[C0], k0 - b + 1, h)
            ask(r[C1], k0 - b, h - a)
    return [int(v or 0) for v in lo], [int(v or 0) for v in hi]


def _inline(rows: list[list[int]], kids: list[int], eops: list[int]) -> np.ndarray:
    """Predicates ``x - c`` (1) and ``c - x`` (2) that only and / or nodes read: their
    parents compute them from the channel as they meet them (one pass, no buffer)."""
    out = np.zeros(len(rows), dtype=np.int64)
    for i, r in enumerate(rows):
        e0 = r[EXPR0]
        if r[OP] == PRED and r[EXPR1] - e0 == 3 and eops[e0 + 2] == E_SUB:
            pair = (eops[e0], eops[e0 + 1])
            out[i] = 1 if pair == (E_VAR, E_CONST) else 2 if pair == (E_CONST, E_VAR) else 0
    out[-1] = 0  # the root has no parent to compute it
    for r in rows:
        if r[OP] in (UNTIL, RELEASE, SINCE, TRIGGER):
            out[r[C0]] = out[r[C1]] = 0
        elif r[OP] not in (PRED, AND, OR):
            out[r[C0]] = 0
    return out


class OfflineProgram:
    """``f`` at step ``dt`` compiled for the offline kernel; `signal` runs it."""

    def __init__(self, f: Formula, dt: float) -> None:
        self.channels = tuple(sorted(formula_channels(f)))
        code = _Compiler({c: i for i, c in enumerate(self.channels)}, dt)
        fold(f, code.node)
        self.texts = code.texts
        self.nodes = np.array(code.rows, dtype=np.int64).reshape(len(code.rows), -1)
        self.kids = np.array(code.kids or [0], dtype=np.int64)
        self.eops = np.array(code.eops or [0], dtype=np.int64)
        self.eargs = np.array(code.eargs or [0], dtype=np.int64)
        self.econst = np.array(code.consts or [0.0], dtype=np.float64)
        self._depth = code.depth
        self.inline = _inline(code.rows, code.kids, code.eops)
        self.lo_off, self.hi_off = _offsets(code.rows, code.kids)
        self.reach = max(h - lo for lo, h in zip(self.lo_off, self.hi_off, strict=True))
        self.future = max(self.hi_off)  # samples read after an output (the horizon)
        self.past = max(-min(self.lo_off), 0)  # and before it
        self._last: tuple[tuple[int, int], tuple[np.ndarray, ...]] | None = None

    def _layout(self, T: int, block: int) -> tuple[np.ndarray, ...]:
        """The node table with each node's buffer offset, and the buffers, for traces of
        ``T`` samples in blocks of ``block``: the last one kept (a monitor's `held` asks
        for the same layout at every step)."""
        if self._last is not None and self._last[0] == (T, block):
            return self._last[1]
        nodes = self.nodes.copy()
        caps = self._caps(T, block)
        nodes[:, BOFF] = np.cumsum([0, *caps[:-1]])
        width = max(caps)
        n = len(caps)
        layout = (nodes, np.empty(int(sum(caps))), np.empty((self._depth + 1, width)),
                  np.empty(width), np.empty(width), np.empty(n, dtype=np.int64),
                  np.empty(n, dtype=np.int64))
        self._last = ((T, block), layout)
        return layout

    def _caps(self, T: int, block: int) -> list[int]:
        """Each node's buffer: the block and what the windows above it add, at most T."""
        return [min(block + h - lo, T) for lo, h in zip(self.lo_off, self.hi_off, strict=True)]

    def buffer_bytes(self, T: int, block: int | None = None) -> int:
        """The bytes `signal` allocates for its buffers on a trace of ``T`` samples (the
        nodes' buffers, the expression stack and two scratch rows: `_layout`'s)."""
        caps = self._caps(T, self.block_for(T) if block is None else block)
        return 8 * (sum(caps) + (self._depth + 3) * max(caps))

    def block_for(self, T: int) -> int:
        return int(min(max(BLOCK, 2 * self.reach), max(T, 1)))

    def signal(self, columns: Sequence[np.ndarray], T: int, *, base: int = 0, start: int = 0,
               stop: int | None = None, block: int | None = None) -> np.ndarray:
        """The space robustness at samples ``[start, stop)`` of a trace of ``T``
        samples whose channel ``c`` (in `channels` order) is ``columns[c]``, holding
        samples ``base ..`` (at least ``start - past .. stop + future``, clipped to the
        trace). A predicate that is not finite raises `EvaluationError`."""
        from . import offline_program

        stop = T if stop is None else stop
        block = self.block_for(T) if block is None else block
        nodes, buf, stack, g, u, lo, hi = self._layout(T, block)
        out = np.empty(max(stop - start, 0))
        X = _columns(columns)
        node, j, division = offline_program.run(
            nodes, self.kids, self.inline, self.eops, self.eargs, self.econst, X, base, T,
            start, stop, block, buf, stack, g, u, lo, hi, out)
        if node >= 0:
            sample = {c: float(X[i][j - base]) for i, c in enumerate(self.channels)}
            why = "division by zero?" if division else "it overflows float64"
            raise EvaluationError(f"predicate {self.texts[node]!r} is not finite on the trace "
                                  f"({why}; sample {j}: {sample})")
        return out


def _columns(columns: Sequence[np.ndarray]) -> np.ndarray | tuple[np.ndarray, ...]:
    """The channels as the kernel reads them (``X[c]`` a 1-D array): one 2-D array where
    copying them costs little (one compiled kernel whatever the number of channels), a
    tuple of views for one channel or where copying would cost (numba compiles a kernel
    per tuple length, once, and caches it on disk)."""
    if not columns:
        return np.zeros((1, 0))
    if len(columns) > 1 and sum(c.shape[0] for c in columns) <= _STACK_MAX:
        return np.ascontiguousarray(np.stack([np.asarray(c, dtype=np.float64)
                                              for c in columns]))
    return tuple(_readonly(c) for c in columns)


_STACK_MAX = 1 << 20  # samples: an 8 MB copy at most


def _readonly(c: np.ndarray) -> np.ndarray:
    """A contiguous float64 view that numba types alike whatever the column was (a
    broadcast or memory-mapped column is read-only: one tuple type for all)."""
    v = np.ascontiguousarray(c, dtype=np.float64).view(np.ndarray)
    v.flags.writeable = False
    return v

