"""Parameterisations: how a task's parameter vector becomes a simulator's input.

Kept apart from the simulators so that one simulator serves tasks of any shape: the
planar and Panda environments follow a waypoint plan, whatever its number of
segments, its dimension or whether its durations are searched; a user's simulator
takes the parameters themselves. A parameterisation reads its inputs *by name*
(``d1..dS`` for durations, ``x1, y1, z1, ..`` for waypoint coordinates), each either
a task parameter or a fixed value, so the task's parameter order is the optimiser's
alone. Everything is plain array indexing and stacking (NumPy or torch): the
gradient optimiser differentiates through it, and the paper task's plan is built
from the same floats as before parameterisations existed.

Kinds are entries of `PARAMETERIZATIONS` (a `ParameterizationInfo`: the class, which
builds itself from a task file's ``[parameterization]`` table with ``from_table``, and
the environment input it ``feeds``, ``"parameters"`` or ``"waypoints"``); an installed
package adds one through the ``stlopt.parameterizations`` entry-point group, and a task
file names it by ``kind``. Nothing else in stlopt names a kind.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeAlias

import array_api_compat

from ..errors import Error
from ..registry import Registry, load

if TYPE_CHECKING:
    from ..semantics.backend import Array

__all__ = ["Parameterization", "Identity", "Waypoints", "WaypointPlan", "ParameterizationError",
           "parameterization_from_table", "default_parameterization", "KINDS",
           "ParameterizationInfo", "PARAMETERIZATIONS", "FEEDS"]

FEEDS = ("parameters", "waypoints")  # the environment inputs (EnvInfo.inputs)
# What a parameterisation gives an environment: the parameters themselves (feeds
# "parameters") or a plan of waypoint segments (feeds "waypoints").
EnvInputs: TypeAlias = "Array | WaypointPlan"


class ParameterizationError(Error, ValueError):
    """A parameterisation that does not fit the task's parameters or environment."""


@dataclass(frozen=True)
class WaypointPlan:
    """``durations`` (``... x S`` seconds) and ``points`` (``... x S x D``) along ``axes``:
    the input of the environments that follow minimum-jerk waypoint segments."""

    durations: Array
    points: Array
    axes: tuple[str, ...]

    @property
    def segments(self) -> int:
        return int(self.points.shape[-2])

    def row(self, i: int) -> WaypointPlan:
        """The plan of batch entry ``i`` (a ``... x`` batch of plans is one object)."""
        return WaypointPlan(self.durations[i], self.points[i], self.axes)


class Parameterization:
    """The interface: the input names it reads, a check against a task, and the map."""

    kind = "parameterization"

    def inputs(self) -> tuple[str, ...]:
        raise NotImplementedError

    def fixed(self) -> Mapping[str, float]:
        return {}

    def describe(self) -> dict[str, object]:
        """The canonical form (part of a run's identity)."""
        raise NotImplementedError

    def check(self, param_names: Sequence[str]) -> None:
        """Every input is a parameter or fixed (not both); every parameter is read."""
        fixed = self.fixed()
        need = self.inputs()
        both = sorted(set(fixed) & set(param_names))
        if both:
            raise ParameterizationError(f"{', '.join(both)}: both a parameter and fixed in "
                                        "the parameterization")
        missing = [n for n in need if n not in fixed and n not in param_names]
        if missing:
            raise ParameterizationError(
                f"the {self.kind} parameterization reads {_names(need)}; no parameter or "
                f"fixed value for {', '.join(missing)}")
        unused = [n for n in param_names if n not in need]
        if unused:
            raise ParameterizationError(
                f"parameter(s) {', '.join(unused)} are not read by the {self.kind} "
                f"parameterization (it reads {_names(need)})")
        unread = [n for n in fixed if n not in need]
        if unread:
            raise ParameterizationError(
                f"fixed value(s) {', '.join(unread)} are not read by the {self.kind} "
                f"parameterization (it reads {_names(need)})")

    def outputs(self, param_names: Sequence[str]) -> tuple[str, ...]:
        """The names of what it gives a simulator that takes parameters (the
        environment's ``n_params`` / parameter names are checked against these); the
        parameters themselves unless a kind says otherwise."""
        return tuple(param_names)

    @classmethod
    def from_table(cls, table: Mapping[str, object], param_names: Sequence[str]
                   ) -> Parameterization:
        """Built from a task file's ``[parameterization]`` table without its ``kind``
        (checked: errors say which key); a kind with settings overrides this."""
        if table:
            raise ParameterizationError(f"{next(iter(table))}: the {cls.kind} "
                                        "parameterization has no settings")
        return cls()

    def __call__(self, params: Array, param_names: Sequence[str]) -> EnvInputs:
        raise NotImplementedError


