"""The optimiser suite over every registered optimiser (through the run loop, as a
study runs them), and on broken toys it must catch."""

from __future__ import annotations

import numpy as np
import pytest

from stlopt.optim import OPTIMIZERS, OptimizerInfo
from stlopt.optim.base import OptimizerBase
from stlopt.testing import OPTIMIZER_CHECKS, ContractError, check_one, check_optimizer

# a real finding, not a tolerance: with its default budget (60) on 6 parameters NGOpt
# selects a deterministic algorithm, so the seeds of a study's ngopt runs change nothing
KNOWN = {("ngopt", "seeded"): "NGOpt selects a deterministic algorithm for 6 parameters and "
                              "budget 60: seeds 0 and 1 ask the same points"}
CASES = [pytest.param(n, c, marks=pytest.mark.xfail(strict=True, reason=KNOWN[n, c],
                                                    raises=ContractError))
         if (n, c) in KNOWN else pytest.param(n, c)
         for n in OPTIMIZERS for c in OPTIMIZER_CHECKS]


@pytest.mark.parametrize(("name", "check"), CASES)
def test_every_registered_optimizer(name, check):
    assert check_one(check_optimizer, name, check) == "ok"


# ------------------------------------------------------------ broken toys
class Uniform(OptimizerBase):
    """Seeded uniform points of ``[0, high]^d``."""

    high = 1.0

    def __init__(self, dim, *, seed, x0=None):
        super().__init__(dim, seed=seed, x0=x0)
        self.rng = np.random.default_rng(self.rng_seed(seed))

    def rng_seed(self, seed):
        return seed

    def ask(self):
        return self.rng.uniform(0.0, self.high, size=self.dim)

    def tell(self, x, y, grad=None):
        pass


class OutOfBox(Uniform):
    high = 1.2


class IgnoresSeed(Uniform):
    def rng_seed(self, seed):
        return 1234


class RemembersRuns(Uniform):
    """Seeds its generator by how many instances came before: a resumed run (a new
    instance) asks other points than the run it continues."""

    made = 0

    def rng_seed(self, seed):
        type(self).made += 1
        return seed + type(self).made


class WantsGradient(Uniform):
    """Needs gradients, but its entry does not say so: the run loop gives it none."""

    needs_gradient = True  # a class attribute the run loop does not read

    def tell(self, x, y, grad=None):
        if grad is None:
            raise ValueError("told no gradient")


def _toy(name, cls):
    return OptimizerInfo(name, cls, "a broken toy")


@pytest.mark.parametrize(("toy", "check", "message"), [
    (_toy("t-box", OutOfBox), "box",
     r"optimizer 't-box' fails the 'box' contract: evaluation \d+: coordinate \d of the asked "
     r"point is 1\.[01]\d*, outside \[0, 1\] by 0\.[01]"),
    (_toy("t-seed", IgnoresSeed), "seeded",
     r"'seeded' contract: seeds 0 and 1 ask the same 8 points: the seed is ignored"),
    (_toy("t-resume", RemembersRuns), "resume",
     r"'resume' contract: the run loop refused or stopped the run: resume: evaluation 1 of "
     r"the stored run does not match what the optimiser asks now"),
    (_toy("t-grad", WantsGradient), "declared",
     r"'declared' contract: the class sets needs_gradient = True, its entry False: the run "
     r"loop reads the entry only"),
    (_toy("t-grad2", WantsGradient), "box",
     r"'box' contract: the run raised ValueError: told no gradient"),
])
def test_the_suite_fails_a_broken_optimizer(toy, check, message):
    with pytest.raises(ContractError, match=message):
        check_optimizer(toy, checks=[check])
    assert toy.name not in OPTIMIZERS  # registered for the check only


def test_a_plain_uniform_optimizer_passes():
    assert check_optimizer(_toy("t-ok", Uniform)) == {c: "ok" for c in OPTIMIZER_CHECKS}


def test_an_optimizer_whose_dependency_is_missing_is_not_applicable(tmp_path, monkeypatch):
    (tmp_path / "needs_missing.py").write_text("import not_installed_xyz  # noqa\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    report = check_optimizer(_toy("t-missing", "needs_missing:Peer"))
    assert list(report) == list(OPTIMIZER_CHECKS)
    assert set(report.values()) == {"n/a: Peer (needs_missing) needs the Python module "
                                    "not_installed_xyz, which is not installed"}
