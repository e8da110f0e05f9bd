"""Space robustness online for N episodes at once: one compiled program, N states.

Reinforcement learning runs 64-1024 copies of an environment in lock step, each in its
own episode. `streaming.Program` keeps one episode's state (value rings and wedges);
this keeps N, as the columns of one set of arrays, and runs one kernel call per step
for all of them (`lockstep_program.step_lockstep`): predicates over the N samples at
once, then each node as one loop over the episodes. The node table is
`streaming.Program`'s (one compiler), so each episode's values are the offline
signal's floats, bit for bit, as the one-episode monitor's are.

Layout: rows are global steps (of the whole vector), columns episodes; episode e's
sample k is global step ``start[e] + k``, so a reset is a few numbers and every
episode's values at a step sit in one row. Every ring has its full size from the start
(the reads' lag plus the window they scan), so memory is fixed at build time:
`memory_bytes`, refused above `MAX_BYTES` (a horizon of a million samples over a
thousand episodes is gigabytes; use one `Monitor` per episode there).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...errors import EvaluationError
from ...stl.ast import Formula, fold
from ...stl.transforms import channels as formula_channels
from .streaming import (
    _LIMIT,
    ALWAYS,
    AND,
    BOFF,
    C0,
    C1,
    CAP,
    EVENTUALLY,
    HISTORICALLY,
    KOFF,
    NCOL,
    NK,
    NOT,
    ONCE,
    OP,
    OR,
    PREV,
    RELEASE,
    SINCE,
    SPREV,
    TRIGGER,
    UNTIL,
    W1,
    W1CAP,
    W2,
    W2CAP,
    A,
    B,
    D,
    _Compiler,
    _pow2,
)

__all__ = ["VectorProgram", "MAX_BYTES"]

MAX_BYTES = 2**31  # 2 GiB of state: beyond it a build is refused, with the numbers


def _needs(nodes: list[list[int]], kids: list[int]) -> list[int]:
    """Each node's value ring: from its newest value back to the oldest a parent
    still reads. A parent of delay ``d`` reads, at global step g, ``span`` values
    ending at index ``g - d - back``; the child's newest is ``g - d_child``."""
    need = [1] * len(nodes)

    def read(c: int, d: int, back: int, span: int) -> None:
        need[c] = max(need[c], d - int(nodes[c][D]) + back + span)

    for r in nodes:
        op, d, a, b = int(r[OP]), int(r[D]), int(r[A]), int(r[B])
        if op in (NOT, PREV, SPREV):
            read(int(r[C0]), d, 1 if op != NOT else 0, 1)
        elif op in (AND, OR):
            for c in kids[r[KOFF]:r[KOFF] + r[NK]]:
                read(int(c), d, 0, 1)
        elif op in (EVENTUALLY, ALWAYS):
            read(int(r[C0]), d, -b, b - a + 1)
        elif op in (ONCE, HISTORICALLY):
            read(int(r[C0]), d, a, b - a + 1)
        elif op in (SINCE, TRIGGER):
            read(int(r[C0]), d, a, 1)
            read(int(r[C1]), d, a, b - a + 1)
        elif op in (UNTIL, RELEASE):
            read(int(r[C0]), d, -b, b + 1)  # gk .. gk + b
            read(int(r[C1]), d, -b, b + 1)
    return need


def _windows(nodes: list[list[int]]) -> tuple[list[int], list[int], np.ndarray]:
    """Each node's window lengths (0: none) and the identity of each window's extreme
    (rows: window 1 of every node, then window 2)."""
    n = len(nodes)
    w1, w2 = [0] * n, [0] * n
    ident = np.zeros(2 * n)
    for i, r in enumerate(nodes):
        op, a, b = int(r[OP]), int(r[A]), int(r[B])
        if op in (EVENTUALLY, ALWAYS, ONCE, HISTORICALLY):
            w1[i] = b - a + 1
            ident[i] = math.inf if op in (ALWAYS, HISTORICALLY) else -math.inf
        elif op in (SINCE, TRIGGER):
            w1[i], w2[i] = a, b - a + 1
            ident[i] = math.inf if op == SINCE else -math.inf  # H[0, a) phi
            ident[n + i] = -ident[i]  # O[a, b] psi
    return w1, w2, ident


def _count(samples: int) -> str:
    if samples >= _LIMIT:  # (offsets are capped there: the true need is larger still)
        return "more than 2**62 samples"
    return f"{samples:,} sample{'s' if samples != 1 else ''}"


