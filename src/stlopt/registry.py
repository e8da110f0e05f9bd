"""`Registry`: name -> entry, the one shape behind metrics, optimisers and environments.

Gymnasium-style: entries are registered once (a duplicate is refused), looked up by
name (a misspelt name is an `UnknownNameError` with a suggestion and the list of what
exists), and iterated in registration order, which is the order tables show.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any, Generic, Protocol, TypeVar

from .errors import UnknownNameError, did_you_mean

__all__ = ["Registry", "load"]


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

    def __init__(self) -> None:
        self._entries: dict[str, E] = {}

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
            hint = did_you_mean(name, self._entries)
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}{hint}; available {self.kind}s: "
                f"{', '.join(self._entries)}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({list(self._entries)})"
