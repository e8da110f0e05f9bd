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

def _optional_positive(name: str, doc: str) -> Param:
    return Param(name, None, lambda v: v is None or (math.isfinite(v) and v > 0),
                 "a finite number > 0", doc, lambda v: None if v is None else float(v))


def _scales(name: str, doc: str) -> Param:
    def cast(v: Any) -> dict[str, float]:
        if not isinstance(v, Mapping):
            raise TypeError(v)
        return {str(k): float(x) for k, x in v.items()}

    return Param(name, None, lambda v: v is None or all(math.isfinite(x) and x > 0
                                                         for x in v.values()),
                 "a mapping of predicate text to a finite number > 0", doc,
                 lambda v: None if v is None else cast(v))


_TABLE_I = {  # metrics.md section 9: weakly smooth, sound, converges, shadow, scale
    "space": (False, True, False, False, True),
    "lse": (True, False, True, False, True),
    "smooth": (True, True, True, False, True),
    "agm": (True, True, False, True, False),
    "avg": (False, True, False, True, True),
    "new": (True, True, True, True, True),
}


def _claims(name: str) -> dict[str, bool | None]:
    return dict(zip(CLAIM_NAMES, _TABLE_I[name], strict=True)) if name in _TABLE_I else {}


METRICS.register(
    MetricInfo(
        name="space",
        target="stlopt.semantics.space:Space",
        summary="classical space robustness: AND = min, OR = max",
        source="Donzé & Maler 2010; Fainekos & Pappas 2009",
        claims=_claims("space"),
    )
)
METRICS.register(
    MetricInfo(
        name="time",
        target="stlopt.semantics.time:TimeRobustness",
        summary="time robustness: how long a predicate's truth value persists (seconds)",
        source="Donzé & Maler 2010",
        param_specs=(choice("side", "right", ("right", "left"),
                            "right: theta+ (looks forward), left: theta- (looks back)"),),
        claims=_claims("time"),
    )
)
METRICS.register(
    MetricInfo(
        name="lse",
        target="stlopt.semantics.lse:LSE",
        summary="log-sum-exp soft max / min",
        source="Pant, Abbas & Mangharam 2017",
        param_specs=(positive("k", 10.0, "sharpness: LSE tends to space robustness as k grows"),),
        claims=_claims("lse"),
    )
)
METRICS.register(
    MetricInfo(
        name="smooth",
        target="stlopt.semantics.smooth:Smooth",
        summary="Boltzmann mean for OR, log-sum-exp for AND, on the negation normal form",
        source="Gilpin, Kurtz & Lin 2020",
        param_specs=(positive("k1", 10.0, "sharpness of the max (Boltzmann mean)"),
                     positive("k2", 10.0, "sharpness of the min (log-sum-exp)")),
        claims=_claims("smooth"),
    )
)
METRICS.register(
    MetricInfo(
        name="agm",
        target="stlopt.semantics.agm:AGM",
        summary="arithmetic-geometric mean on predicates normalised to [-1, 1]",
        source="Mehdipour, Vasile & Belta 2019",
        param_specs=(
            _optional_positive("scale", "one scale for every predicate (default: from bounds)"),
            _scales("scales", "a scale per predicate, keyed by its printed text"),
        ),
        claims=_claims("agm"),
    )
)
METRICS.register(
    MetricInfo(
        name="avg",
        target="stlopt.semantics.avg:Avg",
        summary="averaged eventually / always (no nested temporal operators, no until)",
        source="Akazaki & Hasuo 2015",
        claims=_claims("avg"),
    )
)
METRICS.register(
    MetricInfo(
        name="new",
        target="stlopt.semantics.new:NEW",
        summary="weighted mean relative to the minimum; scale-invariant",
        source="Varnai & Dimarogonas 2020",
        param_specs=(positive("nu", 1.0, "sharpness: tends to space robustness as nu grows"),),
        claims=_claims("new"),
    )
)
