"""What the conformance suites share: the failure type, "does not apply", the runner.

A suite is an ordered mapping of check name -> function. `run_suite` runs the chosen
checks in order and returns, per check, ``"ok"`` or ``"n/a: <why>"`` (a capability the
registry entry does not declare, an extra that is not installed); a check that fails
raises `ContractError`, an `AssertionError`, so a plain ``assert``-style test runner
(pytest, unittest) reports it as a failure with the message saying which plug-in,
which contract and by how much.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["ContractError", "NotApplicable", "run_suite", "Report"]

Report = dict[str, str]  # check -> "ok" | "n/a: why"


class ContractError(AssertionError):
    """A plug-in breaks a contract of its extension point."""


class NotApplicable(Exception):
    """The check does not apply to this plug-in (raised with the reason)."""


def run_suite(kind: str, name: str, checks: Mapping[str, Callable[..., None]],
              selected: Iterable[str] | None, *args: Any) -> Report:
    """Run ``selected`` checks (all when None) in the suite's order with ``args``."""
    wanted = list(checks) if selected is None else list(selected)
    unknown = [c for c in wanted if c not in checks]
    if unknown:
        raise ValueError(f"unknown {kind} check(s) {', '.join(unknown)}; checks: "
                         f"{', '.join(checks)}")
    report: Report = {}
    for check in checks:
        if check not in wanted:
            continue
        try:
            checks[check](*args)
        except NotApplicable as exc:
            report[check] = f"n/a: {exc}"
        except ContractError as exc:
            raise ContractError(f"{kind} {name!r} fails the {check!r} contract: {exc}") from None
        else:
            report[check] = "ok"
    return report


def fail(message: str) -> ContractError:
    return ContractError(message)


def max_diff(a: Any, b: Any) -> tuple[float, int]:
    """The largest |a - b| over finite entries and its flat index (0.0, -1 if equal);
    entries infinite in one and not the other (or NaN) count as infinite."""
    import numpy as np

    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore"):  # inf - inf: counted as infinite below
        d = np.where(same, 0.0, np.abs(a - b))
    d = np.where(np.isnan(d), np.inf, d)
    if d.size == 0 or not d.any():
        return 0.0, -1
    i = int(np.argmax(d))
    return float(d[i]), i


def exceeds(got: Any, want: Any, rtol: float) -> tuple[float, int, float] | None:
    """(difference, flat index, tolerance) where ``got`` leaves ``want`` by more than
    ``rtol`` times the larger of 1 and ``want``'s largest finite magnitude; else None."""
    import numpy as np

    want = np.asarray(want, dtype=float)
    d, i = max_diff(got, want)
    tol = rtol * max(1.0, float(np.max(np.abs(want[np.isfinite(want)]), initial=0.0)))
    return (d, i, tol) if d > tol else None


def registered(registry: Any, info_type: type, item: Any, kind: str) -> tuple[Any, bool]:
    """The entry to check: a name is looked up; an entry (``info_type``) not yet in the
    registry is registered for the check (True: the caller unregisters it after), one
    that is, must be that very entry (a different one of the same name is refused)."""
    if not isinstance(item, info_type):
        return registry[item], False
    if item.name in registry:
        if registry[item.name] is not item:
            raise ValueError(f"another {kind} is registered as {item.name!r}")
        return item, False
    registry.register(item)
    return item, True
