"""`METRICS`: the registry of robustness metrics.

Each entry is a `MetricInfo`: its parameters with defaults and valid ranges, the
properties the seed paper claims for it (metrics.md section 9), its source, and a
factory that builds its `Semantics` from validated parameters. Entries are lazy
("module:Class"), so importing stlopt imports no metric module it does not use.
A misspelt name or parameter gets a "did you mean" and the list of valid ones.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..options import (
    Param,
    ParameterError,
    Registry,
    choice,
    mapping,
    optional_positive,
    positive,
    resolve,
)
from .base import Semantics

__all__ = ["Param", "MetricInfo", "MetricRegistry", "METRICS", "ParameterError"]

CLAIM_NAMES = ("weakly_smooth", "sound", "converges", "shadow_lifting", "scale_invariant")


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
        return resolve(f"metric {self.name!r}", self.param_specs, given)

    def build(self, **params: Any) -> Semantics:
        """The metric's `Semantics` with validated parameters (defaults filled in)."""
        resolved = self.resolve_params(params)
        module, _, attr = self.target.partition(":")
        cls = getattr(importlib.import_module(module), attr)
        return cls(**resolved)


class MetricRegistry(Registry):
    """Name to `MetricInfo`; checks the claim names on registration."""

    kind = "metric"

    def register(self, info: MetricInfo) -> None:
        unknown = set(info.claims) - set(CLAIM_NAMES)
        if unknown:
            raise ValueError(f"unknown claim names {sorted(unknown)}; use {CLAIM_NAMES}")
        super().register(info)


METRICS = MetricRegistry()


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
            optional_positive("scale", "one scale for every predicate (default: from bounds)"),
            mapping("scales", "a scale per predicate, keyed by its printed text"),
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
