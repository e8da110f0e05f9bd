"""`METRICS`: the registry of robustness metrics.

Each entry is a `MetricInfo`: its parameters with defaults and valid ranges, the
properties the seed paper claims for it (docs/semantics.md section 6), its source, and a
factory that builds its `Semantics` from validated parameters. Entries are lazy
("module:Class"), so importing stlopt imports no metric module it does not use.
A misspelt name or parameter gets a "did you mean" and the list of valid ones.
A parameter may have old names (``aliases``: smooth's ``k1`` / ``k2`` for ``k_or`` /
``k_and``): accepted with the same checks and the same effect, resolved to the
current name; giving an alias and its name together is an error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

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
from ..registry import load
from .base import Semantics

if TYPE_CHECKING:
    from ..stl.ast import Formula
    from .reference import Reference

__all__ = ["Param", "MetricInfo", "MetricRegistry", "METRICS", "ParameterError"]

CLAIM_NAMES = ("weakly_smooth", "sound", "converges", "shadow_lifting", "scale_invariant")


LAWS = {
    "negation": "rho(!phi) = -rho(phi)",
    "double_negation": "rho(!!phi) = rho(phi)",
    "nnf": "rho(nnf(phi)) = rho(phi): the negation normal form changes no value",
    "g_dual": "rho(G[a,b] phi) = rho(!F[a,b] !phi)",
    "de_morgan": "rho(!(phi & psi)) = rho(!phi | !psi)",
    "release_dual": "rho(phi R[a,b] psi) = rho(!(!phi U[a,b] !psi))",
}
ALL_LAWS = frozenset(LAWS)


@dataclass(frozen=True)
class MetricInfo:
    name: str
    target: str  # "module:Class", imported on first use
    summary: str
    source: str
    param_specs: tuple[Param, ...] = ()
    claims: Mapping[str, bool | None] = field(default_factory=dict)
    aliases: Mapping[str, str] = field(default_factory=dict)  # old name -> parameter name
    # capabilities, read by the optimisers, the audit, the CLI and the tests instead of
    # lists of metric names:
    differentiable: bool = True  # torch gives useful gradients (time, avg: no)
    # "module:function" / function: formula -> bool, None: every formula
    fragment: str | Callable[[Formula], bool] | None = None
    # "module:Class" / class: plain AND / OR for the naive reference
    reference: str | type[Reference] | None = None
    audit_params: Mapping[str, object] = field(default_factory=dict)  # on unbounded traces
    # the algebraic laws its values obey (names of `LAWS`; tests/semantics/test_algebra.py
    # and stlopt.testing check each declared one); a plug-in that declares none claims none
    laws: frozenset[str] = frozenset()
    # where it can go beyond scoring a whole sampled trace offline:
    # a value reads only its horizon's samples, so a step reward re-reads only the recent
    # window (time robustness reads each predicate to the end of its run of equal truth)
    window_local: bool = True
    online: str | None = None  # why the online monitor cannot compute it (None: it can)
    # AND / OR are min / max of the predicates' margins (space robustness): a held sample
    # changes no value, so a padded trace's windows shrink to what it holds, and the
    # compiled streaming monitor and dense time's algorithms compute it
    min_max: bool = False
    needs_bounds: bool = False  # reads each channel's range (or a scale) from the trace

    @property
    def audited(self) -> bool:
        """In the measured Table I: the metrics the seed paper makes claims for."""
        return bool(self.claims)

    def accepts(self, formula: Formula) -> bool:
        """Whether the metric evaluates ``formula`` (its fragment)."""
        return True if self.fragment is None else bool(load(self.fragment)(formula))

    @property
    def params(self) -> dict[str, object]:
        """Parameter defaults, by their current names (not the aliases)."""
        return {p.name: p.default for p in self.param_specs}

    def current_names(self, given: Mapping[str, object]) -> dict[str, object]:
        """``given`` with old names replaced by the current ones (unchecked), so that two
        layers of parameters (a task's, a study's) merge whatever names each uses."""
        return {self.aliases.get(k, k): v for k, v in given.items()}

    def resolve_params(self, given: Mapping[str, object]) -> dict[str, object]:
        """Defaults overlaid with ``given``, each value checked, keyed by the current
        names: an alias is checked under its own name (so an error names what was
        written) and resolved to its parameter; an alias beside its parameter, or a
        bool for a number, is a `ParameterError`."""
        owner = f"metric {self.name!r}"
        by_name = {p.name: p for p in self.param_specs}
        renamed: dict[str, object] = {}
        for key, raw in given.items():
            spec = by_name.get(self.aliases.get(key, key))
            if spec is not None and isinstance(raw, bool) and "number" in spec.requirement:
                raise ParameterError(f"parameter {key!r} of {owner} must be "
                                     f"{spec.requirement}, got {raw!r}")
            new = self.aliases.get(key)
            if new is None:
                renamed[key] = raw
                continue
            if new in given:
                raise ParameterError(
                    f"parameter {key!r} of {owner} is the old name of {new!r}: give one of "
                    f"them, not both (got {key}={raw!r} and {new}={given[new]!r})")
            resolve(owner, (dataclasses.replace(by_name[new], name=key),), {key: raw})
            renamed[new] = raw
        return resolve(owner, self.param_specs, renamed)

    def build(self, **params: object) -> Semantics:
        """The metric's `Semantics` with validated parameters (defaults filled in)."""
        return load(self.target)(**self.resolve_params(params))