def _names(names: Sequence[str]) -> str:
    return ", ".join(names) if len(names) <= 12 else f"{', '.join(names[:10])}, .. {names[-1]}"


@dataclass(frozen=True)
class Identity(Parameterization):
    """The parameter vector itself (``... x P``, the task's order) goes to the simulator."""

    kind = "identity"
    names: tuple[str, ...] = ()

    def inputs(self) -> tuple[str, ...]:
        return self.names

    def describe(self) -> dict[str, object]:
        return {"kind": self.kind}

    @classmethod
    def from_table(cls, table: Mapping[str, object], param_names: Sequence[str]) -> Identity:
        if table:
            raise ParameterizationError(f"{next(iter(table))}: the identity parameterization "
                                        "has no settings")
        return cls(tuple(param_names))

    def __call__(self, params: Array, param_names: Sequence[str]) -> Array:
        return params


@dataclass(frozen=True)
class Waypoints(Parameterization):
    """``segments`` minimum-jerk segments through waypoints along ``axes``; each
    segment's duration is the parameter ``d<i>`` unless ``durations`` fixes them all;
    any input can be held fixed in ``values`` (``z1 = 0.4``)."""

    kind = "waypoints"
    segments: int = 3
    axes: tuple[str, ...] = ("x", "y")
    durations: tuple[float, ...] | None = None
    values: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.segments, int) or isinstance(self.segments, bool) \
                or not 1 <= self.segments <= 1000:
            raise ParameterizationError(f"segments must be an integer from 1 to 1000, got "
                                        f"{self.segments!r}")
        if not self.axes or len(set(self.axes)) != len(self.axes) \
                or not all(isinstance(a, str) and re.fullmatch(r"[A-Za-z_]\w*", a)
                           for a in self.axes):
            raise ParameterizationError(f"axes must be distinct channel names, got "
                                        f"{list(self.axes)!r}")
        if self.durations is not None:
            if len(self.durations) != self.segments:
                raise ParameterizationError(f"durations gives {len(self.durations)} values "
                                            f"for {self.segments} segments")
            bad = [d for d in self.durations if not (math.isfinite(d) and d > 0)]
            if bad:
                raise ParameterizationError(f"durations must be finite and > 0, got {bad[0]!r}")
        for k, v in self.values.items():
            if not math.isfinite(v):
                raise ParameterizationError(f"fixed value {k} = {v!r} is not finite")

    def duration_names(self) -> tuple[str, ...]:
        return () if self.durations is not None else tuple(
            f"d{i}" for i in range(1, self.segments + 1))

    def point_names(self) -> tuple[str, ...]:
        return tuple(f"{a}{i}" for i in range(1, self.segments + 1) for a in self.axes)

    def inputs(self) -> tuple[str, ...]:
        return self.duration_names() + self.point_names()

    def fixed(self) -> Mapping[str, float]:
        return self.values

    @classmethod
    def from_table(cls, table: Mapping[str, object], param_names: Sequence[str]) -> Waypoints:
        return _waypoints_from_table(table)

    def describe(self) -> dict[str, object]:
        return {"kind": self.kind, "segments": self.segments, "axes": list(self.axes),
                "durations": None if self.durations is None else list(self.durations),
                "fixed": dict(self.values)}

    def __call__(self, params: Array, param_names: Sequence[str]) -> WaypointPlan:
        xp = array_api_compat.array_namespace(params)
        index = {n: i for i, n in enumerate(param_names)}

        def column(name: str) -> Array:
            if name in index:
                return params[..., index[name]]
            return xp.full(params.shape[:-1], self.values[name], dtype=params.dtype)

        if self.durations is not None:
            durations = xp.broadcast_to(xp.asarray(self.durations, dtype=params.dtype),
                                        (*params.shape[:-1], self.segments))
        else:
            durations = xp.stack([column(n) for n in self.duration_names()], axis=-1)
        flat = xp.stack([column(n) for n in self.point_names()], axis=-1)
        points = xp.reshape(flat, (*params.shape[:-1], self.segments, len(self.axes)))
        return WaypointPlan(durations, points, tuple(self.axes))


