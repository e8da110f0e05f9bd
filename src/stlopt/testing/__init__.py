"""Conformance suites: the contracts every plug-in of an extension point is held to.

Modelled on ``optuna.testing`` and Gymnasium's ``check_env``: one plain function per
extension point, which a plug-in's author calls on their plug-in in one line (and
stlopt's own tests call on every registered implementation)::

    from stlopt.testing import check_metric, check_optimizer, check_env, \\
        check_parameterization

    check_metric("mine")          # a registered name, or the MetricInfo itself
    check_optimizer("mine")
    check_env("mine", task=my_task)
    check_parameterization("mine")

Each returns a report, check name -> ``"ok"`` or ``"n/a: why"`` (a capability the
registry entry does not declare, an extra that is not installed), and raises
`ContractError`, an ``AssertionError``, at the first contract broken, saying which
plug-in, which contract, where and by how much. ``checks=[...]`` runs some only; the
check names are the keys of `METRIC_CHECKS`, `OPTIMIZER_CHECKS`, `ENV_CHECKS` and
`PARAMETERIZATION_CHECKS`, so a pytest suite can parametrize over them::

    @pytest.mark.parametrize("check", stlopt.testing.METRIC_CHECKS)
    def test_my_metric(check):
        stlopt.testing.check_one(stlopt.testing.check_metric, "mine", check)

(`check_one` turns "n/a" into ``pytest.skip``). What each suite checks is in its
module's docstring.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ._contract import ContractError, NotApplicable, Report
from .envs import ENV_CHECKS, check_env
from .metrics import METRIC_CHECKS, check_metric
from .optimizers import OPTIMIZER_CHECKS, check_optimizer
from .parameterizations import PARAMETERIZATION_CHECKS, check_parameterization

__all__ = ["ContractError", "NotApplicable", "Report", "check_metric", "check_optimizer",
           "check_env", "check_parameterization", "check_one", "METRIC_CHECKS",
           "OPTIMIZER_CHECKS", "ENV_CHECKS", "PARAMETERIZATION_CHECKS"]


def check_one(suite: Callable[..., Report], name: Any, check: str, **kw: Any) -> str:
    """Run one ``check`` of ``suite`` on ``name``; under pytest, a check that does not
    apply is a skip (with its reason) instead of a pass."""
    outcome = suite(name, checks=[check], **kw)[check]
    if outcome.startswith("n/a"):
        try:
            import pytest
        except ModuleNotFoundError:
            return outcome
        pytest.skip(outcome)
    return outcome
