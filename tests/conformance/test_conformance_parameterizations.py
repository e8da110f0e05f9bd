"""The parameterisation suite over every registered kind and every packaged task's own
parameterisation, and on broken toys it must catch."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from stlopt.tasks import packaged_task, packaged_tasks
from stlopt.tasks.parameterization import (
    PARAMETERIZATIONS,
    Parameterization,
    ParameterizationInfo,
)
from stlopt.testing import PARAMETERIZATION_CHECKS, ContractError, check_parameterization


@pytest.mark.parametrize("kind", list(PARAMETERIZATIONS))
def test_every_registered_kind(kind):
    assert set(check_parameterization(kind).values()) == {"ok"}


@pytest.mark.parametrize("name", packaged_tasks())
def test_every_packaged_task(name):
    assert set(check_parameterization(packaged_task(name)).values()) == {"ok"}


def test_a_waypoint_table_with_fixed_values_and_durations():
    table = {"segments": 2, "axes": ["x", "y", "z"], "durations": [1.0, 2.0],
             "fixed": {"z1": 0.4, "z2": 0.4}}
    report = check_parameterization("waypoints", table=table, bounds={"x1": (-1.0, 1.0)})
    assert list(report) == list(PARAMETERIZATION_CHECKS) and set(report.values()) == {"ok"}


# ------------------------------------------------------------ broken toys
@dataclass(frozen=True)
class Scaled(Parameterization):
    """(p1, p2, p3) * scale, fed as the parameters."""

    kind = "t-scaled"
    scale: float = 1.0

    def inputs(self):
        return ("p1", "p2", "p3")

    def describe(self):
        return {"kind": self.kind, "scale": self.scale}

    @classmethod
    def from_table(cls, table, param_names):
        return cls(scale=float(table.get("scale", 1.0)))

    def __call__(self, params, param_names):
        return params * self.scale


class ForgetsScale(Scaled):
    kind = "t-forgets"

    def describe(self):
        return {"kind": self.kind}


class IgnoresP3(Scaled):
    kind = "t-ignores"

    def __call__(self, params, param_names):
        out = params * self.scale
        out[..., 2] = 1.0
        return out


class AcceptsAnything(Scaled):
    kind = "t-lax"

    def check(self, param_names):
        pass


class RowWise(Scaled):
    kind = "t-rows"

    def __call__(self, params, param_names):
        return params * self.scale + 0.5 * (np.ndim(params) > 1)


class Infinite(Scaled):
    kind = "t-inf"

    def __call__(self, params, param_names):
        return params * self.scale / (params - 0.5)


def _toy(cls):
    return ParameterizationInfo(cls.kind, cls, "a broken toy", example={"scale": 2.0})


@pytest.mark.parametrize(("toy", "check", "message"), [
    (_toy(Scaled), None, None),
    (_toy(ForgetsScale), "round_trip",
     r"parameterization 't-forgets' fails the 'round_trip' contract: the rebuilt "
     r"parameterisation's input: the input differs by 0.5"),
    (_toy(IgnoresP3), "reads_all",
     r"'reads_all' contract: changing parameter 'p3' from .* does not change the input"),
    (_toy(AcceptsAnything), "names",
     r"'names' contract: check\(\) accepts the parameters without 'p1', which it reads"),
    (_toy(RowWise), "batch",
     r"'batch' contract: row 0 of a batch of 7 against the vector alone: the input differs "
     r"by 0.5"),
    (_toy(Infinite), "bounds",
     r"'bounds' contract: at parameters \[0.5, 0.5, 0.5\] in their bounds, the input is not "
     r"finite"),
])
def test_the_suite_fails_a_broken_parameterization(toy, check, message):
    if check is None:
        assert set(check_parameterization(toy).values()) == {"ok"}
        return
    with pytest.raises(ContractError, match=message):
        check_parameterization(toy, checks=[check])
    assert toy.name not in PARAMETERIZATIONS
