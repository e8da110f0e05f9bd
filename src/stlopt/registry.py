"""`Registry`: name -> entry, the one shape behind metrics, optimisers, environments and
parameterisations.

Gymnasium-style: entries are registered once (a duplicate is refused), looked up by
name (a misspelt name is an `UnknownNameError` with a suggestion and the list of what
exists), and iterated in registration order, which is the order tables show.

A registry with an entry-point ``group`` (``stlopt.metrics``, ``stlopt.optimizers``,
``stlopt.environments``, ``stlopt.parameterizations``) also holds the plug-ins of
installed packages: they are discovered on the first lookup of a name that is not
registered, or on the first iteration, so that a spawned study worker, which imports
stlopt afresh and registers nothing from code, finds the same plug-ins as the parent
process. One loader serves every group (`Registry.discover`): a plug-in that fails to
load fails alone, kept in ``broken`` with its error, which a lookup of its name raises.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any, Generic, Protocol, TypeVar

from .errors import Error, UnknownNameError, did_you_mean

__all__ = ["Registry", "load", "PluginError", "where"]


class PluginError(Error, ValueError):
    """An installed plug-in (an entry point) that cannot be loaded or registered."""


def where(exc: BaseException) -> str:
    """`` (at file:line)`` of the innermost frame that raised (empty for a SyntaxError,
    whose message names its file and line already)."""
    import traceback
    from pathlib import Path

    if isinstance(exc, SyntaxError) and exc.filename:
        return ""
    frames = traceback.extract_tb(exc.__traceback__) if exc.__traceback__ else []
    return f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""


def load(target: Any) -> Any:
    """A registry entry's implementation: ``"package.module:attr"`` is imported on
    first use (importing stlopt imports no metric, optimiser or environment it does not
    use); anything else (a class, a function: a plug-in registered from code) is
    itself. A missing optional dependency names the extra that installs it."""
    if not isinstance(target, str):
        return target
    import importlib

    module, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except ModuleNotFoundError as exc:
        if exc.name and module.startswith(exc.name.split(".")[0] + "."):
            raise  # a module of the target's own package is missing: a real bug
        from .extras import missing_extra

        raise missing_extra(exc, f"{attr} ({module})") from None


class _Named(Protocol):
    @property
    def name(self) -> str: ...


E = TypeVar("E", bound=_Named)


class Registry(Mapping[str, E], Generic[E]):
    """Name to entry; refuses duplicates, suggests on a misspelt name (Gymnasium-style).
    Typed by its entries (``Registry[MetricInfo]``), so what a lookup returns is known."""

    kind = "entry"
    group: str | None = None  # the entry-point group of installed plug-ins (None: none)
    error: type[Exception] = PluginError  # what a broken plug-in's lookup raises
    entry_type: type | None = None  # what an entry point must point at (None: anything)

    def __init__(self) -> None:
        self._entries: dict[str, E] = {}
        self._discovered = False
        self.broken: dict[str, str] = {}  # plug-ins that failed to load: name -> why

    def entry_from(self, name: str, obj: Any) -> E:
        """The registry entry an entry point's object stands for. Here: the object must
        be an entry of this registry (a `MetricInfo`, an `OptimizerInfo`, ...) named as
        its entry point; registries whose plug-ins may be bare classes override this."""
        if self.entry_type is not None and not isinstance(obj, self.entry_type):
            raise PluginError(f"the entry point must name a {self.entry_type.__name__} "
                              f"(its registry entry), got {type(obj).__name__}")
        if getattr(obj, "name", None) != name:
            raise PluginError(f"it provides an entry named {getattr(obj, 'name', None)!r}: "
                              "the names must agree")
        return obj

    def discover(self, *, again: bool = False) -> None:
        """Register every installed plug-in of ``group`` that loads (once per process;
        ``again``: look again, for plug-ins installed since, e.g. by a test). One that
        fails (raises at import, has a SyntaxError, is not an entry) is kept in
        `broken` with its error; every other entry, built-in or plug-in, stays usable.
        An entry point named like a registered entry is ignored (built-ins win)."""
        if self.group is None or (self._discovered and not again):
            return
        self._discovered = True
        import importlib
        from importlib.metadata import entry_points

        if again:
            importlib.invalidate_caches()
        for ep in entry_points(group=self.group):
            if ep.name in self._entries or ep.name in self.broken:
                continue
            try:
                self.register(self.entry_from(ep.name, ep.load()))
            except Exception as exc:  # a broken plug-in must not break stlopt
                why = str(exc) if isinstance(exc, self.error | PluginError) else \
                    f"{type(exc).__name__}: {exc}{where(exc)}"
                self.broken[ep.name] = (f"{self.kind} plug-in {ep.name!r} ({ep.value}, entry "
                                        f"point group {self.group}) failed to load: {why}")

    def register(self, entry: E) -> None:
        if entry.name in self._entries:
            raise ValueError(f"{self.kind} {entry.name!r} is already registered")
        self._entries[entry.name] = entry

    def unregister(self, name: str) -> None:
        """Remove an entry (a plug-in's, a test's); unknown names are an error."""
        self[name]  # raises with suggestions
        del self._entries[name]

    def __getitem__(self, name: str) -> E:
        try:
            return self._entries[name]
        except KeyError:
            pass
        self.discover()
        if name in self.broken:
            raise self.error(self.broken[name])
        try:
            return self._entries[name]
        except KeyError:
            hint = did_you_mean(name, self._entries)
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}{hint}; available {self.kind}s: "
                f"{', '.join(self._entries)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        if isinstance(name, str) and name not in self._entries:
            self.discover()
        # a broken plug-in is known (its lookup raises its own error, not "unknown")
        return name in self._entries or name in self.broken

    def __iter__(self) -> Iterator[str]:
        self.discover()
        return iter(list(self._entries))

    def __len__(self) -> int:
        self.discover()
        return len(self._entries)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({list(self._entries)})"
