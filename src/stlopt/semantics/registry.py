"""`METRICS`: the registry of robustness metrics.

Each entry is a `MetricInfo`: its parameters with defaults and valid ranges, the
properties the seed paper claims for it (metrics.md section 9), its source, and a
factory that builds its `Semantics` from validated parameters. Entries are lazy
("module:Class"), so importing stlopt imports no metric module it does not use.
A misspelt name or parameter gets a "did you mean" and the list of valid ones.
"""

from __future__ import annotations

import difflib
import importlib
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import Error, UnknownNameError
from .base import Semantics

__all__ = ["Param", "MetricInfo", "MetricRegistry", "METRICS", "ParameterError"]

CLAIM_NAMES = ("weakly_smooth", "sound", "converges", "shadow_lifting", "scale_invariant")


class ParameterError(Error, ValueError):
    """A metric parameter that is unknown or out of range."""


@dataclass(frozen=True)
class Param:
    """One metric parameter: default, a validity check and how to state it."""

    name: str
    default: Any
    check: Callable[[Any], bool]
    requirement: str  # e.g. "> 0", shown in errors
    doc: str = ""
    cast: Callable[[Any], Any] = float


def positive(name: str, default: float, doc: str = "") -> Param:
    return Param(name, default, lambda v: math.isfinite(v) and v > 0, "a finite number > 0", doc)


def choice(name: str, default: str, options: tuple[str, ...], doc: str = "") -> Param:
    return Param(name, default, lambda v: v in options, "one of " + ", ".join(options), doc, str)


@dataclass(frozen=True)
class MetricInfo:
    name: str
    target: str  # "module:Class", imported on first use
    summary: str
    source: str
    param_specs: tuple[Param, ...] = ()
    claims: Mapping[str, bool | None] = field(default_factory=dict)

    @property
    def params(self) -> dict[str, Any]:
        """Parameter defaults."""
        return {p.name: p.default for p in self.param_specs}

    def resolve_params(self, given: Mapping[str, Any]) -> dict[str, Any]:
        specs = {p.name: p for p in self.param_specs}
        out = self.params
        for key, raw in given.items():
            if key not in specs:
                if not specs:
                    raise ParameterError(
                        f"metric {self.name!r} takes no parameters, got {key}={raw!r}"
                    )
                close = difflib.get_close_matches(key, list(specs), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ParameterError(
                    f"unknown parameter {key!r} for metric {self.name!r}{hint}; "
                    f"valid parameters: {_describe(self.param_specs)}"
                )
            spec = specs[key]
            try:
                value = spec.cast(raw)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"parameter {key!r} of metric {self.name!r} must be {spec.requirement}, "
                    f"got {raw!r}"
                ) from None
            if not spec.check(value):
                raise ParameterError(
                    f"parameter {key!r} of metric {self.name!r} must be {spec.requirement}, "
                    f"got {raw!r}"
                )
            out[key] = value
        return out

    def build(self, **params: Any) -> Semantics:
        """The metric's `Semantics` with validated parameters (defaults filled in)."""
        resolved = self.resolve_params(params)
        module, _, attr = self.target.partition(":")
        cls = getattr(importlib.import_module(module), attr)
        return cls(**resolved)


def _describe(specs: tuple[Param, ...]) -> str:
    return ", ".join(f"{p.name} (default {p.default!r}, {p.requirement})" for p in specs)


class MetricRegistry(Mapping[str, MetricInfo]):
    """Name to `MetricInfo`; refuses duplicates, suggests on a misspelt name."""

    def __init__(self) -> None:
        self._entries: dict[str, MetricInfo] = {}

    def register(self, info: MetricInfo) -> None:
        if info.name in self._entries:
            raise ValueError(f"metric {info.name!r} is already registered")
        unknown = set(info.claims) - set(CLAIM_NAMES)
        if unknown:
            raise ValueError(f"unknown claim names {sorted(unknown)}; use {CLAIM_NAMES}")
        self._entries[info.name] = info

    def __getitem__(self, name: str) -> MetricInfo:
        try:
            return self._entries[name]
        except KeyError:
            close = difflib.get_close_matches(str(name), list(self._entries), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise UnknownNameError(
                f"unknown metric {name!r}{hint}; available metrics: {', '.join(self._entries)}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"MetricRegistry({list(self._entries)})"


METRICS = MetricRegistry()

METRICS.register(
    MetricInfo(
        name="space",
        target="stlopt.semantics.space:Space",
        summary="classical space robustness: AND = min, OR = max",
        source="Donzé & Maler 2010; Fainekos & Pappas 2009",
        claims={
            "weakly_smooth": False,
            "sound": True,
            "converges": False,
            "shadow_lifting": False,
            "scale_invariant": True,
        },
    )
)
