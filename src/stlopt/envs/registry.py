"""The environment registry: name -> how to build it, what it produces, what it can do.

An entry declares the channels an environment produces, how many parameters it
takes, its settings (each validated with a requirement text, so a task file's
``rate = 0`` or ``home = [0.5]`` is an error naming the file, key and expectation at
load time instead of a traceback, a divergent trajectory or a silent default) and
its capabilities: batched, differentiable (torch), renders, and the input it takes
(``"waypoints"``: a `WaypointPlan` along its ``axes``; ``"parameters"``: the task's
parameter vector). Everything that used to list environment names or channel sets by
hand reads these entries.

A user's simulator joins without editing stlopt: through the ``stlopt.environments``
entry-point group of an installed package (discovered on the first lookup of a name
that is not built in), or named in a task file as ``"package.module:factory"``. Either
target is an `EnvInfo` or a class / factory whose attributes declare ``channels``
(and optionally ``inputs``, ``n_params``, ``differentiable``); its keyword arguments
with defaults are its settings, checked against the defaults' types.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import Error
from ..options import Param, resolve
from ..registry import Registry, load, where

if TYPE_CHECKING:
    from .base import Environment

__all__ = ["EnvInfo", "ENVIRONMENTS", "EnvSettingsError", "point", "number", "MAX_SAMPLES",
           "info_from", "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "stlopt.environments"
INPUTS = ("parameters", "waypoints")

MAX_SAMPLES = 10_000_000  # samples of one episode: beyond this a setting is a typo


class EnvSettingsError(Error, ValueError):
    """Settings an environment cannot run with."""


def number(name: str, default: float, check: Callable[[float], bool], requirement: str,
           doc: str = "") -> Param:
    """A finite number meeting ``check`` (booleans and text refused)."""
    def cast(v: object) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise TypeError(v)
        return float(v)

    return Param(name, default, lambda v: math.isfinite(v) and check(v), requirement, doc, cast)


def point(name: str, default: tuple[float, ...], doc: str = "") -> Param:
    """A point of ``len(default)`` finite coordinates, given as a list."""
    n = len(default)

    def cast(v: object) -> tuple[float, ...]:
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
    # "module:Class", or the class / factory itself (registered from code)
    target: str | Callable[..., Environment]
    summary: str
    channels: tuple[str, ...]
    n_params: int | None = None  # parameters it takes ("parameters" input; None: any)
    settings: tuple[Param, ...] = ()
    batched: bool = False
    differentiable: bool = False
    renders: bool = False
    check: Callable[[Mapping[str, object]], None] | None = None  # settings taken together
    inputs: str = "parameters"  # or "waypoints": a WaypointPlan along `axes`
    axes: tuple[str, ...] = ()  # waypoint coordinates it follows (the first two at least)
    channels_for: Callable[[Mapping[str, object]], tuple[str, ...]] | None = None  # by settings
    takes_bounds: bool = True  # its factory takes ``bounds=`` (channel bounds of traces)
    # the parameter names it takes with these settings (None: any), checked at load
    param_names_for: Callable[[Mapping[str, object]], tuple[str, ...]] | None = None
    # its factory takes ``**settings``: settings it does not declare pass unchecked
    open_settings: bool = False

    def __post_init__(self) -> None:
        if self.inputs not in INPUTS:
            raise ValueError(f"environment {self.name!r}: inputs must be one of "
                             f"{', '.join(INPUTS)}, got {self.inputs!r}")

    def channels_with(self, settings: Mapping[str, object]) -> tuple[str, ...]:
        """The channels it produces with these (resolved) settings."""
        if self.channels_for is None:
            return self.channels
        return tuple(self.channels_for(self.resolve_settings(settings)))

    def resolve_settings(self, given: Mapping[str, object]) -> dict[str, object]:
        """Defaults overlaid with ``given``, each checked, then checked together."""
        declared = {p.name for p in self.settings}
        extra = {k: v for k, v in given.items() if self.open_settings and k not in declared}
        out = resolve(f"environment {self.name!r}", self.settings,
                      {k: v for k, v in given.items() if k not in extra}) | extra
        if self.check is not None:
            try:
                self.check(out)
            except ValueError as exc:
                raise EnvSettingsError(f"environment {self.name!r}: {exc}") from None
        return out

    def make(self, settings: Mapping[str, object], *,
             bounds: Mapping[str, tuple[float, float]]) -> Environment:
        resolved = self.resolve_settings(settings)
        cls = load(self.target)
        # bounds of channels this environment does not produce (a task's z on the
        # planar environment) would be refused by its traces
        channels = self.channels_with(settings)
        own = {k: v for k, v in bounds.items() if k in channels}
        try:
            return cls(bounds=own, **resolved) if self.takes_bounds else cls(**resolved)
        except ValueError as exc:  # a setting the entry's checks let through
            if isinstance(exc, Error):
                raise
            raise EnvSettingsError(f"environment {self.name!r}: {exc}") from None
        except Exception as exc:  # the plug-in's constructor fails: say whose it is
            if not isinstance(exc, Error):
                exc.add_note(f"in environment {self.name!r}")
            raise


class EnvRegistry(Registry[EnvInfo]):
    """Built-ins, then installed plug-ins (the ``stlopt.environments`` entry points,
    loaded by the registries' one loader, `Registry.discover`, when a name is missing),
    then ``"module:factory"`` targets named in task files."""

    kind = "environment"
    group = ENTRY_POINT_GROUP
    error = EnvSettingsError

    def entry_from(self, name: str, obj: object) -> EnvInfo:
        """An `EnvInfo`, or one derived from a class / factory (`info_from`)."""
        return info_from(name, obj)

    def __getitem__(self, name: str) -> EnvInfo:
        if name not in self._entries and ":" in name:
            self.register(info_from(name, _load_target(name)))
        return super().__getitem__(name)

    def __contains__(self, name: object) -> bool:
        if isinstance(name, str) and name not in self._entries and ":" in name:
            try:
                self[name]
            except Error:
                return False
            return True
        return super().__contains__(name)


ENVIRONMENTS = EnvRegistry()


def _setting(name: str, default: object) -> Param:
    """A plug-in's setting, typed by its default (a number stays a number, and so on)."""
    if isinstance(default, bool):
        return Param(name, default, lambda v: True, "true or false", cast=_typed(bool))
    if isinstance(default, int):
        return Param(name, default, lambda v: True, "an integer", cast=_typed(int))
    if isinstance(default, float):
        return number(name, default, lambda v: True, "a finite number")
    if isinstance(default, str):
        return Param(name, default, lambda v: True, "a string", cast=_typed(str))
    if isinstance(default, list | tuple):
        return Param(name, default, lambda v: True, "a list", cast=_typed(list, tuple))
    return Param(name, default, lambda v: True, "any value", cast=lambda v: v)


def _typed(*types: type) -> Callable[[object], object]:
    def cast(v: object) -> object:
        if not isinstance(v, types) or (bool not in types and isinstance(v, bool)):
            raise TypeError(v)
        return v
    return cast


def _load_target(name: str) -> object:
    """``"package.module:factory"`` imported, or an error that says what is missing."""
    import importlib

    module, _, attr = name.partition(":")
    if not module or not attr:
        raise EnvSettingsError(f"environment {name!r}: expected 'package.module:factory'")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise EnvSettingsError(f"environment {name!r}: cannot import module {module!r} "
                               f"({exc}); is its package installed, or on PYTHONPATH?") from None
    except Exception as exc:  # the module itself fails: a SyntaxError, a raise at import
        raise EnvSettingsError(f"environment {name!r}: importing module {module!r} failed: "
                               f"{type(exc).__name__}: {exc}{where(exc)}") from None
    obj = mod
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise EnvSettingsError(f"environment {name!r}: module {module!r} has no "
                                   f"{attr!r}") from None
    return obj


def info_from(name: str, target: object) -> EnvInfo:
    """The registry entry of a plug-in: an `EnvInfo` as it is, or one derived from a
    class / factory's declared attributes and keyword arguments."""
    if isinstance(target, EnvInfo):
        if target.name != name:
            raise EnvSettingsError(f"environment plug-in {name!r} provides an EnvInfo named "
                                   f"{target.name!r}: the names must agree")
        return target
    if not callable(target):
        raise EnvSettingsError(f"environment {name!r}: {target!r} is neither an EnvInfo nor "
                               "a class or factory")
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        sig = None
    settings: list[Param] = []
    takes_bounds = open_settings = False
    if sig is not None:
        for p in sig.parameters.values():
            if p.name == "bounds":
                takes_bounds = True
            elif p.kind is p.VAR_KEYWORD:
                open_settings = True
            elif p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) \
                    and p.default is not p.empty:
                settings.append(_setting(p.name, p.default))
    channels = getattr(target, "channels", None)
    if channels is None:  # a factory function: the environment it builds says
        channels = _built_channels(name, target, {p.name: p.default for p in settings})
    if not (isinstance(channels, list | tuple) and channels
            and all(isinstance(c, str) for c in channels)):
        raise EnvSettingsError(f"environment {name!r}: {getattr(target, '__name__', target)} "
                               "must declare its channels (channels = ('x', 'y') on the "
                               "class, the factory or the environment it returns), or "
                               f"register an EnvInfo; got channels = {channels!r}")
    doc = (inspect.getdoc(target) or "").split("\n")[0]
    return EnvInfo(name, target, doc or f"plug-in {name}", channels=tuple(channels),
                   n_params=getattr(target, "n_params", None), settings=tuple(settings),
                   batched=hasattr(target, "run_batch"),
                   differentiable=bool(getattr(target, "differentiable", False)),
                   renders=hasattr(target, "render"),
                   inputs=getattr(target, "inputs", "parameters"),
                   axes=tuple(getattr(target, "axes", ())), takes_bounds=takes_bounds,
                   open_settings=open_settings)


def _built_channels(name: str, factory: Callable[..., object], defaults: Mapping[str, object]
                    ) -> object:
    """The ``channels`` of the environment a factory builds with its defaults (a
    factory function rarely carries the attribute itself; what it returns does)."""
    try:
        env = factory(**defaults)
    except Exception as exc:
        raise EnvSettingsError(
            f"environment {name!r}: {getattr(factory, '__name__', factory)} declares no "
            f"channels, and building it with its defaults to read them failed "
            f"({type(exc).__name__}: {exc}); declare channels = ('x', ...) on it") from None
    return getattr(env, "channels", None)


def sample_limits(settings: Mapping[str, object], inner: str) -> None:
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
