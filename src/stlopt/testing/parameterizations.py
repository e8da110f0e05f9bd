"""`check_parameterization`: the contracts every parameterisation kind is held to.

A kind is checked as a task would use it: built from its entry's ``example`` table (or a
given one, or a `Task`'s own parameterisation) over the parameters it reads, each in
its bounds (default [0.5, 1.5]), at the box's corners and seeded points inside.

- ``round_trip``: its canonical form (``describe()``, part of a run's identity) names
  its kind and builds, through the entry's ``from_table``, a parameterisation with the
  same canonical form and the same outputs.
- ``names``: ``check`` accepts the parameters it reads, and refuses one missing and one
  it does not read (a task file's typo is an error, not a silently unused parameter).
- ``bounds``: parameters in their bounds give a finite input of the shape the entry's
  ``feeds`` promises: a `WaypointPlan` along the kind's axes with durations > 0 for
  ``"waypoints"``, one value per `outputs` name for ``"parameters"``.
- ``batch``: an N x P batch of parameter vectors gives each vector's input.
- ``reads_all``: changing any one parameter changes the input (every parameter read).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from ..tasks.parameterization import (
    PARAMETERIZATIONS,
    Parameterization,
    ParameterizationError,
    ParameterizationInfo,
    WaypointPlan,
)
from ._contract import Report, fail, max_diff, run_suite

__all__ = ["check_parameterization", "PARAMETERIZATION_CHECKS"]

BOUNDS = (0.5, 1.5)


class _Kind:
    def __init__(self, info: ParameterizationInfo, p: Parameterization, names: Sequence[str],
                 lower: np.ndarray, upper: np.ndarray, seed: int) -> None:
        self.info, self.p, self.names = info, p, tuple(names)
        self.lower, self.upper = lower, upper
        rng = np.random.default_rng(seed)
        d = len(names)
        corners = np.array([lower, upper, np.where(np.arange(d) % 2, lower, upper)])
        inside = lower + rng.uniform(size=(4, d)) * (upper - lower)
        self.P = np.vstack([corners, inside])

    def out(self, params: np.ndarray, p: Parameterization | None = None) -> Any:
        try:
            return (p or self.p)(params, self.names)
        except Exception as exc:
            raise fail(f"at parameters {np.round(params, 4).tolist()}: {type(exc).__name__}: "
                       f"{exc}") from None


def _arrays(x: Any) -> dict[str, np.ndarray]:
    """An input's arrays by field (a WaypointPlan, another dataclass, or one array)."""
    if dataclasses.is_dataclass(x):
        return {f.name: np.asarray(getattr(x, f.name), dtype=float)
                for f in dataclasses.fields(x) if f.name != "axes"}
    return {"": np.asarray(x, dtype=float)}


def _same(a: Any, b: Any, what: str, rtol: float = 0.0) -> None:
    fa, fb = _arrays(a), _arrays(b)
    if set(fa) != set(fb):
        raise fail(f"{what}: fields {sorted(fa)} vs {sorted(fb)}")
    for k in fa:
        if fa[k].shape != fb[k].shape:
            raise fail(f"{what}: {k or 'the input'} has shape {fa[k].shape} vs {fb[k].shape}")
        d, i = max_diff(fa[k], fb[k])
        if d > rtol * max(1.0, float(np.max(np.abs(fb[k]), initial=0.0))):
            raise fail(f"{what}: {k or 'the input'} differs by {d:.3g} at entry {i}")


def _round_trip(k: _Kind) -> None:
    desc = k.p.describe()
    if desc.get("kind") != k.info.name:
        raise fail(f"describe() gives kind {desc.get('kind')!r}, the entry is "
                   f"{k.info.name!r}: {desc}")
    table = {key: v for key, v in desc.items() if key != "kind" and v is not None}
    try:
        again = k.info.from_table(table, k.names)
    except ParameterizationError as exc:
        raise fail(f"its canonical form {desc} does not build it again: {exc}") from None
    if again.describe() != desc:
        raise fail(f"built from its canonical form {desc}, it describes itself as "
                   f"{again.describe()}")
    for params in k.P:
        _same(k.out(params, again), k.out(params), "the rebuilt parameterisation's input")


def _names(k: _Kind) -> None:
    try:
        k.p.check(k.names)
    except ParameterizationError as exc:
        raise fail(f"check() refuses the parameters it reads ({', '.join(k.names)}): "
                   f"{exc}") from None
    if k.names:
        try:
            k.p.check(k.names[1:])
        except ParameterizationError:
            pass
        else:
            raise fail(f"check() accepts the parameters without {k.names[0]!r}, which it reads")
    try:
        k.p.check((*k.names, "not_read_"))
    except ParameterizationError:
        pass
    else:
        raise fail("check() accepts a parameter 'not_read_' that it does not read")


