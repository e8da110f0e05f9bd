"""NEW robustness's evaluation routes: its n-ary AND, windowed AND and until, given
the metric's value function (`semantics.new`, where NEW's AND is defined).

Why routes at all: NEW's weights depend on the minimum of the whole window, so its
windows are not a monoid and the O(T) block scheme of `windows.py` does not apply.
The definition over every window (the guarded value function, ``exact`` below: the
route of torch, where autograd needs its guards, and of windows clipped at the trace
end) costs O(T w) at about twelve passes per element. On NumPy, for finite signals:

- windows that share their minimum share their weights' scale, so a run of them is
  served by running sums over the run's span, O(T + S w) for S runs of one window
  minimum (`_segmented_windows`; S is about T/14 on the benchmark's noisy paths);
- where the minimum changes at nearly every step (S ~ T) a dense route is cheaper and
  taken instead, O(T w), one exponential per element (the softmax shift cancels in
  the ratio, `_and_finite`);
- n-ary conjunctions are reduced along the first axis of an ``m x N`` stack.
Either way the window minimum comes from the O(T) sliding minimum and memory is
bounded by chunks, whatever T. The tuning constants below pick between the routes
and size the chunks; they change costs, never values beyond rounding.

Until is O(T b^2): each inner conjunction over [k, k+j) is its own windowed AND
(for few outputs, a value at one time, all of them at once: `_until_offsets_axis`). It
cannot take the shared loop (`base._until_loop`, which carries the inner AND as a
monoid state from one offset to the next and folds the outer OR pairwise): NEW's AND
over a window is not a combination of the AND of a shorter window and one sample,
and its OR is not associative (OR(a, OR(b, c)) != OR(a, b, c)), so that loop would
give other values; nor the O(T) recursion of `compiled.unbounded_until`, which rests
on min and max distributing over each other.

Checked against the plain definition (`stlopt.semantics.reference.NEW`), each route
forced, by tests/semantics/test_metrics.py.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..backend import chunked
from ..windows import pad_to, sliding_min, window_view

__all__ = ["and_list", "window_and", "until"]

# The metric's guarded AND over the last axis of ``X`` (``xp, X, nu -> value``): the
# definition the fast forms stand in for, and take where they do not apply.
Exact = Callable[[Any, Any, float], Any]

_BUDGET = 1 << 15  # elements of one chunk of stacked windows (batch x outputs x w)
_WINDOW_BUDGET = 1 << 17  # the same for `_full_windows_numpy` (fewer, larger calls)
_SEGMENT_BUDGET = 1 << 16  # samples per chunk of `_segmented_windows`
# Without the softmax shift the largest weight is exp(1 + nu): safe while w of them
# (w <= 2^31) still sum to a finite double.
_UNSHIFTED_MAX_NU = 600.0
# Passes per sample of each route (measured on NumPy): the segmented route touches each
# sample of a run's span about 15 times, the dense one each window element about 4.
_SEGMENT_COST, _DENSE_COST = 15, 4
_MIN_FAST_WINDOWS = 64  # fewer full windows than this: the guarded form directly


def and_list(xp: Any, xs: Sequence[Any], nu: float, exact: Exact) -> Any:
    """NEW's n-ary AND of ``xs`` (broadcast against each other)."""
    if len(xs) == 1:
        return xs[0]
    fast = _and_list_numpy(xs, nu, exact)
    if fast is not None:
        return fast
    return exact(xp, xp.stack(list(xp.broadcast_arrays(*xs)), axis=-1), nu)