class MetricRegistry(Registry[MetricInfo]):
    """Name to `MetricInfo`; checks the claim names on registration. Installed
    packages add metrics through the ``stlopt.metrics`` entry-point group (each entry
    point names a `MetricInfo`), which spawned study workers find too."""

    kind = "metric"
    group = "stlopt.metrics"
    entry_type = MetricInfo

    # the metric every evaluation is also scored by: its sign is the Boolean verdict, so
    # its values are one scale across runs that optimised different metrics
    common = "space"

    def differentiable(self) -> tuple[str, ...]:
        return tuple(n for n, m in self.items() if m.differentiable)

    def audited(self) -> tuple[str, ...]:
        return tuple(n for n, m in self.items() if m.audited)

    def register(self, info: MetricInfo) -> None:
        unknown = set(info.claims) - set(CLAIM_NAMES)
        if unknown:
            raise ValueError(f"unknown claim names {sorted(unknown)}; use {CLAIM_NAMES}")
        super().register(info)


METRICS = MetricRegistry()


_TABLE_I = {  # docs/semantics.md section 6: weakly smooth, sound, converges, shadow, scale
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
        reference="stlopt.semantics.reference:MinMax",
        laws=ALL_LAWS,
        min_max=True,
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
        differentiable=False,
        reference="stlopt.semantics.reference:Time",
        laws=ALL_LAWS,
        window_local=False,
        online="time robustness reads to the end of the current run of equal truth values, "
               "arbitrarily far ahead: no bounded window determines it",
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
        reference="stlopt.semantics.reference:LSE",
        laws=ALL_LAWS,
    )
)
METRICS.register(
    MetricInfo(
        name="smooth",
        target="stlopt.semantics.smooth:Smooth",
        summary="Boltzmann mean for OR, log-sum-exp for AND, on the negation normal form",
        source="Gilpin, Kurtz & Lin 2020",
        param_specs=(positive("k_or", 10.0, "sharpness of OR / eventually, the soft max "
                              "(Boltzmann mean); old name k1"),
                     positive("k_and", 10.0, "sharpness of AND / always, the soft min "
                              "(log-sum-exp); old name k2")),
        claims=_claims("smooth"),
        reference="stlopt.semantics.reference:Smooth",
        aliases={"k1": "k_or", "k2": "k_and"},
        # on the NNF a negation is pushed onto the predicates: rho(!phi) is
        # rho(nnf(!phi)), not -rho(phi) (docs/semantics.md 5.4); the NNF's identities hold
        laws=ALL_LAWS - {"negation"},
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
        reference="stlopt.semantics.reference:AGM",
        audit_params={"scale": 4.0},
        # OR is not -AND(-r) where an argument is exactly 0 (docs/semantics.md 5.5): no
        # De Morgan, dualities or NNF there; release is until's dual by definition
        laws=frozenset({"negation", "double_negation", "release_dual"}),
        needs_bounds=True,
    )
)
METRICS.register(
    MetricInfo(
        name="avg",
        target="stlopt.semantics.avg:Avg",
        summary="averaged eventually / always (no nested temporal operators, no until)",
        source="Akazaki & Hasuo 2015",
        claims=_claims("avg"),
        differentiable=False,
        fragment="stlopt.semantics.avg:in_fragment",
        reference="stlopt.semantics.reference:Avg",
        laws=ALL_LAWS,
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
        reference="stlopt.semantics.reference:NEW",
        laws=ALL_LAWS,
    )
)