def _bounds(k: _Kind) -> None:
    for params in k.P:
        x = k.out(params)
        for field, arr in _arrays(x).items():
            if not np.all(np.isfinite(arr)):
                raise fail(f"at parameters {params.round(4).tolist()} in their bounds, "
                           f"{field or 'the input'} is not finite: {arr.tolist()}")
        if k.info.feeds == "waypoints":
            if not isinstance(x, WaypointPlan):
                raise fail(f"the entry feeds waypoints, but the input is a "
                           f"{type(x).__name__}, not a WaypointPlan")
            axes = tuple(getattr(k.p, "axes", x.axes))
            if tuple(x.axes) != axes or x.points.shape != (x.segments, len(axes)) \
                    or np.shape(x.durations) != (x.segments,):
                raise fail(f"the plan's axes {x.axes} / points {x.points.shape} / durations "
                           f"{np.shape(x.durations)} do not fit {x.segments} segments along "
                           f"{axes}")
            if not np.all(np.asarray(x.durations) > 0):
                raise fail(f"at parameters {params.round(4).tolist()} in their bounds, a "
                           f"segment's duration is not > 0: {np.asarray(x.durations).tolist()}")
        else:
            want = len(k.p.outputs(k.names))
            if np.shape(x) != (want,):
                raise fail(f"the entry feeds parameters: the input has shape {np.shape(x)}, "
                           f"outputs() names {want}")


def _batch(k: _Kind) -> None:
    both = k.out(k.P)
    for i, params in enumerate(k.P):
        row = both.row(i) if isinstance(both, WaypointPlan) else np.asarray(both)[i]
        _same(row, k.out(params), f"row {i} of a batch of {len(k.P)} against the vector alone",
              rtol=1e-15)


def _reads_all(k: _Kind) -> None:
    base = k.P[3]
    for j, n in enumerate(k.names):
        moved = base.copy()
        moved[j] = k.lower[j] if base[j] != k.lower[j] else k.upper[j]
        a, b = _arrays(k.out(moved)), _arrays(k.out(base))
        if all(np.array_equal(a[f], b[f]) for f in a):
            raise fail(f"changing parameter {n!r} from {base[j]:g} to {moved[j]:g} does not "
                       "change the input: it is not read")


PARAMETERIZATION_CHECKS = {"round_trip": _round_trip, "names": _names, "bounds": _bounds,
                           "batch": _batch, "reads_all": _reads_all}


def check_parameterization(kind: Any, *, checks: Iterable[str] | None = None,
                           table: Mapping[str, Any] | None = None,
                           bounds: Mapping[str, tuple[float, float]] | None = None,
                           seed: int = 0) -> Report:
    """Run the parameterisation contracts (module docstring) on ``kind``: a registered
    kind's name, a `ParameterizationInfo` (registered for the duration if it is not),
    or a `Task` (its own parameterisation, parameters and bounds). ``table`` replaces
    the entry's ``example``; ``bounds`` (name -> (lower, upper)) the default [0.5, 1.5].
    Returns check -> "ok"; raises `ContractError` (an AssertionError) saying what failed."""
    from ..tasks import Task

    added = False
    if isinstance(kind, Task):
        p = kind.parameterization
        info = PARAMETERIZATIONS[p.kind]
        names, lower, upper = kind.param_names, kind.lower, kind.upper
    else:
        if isinstance(kind, ParameterizationInfo):
            info = kind
            if info.name not in PARAMETERIZATIONS:
                PARAMETERIZATIONS.register(info)
                added = True
        else:
            info = PARAMETERIZATIONS[kind]
        try:
            p = info.from_table(dict(table if table is not None else info.example),
                                ("p1", "p2", "p3"))
        except ParameterizationError as exc:
            raise fail(f"parameterization {info.name!r}: its example table does not build: "
                       f"{exc}") from None
        names = tuple(n for n in p.inputs() if n not in p.fixed())
        given = dict(bounds or {})
        lower = np.array([given.get(n, BOUNDS)[0] for n in names], dtype=float)
        upper = np.array([given.get(n, BOUNDS)[1] for n in names], dtype=float)
    try:
        k = _Kind(info, p, names, np.asarray(lower, float), np.asarray(upper, float), seed)
        return run_suite("parameterization", info.name, PARAMETERIZATION_CHECKS, checks, k)
    finally:
        if added:
            PARAMETERIZATIONS.unregister(info.name)