def window_and(xp: Any, x: Any, w: int, n: int, nu: float, exact: Exact) -> Any:
    """Windowed AND: output ``i`` over ``x[..., i : i + w]``; positions past the end
    are +inf, which NEW's AND ignores."""
    if w <= 1:
        return pad_to(xp, x, n, math.inf)
    full = x.shape[-1] - w + 1  # outputs whose window lies inside the signal
    if (isinstance(x, np.ndarray) and nu <= _UNSHIFTED_MAX_NU
            and min(n, full) >= _MIN_FAST_WINDOWS and np.isfinite(x).all()):
        rows = x.reshape(-1, x.shape[-1])
        head = np.stack([_full_windows_numpy(row, w, nu, exact)[:n] for row in rows])
        head = head.reshape(*x.shape[:-1], head.shape[-1])
        if n <= full:
            return head
        tail = window_and(xp, x[..., full:], w, n - full, nu, exact)
        return np.concatenate([head, tail], axis=-1)
    view = window_view(xp, x, w, n, math.inf)  # ... x n x w
    batch = max(1, math.prod(x.shape[:-1]))
    chunk = max(1, _BUDGET // (w * batch))
    if n <= chunk:
        return exact(xp, view, nu)
    pieces = [exact(xp, view[..., i : i + chunk, :], nu) for i in range(0, n, chunk)]
    return xp.concat(pieces, axis=-1)


def until(xp: Any, left: Any, right: Any, a: int, b: int, n: int, nu: float,
          exact: Exact) -> Any:
    """``left U[a, b] right`` as `Semantics.until` specifies it: the n-ary OR over the
    offsets j of AND(right, windowed AND of ``left`` over j samples), the OR taken as
    ``-AND(-terms)`` (docs/semantics.md section 5.7). Few outputs take
    `_until_offsets_axis` (the same values up to rounding), the rest the loop over
    the offsets, `_until_offsets_loop` (the definition that one is tested against)."""
    fast = _until_offsets_axis(left, right, a, b, n, nu, exact)
    if fast is not None:
        return fast
    return _until_offsets_loop(xp, left, right, a, b, n, nu, exact)


# Until with the offsets as an axis (`_until_offsets_axis`) up to this many elements
# of the inner ANDs' windows, outputs x offsets x samples (n b^2 for n outputs and b
# offsets: b = 1000 at n = 1, the optimiser's value at one time), built and reduced in
# blocks of offsets of at most `_UNTIL_BLOCK` elements (half a MB, which the guarded
# AND's dozen temporaries multiply to a few MB).
_UNTIL_AXIS_MAX = 1 << 21
_UNTIL_BLOCK = 1 << 16


def _until_offsets_axis(left: Any, right: Any, a: int, b: int, n: int, nu: float,
                        exact: Exact) -> np.ndarray | None:
    """`until` with the offsets as an axis: the loop's terms, in the loop's order.

    NumPy only, no NaN, ``nu <= _UNSHIFTED_MAX_NU``, ``n * W^2`` (``W`` the longest
    inner window) within `_UNTIL_AXIS_MAX`; else None (the loop). With ``K`` the offsets that reach
    ``right`` for output 0 (the loop stops at the first that does not):

    - the inner ANDs over ``left[i .. i + j - 1]``, every offset j at once: the
      triangular matrix of output i's windows, row j the first j samples and +inf
      (which NEW's AND ignores, and the loop's windows past the end of ``left`` hold
      too) beyond, reduced along its last axis in blocks of offsets of `_UNTIL_BLOCK`
      elements, each block as wide as its longest window (so about the triangle's
      half is built, not the square). Where ``left`` is finite, each row's minimum
      is a prefix minimum (one ``minimum.accumulate``) and the unguarded form
      `_and_finite` reduces the rows, +inf as the stand-in 1e300 whose weight is
      exactly 0 (as in `_and_stacked`): 2.5 times faster than ``exact``, the guarded
      form, which takes the rows otherwise (infinite values in ``left``);
    - the terms, the binary AND(right, inner) over all offsets in one `and_list`;
    - the outer OR over the offsets axis as ``-AND(-terms)`` in one reduction
      (`_and_stacked`), a term whose offset lies past the end of ``right`` for its
      output -inf, as the loop pads it.

    Rounding differs from the loop's only in the inner ANDs (a row here holds
    trailing +inf, weight 0, and may take the unguarded form where the loop's few
    windows take the guarded one; tests/semantics/test_until_vectorised.py: relative
    and absolute 1e-12 against `_until_offsets_loop`, ~1e-15 seen)."""
    if (not (isinstance(left, np.ndarray) and isinstance(right, np.ndarray)) or n < 1
            or nu > _UNSHIFTED_MAX_NU):  # (`_and_stacked`'s range)
        return None
    valid_right = right.shape[-1]
    K = min(b - a + 1, valid_right)  # offsets a .. a + K - 1
    width = a + K - 1  # the longest inner window
    shape = np.broadcast_shapes(left.shape[:-1], right.shape[:-1])
    batch = math.prod(shape)
    if K < 1 or batch * n * max(width, 1) ** 2 > _UNTIL_AXIS_MAX:
        return None
    if np.isnan(left).any() or np.isnan(right).any():
        return None  # the loop's NaN, which the evaluator reports
    first = max(a, 1)  # offsets first .. a + K - 1 have an inner AND over j samples
    if first > width:  # offset 0 alone (a = 0, K = 1): psi itself, as the loop gives it
        return pad_to(np, right, n, -math.inf).copy()
    R = window_view(np, right, n, K, 0.0)  # ... x K x n, row k = right[k : k + n]
    terms = []
    if a == 0:
        terms.append(np.broadcast_to(R[..., :1, :], (*shape, 1, n)))  # offset 0: psi alone
    inner = _inner_ands(left, first, width, n, nu, exact)  # ... x offsets x n
    r = R[..., K - (width + 1 - first) :, :]
    rb, ib = np.broadcast_arrays(r, inner)
    terms.append(np.broadcast_to(and_list(np, [np.ascontiguousarray(rb),
                                               np.ascontiguousarray(ib)], nu, exact),
                                 (*shape, *ib.shape[-2:])))
    term = terms[0] if len(terms) == 1 else np.concatenate(terms, axis=-2)  # ... x K x n
    outside = (np.arange(K)[:, None] + np.arange(n)[None, :]) >= valid_right
    neg = np.where(outside, math.inf, -term)  # the loop's -inf padding, negated
    stacked = np.moveaxis(neg, -2, 0).reshape(K, -1)  # K x (batch n)
    return -_and_stacked(stacked, nu, exact).reshape(*shape, n)


def _inner_ands(left: np.ndarray, first: int, width: int, n: int, nu: float,
                exact: Exact) -> np.ndarray:
    """The inner ANDs of `_until_offsets_axis` (its docstring): output i's windows
    ``left[i .. i + j - 1]`` for offsets ``j = first .. width``, ``... x offsets x n``."""
    V = window_view(np, left, width, n, math.inf)  # ... x n x width, +inf past the end
    lbatch = math.prod(left.shape[:-1])
    step = max(1, _UNTIL_BLOCK // (lbatch * n * width))
    # finite ``left``: the minimum of each window is a prefix minimum, and the
    # unguarded form (`_and_finite`, one exponential per element) serves the rows,
    # +inf as a huge finite stand-in of weight exactly 0 (as `_and_stacked`)
    finite = bool(np.isfinite(left).all())
    if finite:
        prefix_min = np.minimum.accumulate(V, axis=-1)  # +inf: no sample of left
        V = np.where(np.isposinf(V), 1e300, V)
    blocks = []
    for j0 in range(first, width + 1, step):
        j1 = min(width + 1, j0 + step)  # offsets j0 .. j1 - 1, windows up to j1 - 1
        w = j1 - 1
        keep = np.arange(w)[None, :] < np.arange(j0, j1)[:, None]  # (j1 - j0) x w
        if not finite:
            X = np.where(keep, V[..., :, None, :w], math.inf)  # ... x n x offsets x w
            blocks.append(exact(np, X, nu))  # ... x n x offsets
            continue
        X = np.where(keep, V[..., :, None, :w], 1e300).reshape(-1, w)
        r = prefix_min[..., j0 - 1 : j1 - 1]  # ... x n x offsets
        empty = np.isposinf(r).reshape(-1)
        rf = np.where(empty, 1.0, r.reshape(-1))[:, None]
        X[empty] = 1.0
        with np.errstate(over="ignore", under="ignore"):
            value = _and_finite(X, rf, nu, 1, exact)
        value[empty] = math.inf
        blocks.append(value.reshape(r.shape))
    return np.swapaxes(np.concatenate(blocks, axis=-1), -1, -2)


def _until_offsets_loop(xp: Any, left: Any, right: Any, a: int, b: int, n: int, nu: float,
                        exact: Exact) -> Any:
    """`until` as a loop over the offsets: O(n b^2) in b calls of `window_and`."""
    terms = []
    valid_right = right.shape[-1]
    for j in range(a, b + 1):
        k = j - a
        count = max(0, min(n, valid_right - k))
        if count == 0:
            break
        r = right[..., k : k + count]
        if j == 0:
            term = r
        else:
            inner = window_and(xp, left, j, count, nu, exact)
            term = and_list(xp, [r, inner], nu, exact)
        terms.append(pad_to(xp, term, n, -math.inf))
    if not terms:
        return xp.full((*right.shape[:-1], n), -math.inf, dtype=right.dtype)
    return -and_list(xp, [-t for t in terms], nu, exact)


def _and_finite(X: np.ndarray, r: np.ndarray, nu: float, axis: int, exact: Exact) -> np.ndarray:
    """NEW's AND of a finite 2-D ``X`` along ``axis`` (0 or 1), given its minimum ``r``
    (keepdims shape), for ``nu <= _UNSHIFTED_MAX_NU``, on NumPy only.

    The weights ``exp(nu (x / r - 1))`` (r < 0) and ``exp(-nu (x / r - 1))`` (r > 0)
    share the factor ``exp(-+nu)`` within a reduction, which cancels in the ratio:
    one multiply and one exponential per element, and no guard for autograd. About
    three times fewer passes than the guarded form."""
    neg = r < 0
    all_neg, no_neg = bool(neg.all()), not neg.any()
    safe = np.where(r == 0, 1.0, r)
    with np.errstate(over="ignore"):
        scale = np.where(neg, nu, -nu) / safe
    if not np.isfinite(scale).all():  # a subnormal minimum: nu / r overflows
        return exact(np, X if axis == 1 else X.T, nu)
    E = X * scale
    np.exp(E, out=E)  # <= exp(nu) (r < 0), <= exp(-nu) (r > 0)
    dot = "ij,ij->i" if axis == 1 else "ij,ij->j"
    den = E.sum(axis=axis)
    if nu == 1.0:  # exp((1 + nu) x / r) = E^2
        num = (np.einsum(dot, E, E) if all_neg else np.einsum(dot, X, E) if no_neg
               else np.einsum(dot, np.where(neg, E, X), E))
    else:
        # exp((1 + nu) x / r) <= exp(1 + nu) where r < 0; 1 elsewhere (not used)
        num = (np.einsum(dot, X, E) if no_neg
               else np.exp(X * (np.where(neg, 1.0 + nu, 0.0) / safe)).sum(axis))
        if not all_neg and not no_neg:
            num = np.where(np.squeeze(neg, axis=axis), num, np.einsum(dot, X, E))
    rr = np.squeeze(r, axis=axis)
    value = np.where(rr < 0, rr * num / (den * math.e), num / den)
    value[rr == 0] = 0.0
    return value


def _full_windows_numpy(x: np.ndarray, w: int, nu: float, exact: Exact) -> np.ndarray:
    """AND over every full window ``x[k : k + w]`` of a finite 1-D signal. The window
    minimum comes from the O(T) sliding minimum; then whichever of two routes costs
    less: `_segmented_windows` (windows that share their minimum share their weights'
    scale, so running sums serve a whole run of them) or dense chunks of
    `_WINDOW_BUDGET` elements cut at the sign changes of the minimum."""
    n = x.shape[-1] - w + 1
    r = sliding_min(np, x, w, n)
    starts = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])  # runs of one minimum
    lengths = np.diff(np.r_[starts, n])
    live = r[starts] != 0
    union = int((lengths[live] + w - 1).sum())  # samples the running sums visit
    if _SEGMENT_COST * union < _DENSE_COST * int(lengths[live].sum()) * w:
        with np.errstate(over="ignore", divide="ignore"):
            finite = np.isfinite(1.0 / r[starts[live]]).all()
        if finite:
            return _segmented_windows(x, r, w, nu, starts[live], lengths[live])
    out = np.zeros(n)
    cuts = [0, *(np.flatnonzero(np.diff(np.sign(r))) + 1).tolist(), n]
    X = np.lib.stride_tricks.sliding_window_view(x, w)
    rows = max(1, _WINDOW_BUDGET // w)
    for a, b in itertools.pairwise(cuts):
        if r[a] == 0:
            continue  # r_min = 0: the AND is 0
        for k0 in range(a, b, rows):
            k1 = min(b, k0 + rows)
            out[k0:k1] = _and_finite(X[k0:k1], r[k0:k1, None], nu, 1, exact)
    return out


def _segmented_windows(x: np.ndarray, r: np.ndarray, w: int, nu: float, starts: np.ndarray,
                       lengths: np.ndarray) -> np.ndarray:
    """The AND over windows grouped in runs that share their minimum ``r`` (nonzero).

    In ``q = x / r`` the weights are ``exp(nu (q - 1))`` (r < 0) and ``exp(-nu (q -
    1))`` (r > 0), every one <= 1 and the minimum's exactly 1, the same scale for the
    whole run: each window's sums are differences of running sums over the run's span
    (its windows' union), O(run length + w) per run instead of O(run length * w). The
    spans of many runs are processed together in chunks of `_SEGMENT_BUDGET` samples;
    every term of a chunk's running sums is <= 1 (<= 1 / nu for the numerator where r
    > 0) while each window's sum is >= 1, so the differences lose at most ~ budget *
    eps relative to the value."""
    n = r.shape[0]
    out = np.zeros(n)
    piece = max(1, _SEGMENT_BUDGET - w + 1)  # rows of one run in one chunk
    reps = -(-lengths // piece)
    sub = np.arange(int(reps.sum())) - np.repeat(np.cumsum(reps) - reps, reps)
    a_all = np.repeat(starts, reps) + sub * piece  # runs cut to fit a chunk
    L_all = np.minimum(np.repeat(starts + lengths, reps) - a_all, piece)
    U_all = L_all + w - 1
    chunk = (np.cumsum(U_all) - U_all) // _SEGMENT_BUDGET
    bounds = np.flatnonzero(np.r_[True, chunk[1:] != chunk[:-1], True])
    for c0, c1 in itertools.pairwise(bounds.tolist()):
        a, L, U = a_all[c0:c1], L_all[c0:c1], U_all[c0:c1]
        ra = r[a]
        off = np.cumsum(U) - U
        idx = np.repeat(a - off, U) + np.arange(int(U.sum()))
        q = x[idx] * np.repeat(1.0 / ra, U)
        neg = np.repeat(ra < 0, U)
        d = q - 1.0
        E = np.exp(d * np.where(neg, nu, -nu))
        # exp((1 + nu)(q - 1)) = E^2 where r < 0 and nu = 1
        F = (E * np.where(neg, E, q) if nu == 1.0
             else np.where(neg, np.exp((1.0 + nu) * d), q * E))
        CE = np.concatenate([[0.0], np.cumsum(E)])
        CF = np.concatenate([[0.0], np.cumsum(F)])
        row = np.arange(int(L.sum())) - np.repeat(np.cumsum(L) - L, L)
        pos = np.repeat(off, L) + row
        k = np.repeat(a, L) + row
        out[k] = np.repeat(ra, L) * (CF[pos + w] - CF[pos]) / (CE[pos + w] - CE[pos])
    return out


def _and_list_numpy(xs: Sequence[Any], nu: float, exact: Exact) -> np.ndarray | None:
    """n-ary AND of NumPy arrays: each chunk of columns stacked ``m x N`` and reduced
    along its first axis (a reduction along a short last axis costs ten times more).
    None where `_and_finite` does not apply."""
    if nu > _UNSHIFTED_MAX_NU or not all(isinstance(x, np.ndarray) for x in xs):
        return None

    def conj(*cols: np.ndarray) -> np.ndarray:
        return _and_stacked(np.stack(cols), nu, exact)

    return chunked(conj, [np.ascontiguousarray(p) for p in np.broadcast_arrays(*xs)])


def _and_stacked(X: np.ndarray, nu: float, exact: Exact) -> np.ndarray:
    """NEW's AND along the first axis of an ``m x N`` NumPy array (``nu <=
    _UNSHIFTED_MAX_NU``), infinities included."""
    r = X.min(axis=0, keepdims=True)
    if np.isfinite(X).all():
        return _and_finite(X, r, nu, 0, exact)
    # an infinite minimum is the value; a +inf among finite values has no weight,
    # which a huge finite stand-in also gets (exp underflows to exactly 0)
    bad = ~np.isfinite(r[0])
    Xf = np.where(np.isposinf(X), 1e300, X)
    Xf[:, bad], rf = 1.0, np.where(bad, 1.0, r)
    value = _and_finite(Xf, rf, nu, 0, exact)
    value[bad] = r[0, bad]
    return value