@dataclass(frozen=True)
class ParameterizationInfo:
    """A parameterisation kind: its class (``"module:Class"`` or the class), which
    ``from_table`` builds from a task file's table, and the environment input it
    ``feeds`` (a ``"waypoints"`` kind gives a `WaypointPlan` along its ``axes``)."""

    name: str  # the ``kind`` a task file names
    target: str | type[Parameterization]  # "module:Class" (imported on use) or the class
    summary: str
    feeds: str = "parameters"
    example: Mapping[str, object] = field(default_factory=dict)  # a table the conformance
    # suite builds it from (stlopt.testing.check_parameterization)

    def __post_init__(self) -> None:
        if self.feeds not in FEEDS:
            raise ValueError(f"parameterization {self.name!r}: feeds must be one of "
                             f"{', '.join(FEEDS)}, got {self.feeds!r}")

    def from_table(self, table: Mapping[str, object], param_names: Sequence[str]
                   ) -> Parameterization:
        out = load(self.target).from_table(table, param_names)
        if not isinstance(out, Parameterization) or out.kind != self.name:
            raise ParameterizationError(f"kind {self.name!r}: {self.target!r}.from_table gave "
                                        f"{out!r}, not a Parameterization of kind "
                                        f"{self.name!r}")
        return out


class ParameterizationRegistry(Registry[ParameterizationInfo]):
    """Kind to `ParameterizationInfo`; installed packages add kinds through the
    ``stlopt.parameterizations`` entry-point group (each names a ParameterizationInfo)."""

    kind = "parameterization"
    group = "stlopt.parameterizations"
    entry_type = ParameterizationInfo


PARAMETERIZATIONS = ParameterizationRegistry()
PARAMETERIZATIONS.register(ParameterizationInfo(
    "identity", Identity, "the parameter vector itself, in the task's order"))
PARAMETERIZATIONS.register(ParameterizationInfo(
    "waypoints", Waypoints, "minimum-jerk segments through waypoints d1..dS, x1, y1, ..",
    feeds="waypoints"))
KINDS = PARAMETERIZATIONS  # the name before the registry: kind -> entry


def default_parameterization(env_inputs: str, param_names: Sequence[str]) -> Parameterization:
    """What a task without a ``[parameterization]`` table gets: the identity for a
    simulator that takes parameters; for one that takes waypoints, planar waypoints
    with one segment per ``d<i>`` parameter (the paper task's layout)."""
    if env_inputs != "waypoints":
        return Identity(tuple(param_names))
    n = sum(1 for p in param_names if re.fullmatch(r"d\d+", p))
    if n == 0:
        raise ParameterizationError(
            "this environment follows waypoints: name the parameters d1..dS (durations) and "
            "x1, y1, .. xS, yS (waypoints), or give a [parameterization] table")
    return Waypoints(segments=n)


def parameterization_from_table(table: Mapping[str, object], param_names: Sequence[str]
                                ) -> Parameterization:
    """A task file's ``[parameterization]`` table: its ``kind`` (default waypoints)
    looked up in `PARAMETERIZATIONS`, the rest read by that kind (errors say which key)."""
    from ..errors import did_you_mean

    kind = table.get("kind", "waypoints")
    if not isinstance(kind, str) or kind not in PARAMETERIZATIONS:
        kinds = list(PARAMETERIZATIONS)
        raise ParameterizationError(f"kind: unknown parameterization {kind!r}"
                                    f"{did_you_mean(str(kind), kinds)}; kinds: "
                                    f"{', '.join(kinds)}")
    try:
        info = PARAMETERIZATIONS[kind]
    except Error as exc:  # a broken plug-in: its own message
        raise ParameterizationError(f"kind: {exc}") from None
    return info.from_table({k: v for k, v in table.items() if k != "kind"}, param_names)


_TABLE_KEYS = ("kind", "segments", "axes", "durations", "fixed")


def _waypoints_from_table(table: Mapping[str, object]) -> Waypoints:
    """`Waypoints.from_table`: segments, axes, durations, fixed (each checked)."""
    from ..errors import did_you_mean

    for k in table:
        if k not in _TABLE_KEYS:
            raise ParameterizationError(f"unknown key {k!r}{did_you_mean(k, _TABLE_KEYS)}; "
                                        f"keys: {', '.join(_TABLE_KEYS)}")
    segments = table.get("segments", 3)
    axes = table.get("axes", ["x", "y"])
    if not isinstance(axes, list):
        raise ParameterizationError(f"axes: expected a list of channel names, got {axes!r}")
    durations = table.get("durations")
    if durations is not None and (not isinstance(durations, list) or not all(
            isinstance(d, int | float) and not isinstance(d, bool) for d in durations)):
        raise ParameterizationError(f"durations: expected a list of seconds, got {durations!r}")
    fixed = table.get("fixed", {})
    if not isinstance(fixed, Mapping) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in fixed.values()):
        raise ParameterizationError(f"fixed: expected a table of numbers, got {fixed!r}")
    return Waypoints(segments=segments, axes=tuple(axes),
                     durations=None if durations is None else tuple(float(d) for d in durations),
                     values={str(k): float(v) for k, v in fixed.items()})
