"""Declared, validated options: the parameters of metrics and optimisers.

A component declares its options as `Param` values (default, check, requirement
text); `resolve` fills in defaults and turns an unknown name or a bad value into a
`ParameterError` that lists the valid options, so the CLI, study files and the
Python API report a mistake the same way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from .errors import Error, did_you_mean
from .registry import Registry  # kept importable from here

__all__ = ["Param", "ParameterError", "positive", "optional_positive", "mapping", "choice",
           "integer", "resolve", "describe", "Registry"]


class ParameterError(Error, ValueError):
    """An option (a metric parameter, an optimiser setting) that is unknown or out of range."""


@dataclass(frozen=True)
class Param:
    """One option: default, a validity check and how to state it."""

    name: str
    default: Any
    check: Callable[[Any], bool]
    requirement: str  # e.g. "a finite number > 0", shown in errors
    doc: str = ""
    cast: Callable[[Any], Any] = float


def positive(name: str, default: float | None, doc: str = "") -> Param:
    return Param(name, default, lambda v: math.isfinite(v) and v > 0, "a finite number > 0", doc)


def optional_positive(name: str, doc: str = "") -> Param:
    """A number > 0 or None (None: the component derives it, e.g. AGM's scale)."""
    return Param(name, None, lambda v: v is None or (math.isfinite(v) and v > 0),
                 "a finite number > 0", doc, lambda v: None if v is None else float(v))


def mapping(name: str, doc: str = "") -> Param:
    """A mapping of names to numbers > 0, or None."""
    def cast(v: Any) -> dict[str, float] | None:
        if v is None:
            return None
        if not isinstance(v, Mapping):
            raise TypeError(v)
        return {str(k): float(x) for k, x in v.items()}

    return Param(name, None, lambda v: v is None or all(math.isfinite(x) and x > 0
                                                         for x in v.values()),
                 "a mapping of predicate text to a finite number > 0", doc, cast)


def choice(name: str, default: str, options: tuple[str, ...], doc: str = "") -> Param:
    return Param(name, default, lambda v: v in options, "one of " + ", ".join(options), doc, str)


def _int(v: Any) -> int:
    if isinstance(v, float) and not v.is_integer():
        raise ValueError(v)
    return int(v)


def integer(name: str, default: int | None, minimum: int, doc: str = "") -> Param:
    return Param(name, default, lambda v: v is None or v >= minimum,
                 f"an integer >= {minimum}", doc, lambda v: None if v is None else _int(v))


def describe(specs: tuple[Param, ...]) -> str:
    return ", ".join(f"{p.name} (default {p.default!r}, {p.requirement})" for p in specs)


def resolve(owner: str, specs: tuple[Param, ...], given: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults overlaid with ``given``, each checked; ``owner`` names the component
    in messages (``"metric 'lse'"``)."""
    by_name = {p.name: p for p in specs}
    out = {p.name: p.default for p in specs}
    for key, raw in given.items():
        if key not in by_name:
            if not by_name:
                raise ParameterError(f"{owner} takes no parameters, got {key}={raw!r}")
            hint = did_you_mean(key, by_name)
            raise ParameterError(f"unknown parameter {key!r} for {owner}{hint}; "
                                 f"valid parameters: {describe(specs)}")
        spec = by_name[key]
        try:
            value = spec.cast(raw)
            # True is the integer 1 to Python, not a number anyone means
            ok = spec.check(value) and not (isinstance(raw, bool)
                                            and not isinstance(spec.default, bool))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ParameterError(f"parameter {key!r} of {owner} must be {spec.requirement}, "
                                 f"got {raw!r}")
        out[key] = value
    return out