class VectorProgram:
    """``f`` compiled once, with the state of ``episodes`` episodes; `feed` runs
    one step (or ``m`` steps) of every episode in one kernel call."""

    def __init__(self, f: Formula, dt: float, episodes: int) -> None:
        self.channels = tuple(sorted(formula_channels(f)))
        code = _Compiler({c: i for i, c in enumerate(self.channels)}, dt)
        fold(f, code.node)
        n = len(code.rows)
        self.texts = code.texts
        self.episodes = N = int(episodes)
        rows = code.rows  # Python ints until the size is known to fit
        needs = _needs(rows, code.kids)
        caps = [_pow2(v) for v in needs]
        w1, w2, self._ident = _windows(rows)
        per_episode = 8 * (sum(caps) + sum(w1) + sum(w2) + 3 * n + 8)
        self.memory_bytes = per_episode * N
        if self.memory_bytes > MAX_BYTES:
            many = f"{N} episodes" if N != 1 else "one episode"
            raise EvaluationError(
                f"monitoring {many} of this formula at once needs "
                f"{self.memory_bytes / 2**30:,.1f} GiB of state ({per_episode:,} bytes an "
                f"episode: a node's values are kept for up to {_count(max(needs))}, "
                "what its parent's window reads, ahead or back); monitor fewer episodes "
                "at once, or each with its own Monitor (which grows its state with the "
                "samples seen)")
        nodes = np.array(rows, dtype=np.int64).reshape(n, NCOL)
        self.kids = np.array(code.kids or [0], dtype=np.int64)
        voff = np.cumsum([0, *caps])
        o1 = np.cumsum([0, *w1])
        o2 = np.cumsum([0, *w2]) + o1[-1]
        nodes[:, BOFF], nodes[:, CAP] = voff[:-1], caps
        nodes[:, W1], nodes[:, W1CAP] = o1[:-1], w1
        nodes[:, W2], nodes[:, W2CAP] = o2[:-1], w2
        self.nodes = nodes
        self.eops = np.array(code.eops or [0], dtype=np.int64)
        self.eargs = np.array(code.eargs or [0], dtype=np.int64)
        self.econst = np.array(code.consts or [0.0], dtype=np.float64)
        self._depth = code.depth
        self.delay = int(nodes[-1, D])
        self.vals = np.zeros((int(voff[-1]), N))
        self.P = np.repeat(self._ident[:, None], N, axis=1)
        owner = np.concatenate([np.repeat(np.arange(n), w1), n + np.repeat(np.arange(n), w2)])
        self._s_ident = self._ident[owner.astype(int)] if owner.size else np.zeros(0)
        self.S = np.repeat(self._s_ident[:, None], N, axis=1)
        self.sstate = np.zeros((n, N))  # (the first sample of an episode ignores it)
        self.g = 0  # global steps run
        self.start = np.zeros(N, dtype=np.int64)  # each episode's first global step
        self._row, self._tmp = np.empty(N), np.empty(N)
        self._scratch1 = (np.empty((n, N)), np.empty((self._depth + 1, N)))
        self._module: Any = None

    @property
    def received(self) -> np.ndarray:
        return self.g - self.start

    def reset(self, which: np.ndarray) -> None:
        """Start the episodes where ``which`` (a boolean mask of N) is true anew: their
        next sample is their sample 0, and nothing before it is in any window."""
        self.start[which] = self.g
        self.P[:, which] = self._ident[:, None]
        self.S[:, which] = self._s_ident[:, None]

    def feed(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``X``: channels x m x N (m samples of each episode, finite). Returns
        ``(values, got)``: ``values[e, :got[e]]`` episode e's new values, oldest first.
        A predicate that is not finite raises `EvaluationError` before any change."""
        C, m, N = X.shape
        flat = np.ascontiguousarray(X.reshape(C, m * N))
        if m == 1:  # one step: the predicates' scratch is kept (nothing of it is returned)
            pv, stack = self._scratch1
        else:
            pv = np.empty((self.nodes.shape[0], m * N))
            stack = np.empty((self._depth + 1, m * N))
        out = np.empty((N, m))
        got = np.zeros(N, dtype=np.int64)
        node, col, division = self._kernel().step_lockstep(
            self.nodes, self.kids, self.eops, self.eargs, self.econst, stack, flat, pv,
            self.g, self.start, self.vals, self.P, self.S, self.sstate, out, got,
            self._row, self._tmp)
        if node >= 0:
            j, e = divmod(int(col), N)
            sample = {c: float(X[i, j, e]) for i, c in enumerate(self.channels)}
            why = "a division by zero or overflow" if division else "it overflows float64"
            raise EvaluationError(f"predicate {self.texts[node]!r} is not finite on episode "
                                  f"{e}'s sample {sample} (its sample "
                                  f"{int(self.g - self.start[e]) + j}: {why})")
        self.g += m
        return out, got

    def _kernel(self) -> Any:
        if self._module is None:  # numba is imported (and the kernel loaded) on first use
            from . import lockstep_program

            self._module = lockstep_program
        return self._module
