"""The environment registry: name -> how to build it, what it produces, what it can do.

An entry declares the channels an environment produces, how many parameters it
takes, its settings (each validated with a requirement text, so a task file's
``rate = 0`` or ``home = [0.5]`` is an error naming the file, key and expectation at
load time instead of a traceback, a divergent trajectory or a silent default) and
its capabilities: batched, differentiable (torch), renders. Everything that used to
list environment names or channel sets by hand reads these entries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import Error
from ..options import Param, resolve
from ..registry import Registry, load

__all__ = ["EnvInfo", "ENVIRONMENTS", "EnvSettingsError", "point", "number", "MAX_SAMPLES"]

MAX_SAMPLES = 10_000_000  # samples of one episode: beyond this a setting is a typo


class EnvSettingsError(Error, ValueError):
    """Settings an environment cannot run with."""


def number(name: str, default: float, check: Callable[[float], bool], requirement: str,
           doc: str = "") -> Param:
    """A finite number meeting ``check`` (booleans and text refused)."""
    def cast(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise TypeError(v)
        return float(v)

    return Param(name, default, lambda v: math.isfinite(v) and check(v), requirement, doc, cast)


def point(name: str, default: tuple[float, ...], doc: str = "") -> Param:
    """A point of ``len(default)`` finite coordinates, given as a list."""
    n = len(default)

    def cast(v: Any) -> tuple[float, ...]:
        if not isinstance(v, list | tuple) or len(v) != n:
            raise TypeError(v)
        if any(isinstance(c, bool) or not isinstance(c, int | float) for c in v):
            raise TypeError(v)
        return tuple(float(c) for c in v)

    return Param(name, default, lambda v: all(math.isfinite(c) for c in v),
                 f"a list of {n} finite numbers", doc, cast)


@dataclass(frozen=True)
class EnvInfo:
    name: str
    target: Any  # "module:Class", or the class / factory itself (registered from code)
    summary: str
    channels: tuple[str, ...]
    n_params: int | None  # parameters the environment takes (None: any number)
    settings: tuple[Param, ...] = ()
    batched: bool = False
    differentiable: bool = False
    renders: bool = False
    check: Callable[[Mapping[str, Any]], None] | None = None  # settings taken together

    def resolve_settings(self, given: Mapping[str, Any]) -> dict[str, Any]:
        """Defaults overlaid with ``given``, each checked, then checked together."""
        out = resolve(f"environment {self.name!r}", self.settings, given)
        if self.check is not None:
            try:
                self.check(out)
            except ValueError as exc:
                raise EnvSettingsError(f"environment {self.name!r}: {exc}") from None
        return out

    def make(self, settings: Mapping[str, Any], *, bounds: Mapping[str, Any]) -> Any:
        resolved = self.resolve_settings(settings)
        cls = load(self.target)
        # bounds of channels this environment does not produce (a task's z on the
        # planar environment) would be refused by its traces
        own = {k: v for k, v in bounds.items() if k in self.channels}
        try:
            return cls(bounds=own, **resolved)
        except ValueError as exc:  # a setting the entry's checks let through
            if isinstance(exc, Error):
                raise
            raise EnvSettingsError(f"environment {self.name!r}: {exc}") from None


class EnvRegistry(Registry):
    kind = "environment"


ENVIRONMENTS = EnvRegistry()


def sample_limits(settings: Mapping[str, Any], inner: str) -> None:
    """``rate`` divides the inner (simulation / control) rate; the episode fits."""
    rate, inner_rate = settings["rate"], settings[inner]
    ratio = inner_rate / rate
    if not math.isfinite(ratio):
        raise ValueError(f"rate = {rate:g} Hz against {inner} = {inner_rate:g} Hz: the ratio "
                         "overflows")
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        divisors = [inner_rate / k for k in range(1, 11) if (inner_rate / k).is_integer()]
        shown = ", ".join(f"{d:g}" for d in divisors[:6])
        raise ValueError(f"rate = {rate:g} Hz must divide {inner} = {inner_rate:g} Hz "
                         f"(e.g. {shown}), or set {inner} to a multiple of it")
    samples = settings["duration"] * inner_rate
    if samples > MAX_SAMPLES:
        raise ValueError(f"duration = {settings['duration']:g} s at {inner_rate:g} Hz is "
                         f"{samples:.3g} steps, more than {MAX_SAMPLES:g}")
