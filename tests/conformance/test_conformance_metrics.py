"""The metric suite over every registered metric, and on broken toys it must catch."""

from __future__ import annotations

import pytest

from stlopt.semantics import METRICS, MetricInfo
from stlopt.semantics.base import MinMaxSemantics
from stlopt.testing import METRIC_CHECKS, ContractError, check_metric, check_one

# the seed paper's Table I claims soundness for these; the property audit refutes it
# (docs/semantics.md section 6): the claim stays in the registry, the suite says so
REFUTED = {("smooth", "sound"): "smooth is sound one way only: negative on satisfying "
                                "traces (docs/semantics.md section 6)",
           ("agm", "sound"): "AGM can be negative on a satisfying trace at an exact 0 "
                             "(docs/semantics.md section 6)"}
CASES = [pytest.param(m, c, marks=pytest.mark.xfail(strict=True, reason=REFUTED[m, c],
                                                    raises=ContractError))
         if (m, c) in REFUTED else pytest.param(m, c)
         for m in METRICS for c in METRIC_CHECKS]


@pytest.mark.parametrize(("metric", "check"), CASES)
def test_every_registered_metric(metric, check):
    assert check_one(check_metric, metric, check) == "ok"


def test_the_report_says_what_does_not_apply():
    report = check_metric("time", checks=["torch", "monitor", "sound"])
    assert report["torch"].startswith("n/a: the entry is not differentiable")
    assert report["monitor"].startswith("n/a: not monitorable: time robustness reads")
    assert report["sound"] == "n/a: the entry does not claim soundness"
    with pytest.raises(ValueError, match=r"unknown metric check.*batchh"):
        check_metric("space", checks=["batchh"])


# ------------------------------------------------------------ broken toys
class BatchDependent(MinMaxSemantics):
    """Space robustness, off by 0.01 when the trace is a batch."""

    def predicate(self, xp, value, ctx):
        return value + 0.01 * (value.ndim > 1)


class BadNegation(MinMaxSemantics):
    def neg(self, xp, x):
        return 0.125 - x


class Optimistic(MinMaxSemantics):
    def predicate(self, xp, value, ctx):
        return value + 0.5


class Unsigned(MinMaxSemantics):
    def predicate(self, xp, value, ctx):
        return abs(value)


class NumpyOnly(MinMaxSemantics):
    def predicate(self, xp, value, ctx):
        import numpy as np

        return np.tanh(value)


def _toy(name, cls, **kw):
    return MetricInfo(name, target=cls, summary="a broken toy", source="a test", **kw)


@pytest.mark.parametrize(("toy", "check", "message"), [
    (_toy("t-batch", BatchDependent), "batch",
     r"metric 't-batch' fails the 'batch' contract: row 0 of a batch of 3 traces against the "
     r"trace alone: differs by 0.01 \(tolerance"),
    (_toy("t-neg", BadNegation, laws=frozenset({"negation"})), "negation",
     r"'negation' contract: rho\(!phi\) against -rho\(phi\): differs by 0.125"),
    (_toy("t-sound", Optimistic, claims={"sound": True}), "sound",
     r"'sound' contract: claims soundness, but \d+ of \d+ cases have the wrong sign "
     r"\(positive on a violating trace: [1-9]"),
    (_toy("t-sign", Unsigned), "constants",
     r"'constants' contract: the constant predicate -1.5 > 0 has values \[1.5, "),
    (_toy("t-torch", NumpyOnly), "torch",
     r"'torch' contract: evaluating on torch tensors raised"),
])
def test_the_suite_fails_a_broken_metric(toy, check, message):
    with pytest.raises(ContractError, match=message):
        check_metric(toy, checks=[check])
    assert toy.name not in METRICS  # registered for the check only
    # the same toy passes the contracts it does not break
    other = [c for c in ("signal", "batch") if c != check]
    assert set(check_metric(toy, checks=other).values()) == {"ok"}
