"""A metric, an environment and an optimiser added from outside stlopt (here: from this
file alone) reach every part that uses them: evaluator, naive reference, CLI, runs,
studies, summary and the property audit. Nothing else in the repository names them."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

import stlopt
from stlopt.cli import main
from stlopt.envs import ENVIRONMENTS, EnvInfo, number
from stlopt.optim import OPTIMIZERS, OptimizerInfo
from stlopt.optim.base import OptimizerBase
from stlopt.properties import audit
from stlopt.properties.generate import random_formula, random_trace_arrays
from stlopt.semantics import METRICS
from stlopt.semantics.base import MinMaxSemantics
from stlopt.semantics.reference import MinMax
from stlopt.semantics.registry import MetricInfo
from stlopt.study import RunConfig, run_optimization
from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store
from stlopt.study.summary import summarize
from stlopt.tasks.files import task_from_toml

from naive import naive_signal


# ---------------------------------------------------------------- a toy metric
class TanhSpace(MinMaxSemantics):
    """Space robustness of tanh-squashed predicates: bounded, sound, not scale-invariant."""

    name = "tanh"

    def predicate(self, xp, value, ctx):
        return xp.tanh(value)


class TanhReference(MinMax):
    def normalise(self, v, scale):
        return math.tanh(v)


# ---------------------------------------------------------------- a toy environment
class Line:
    """x(t) = a + b t over ``duration`` seconds at 10 Hz."""

    name = "line"
    channels = ("x",)

    def __init__(self, *, duration: float = 2.0, bounds=None) -> None:
        self.duration, self.bounds = duration, dict(bounds or {})

    def run(self, params, seed=None):
        t = np.arange(round(self.duration * 10) + 1) / 10
        return stlopt.Trace.from_arrays(dt=0.1, x=params[0] + params[1] * t, bounds=self.bounds)

    def run_batch(self, params, seed=None):
        raise NotImplementedError


LINE_TASK = """
[task]
name = "line-up"
environment = "line"
spec = "F[1, 2] x > 0.8 & G[0, 0.5] x < 0.5"
[[parameter]]
name = "a"
lower = 0.0
upper = 1.0
nominal = 0.9
[[parameter]]
name = "b"
lower = 0.0
upper = 1.0
nominal = 0.0
[channels]
x = [0.0, 3.0]
[environments.line]
duration = 2.0
"""


# ---------------------------------------------------------------- a toy optimiser
class Halton(OptimizerBase):
    """The nominal, then a 2-3 Halton sequence: deterministic, no dependency."""

    name = "halton"

    def __init__(self, dim, *, seed, x0=None):
        super().__init__(dim, seed=seed, x0=x0)
        self.i = seed

    def ask(self):
        if self.x0 is not None and self.i == self.seed:
            self.i += 1
            return self.x0.copy()
        self.i += 1
        out = []
        for base in (2, 3, 5, 7, 11, 13, 17, 19, 23)[: self.dim]:
            f, r, n = 1.0, 0.0, self.i
            while n:
                f /= base
                r += f * (n % base)
                n //= base
            out.append(r)
        return np.array(out)

    def tell(self, x, y, grad=None):
        pass


@pytest.fixture
def plugins():
    METRICS.register(MetricInfo("tanh", target=TanhSpace, summary="tanh of space",
                                source="a test", claims={"sound": True},
                                reference=TanhReference))
    ENVIRONMENTS.register(EnvInfo("line", Line, "a straight line", channels=("x",), n_params=2,
                                  settings=(number("duration", 2.0, lambda v: v > 0,
                                                   "a finite number of seconds > 0"),)))
    OPTIMIZERS.register(OptimizerInfo("halton", Halton, "a Halton sequence"))
    yield
    METRICS.unregister("tanh")
    ENVIRONMENTS.unregister("line")
    OPTIMIZERS.unregister("halton")


def test_toy_metric_through_evaluator_and_naive_reference(plugins):
    tr = stlopt.Trace.from_arrays(dt=0.5, x=[0.1, 0.9, 0.3])
    assert stlopt.robustness("F[0, 1] x > 0.5", tr, "tanh") == pytest.approx(math.tanh(0.4))
    assert METRICS["tanh"].differentiable and METRICS["tanh"].audited
    rng, nrng = random.Random(3), np.random.default_rng(3)
    for _ in range(30):
        f = random_formula(rng, depth=3, dt=0.5)
        data = random_trace_arrays(nrng, int(nrng.integers(2, 25)))
        got = stlopt.robustness(f, stlopt.Trace.from_arrays(dt=0.5, **data), "tanh", at="all")
        want = naive_signal(f, data, 0.5, "tanh")
        np.testing.assert_allclose(got.values, want, rtol=1e-12, atol=1e-12)
    import torch

    xt = torch.tensor([0.1, 0.9, 0.3], dtype=torch.float64, requires_grad=True)
    stlopt.robustness("F[0, 1] x > 0.5", stlopt.Trace.from_arrays(dt=0.5, x=xt), "tanh").backward()
    assert xt.grad[1] == pytest.approx(1 - math.tanh(0.4) ** 2)


def test_toy_metric_in_the_cli_and_the_audit(plugins, tmp_path, capsys):
    csv = tmp_path / "t.csv"
    csv.write_text("t,x\n0,0.1\n0.5,0.9\n1,0.3\n")
    assert main(["eval", "F[0, 1] x > 0.5", str(csv), "--metric", "all"]) == 0
    row = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("tanh"))
    assert float(row.split()[1]) == pytest.approx(math.tanh(0.4), abs=1e-6)
    (cell,) = audit(("tanh",), samples=30, properties=("sound",))
    assert cell.verdict is True and cell.counterexamples == 0 and cell.claimed is True
    assert "tanh" in METRICS.audited()


def test_toy_environment_task_cli_and_optimiser(plugins, tmp_path, capsys):
    task = task_from_toml(LINE_TASK)
    assert not stlopt.satisfied(task.formula, task.make_env().run(task.nominal))
    path = tmp_path / "line.toml"
    path.write_text(LINE_TASK)
    assert main(["simulate", str(path)]) == 0
    assert "line-up on line" in capsys.readouterr().out
    with pytest.raises(stlopt.Error, match="environment 'line' takes 2 parameters"):
        task_from_toml(LINE_TASK.replace('[[parameter]]\nname = "b"', '[[parameter]]\nname = "b"'
                                         '\nlower = 0.0\nupper = 1.0\nnominal = 0.0\n'
                                         '[[parameter]]\nname = "c"'))
    with pytest.raises(stlopt.Error, match="parameter 'duration' of environment 'line'"):
        task_from_toml(LINE_TASK.replace("duration = 2.0", "duration = -2.0"))
    result = run_optimization(RunConfig(task, "tanh", "halton", seed=0, budget=12))
    assert result.first_success is not None  # a = 0.3, b = 0.5 or so reaches 0.8 by 1 s
    assert main(["optimize", str(path), "--metric", "space", "--optimizer", "halton",
                 "--budget", "5", "--no-progress", "--json"]) == 0


def test_toy_plugins_in_a_study(plugins, tmp_path):
    path = tmp_path / "line.toml"
    path.write_text(LINE_TASK)
    study = study_from_toml('[study]\nname = "toys"\ntask = "line.toml"\nbudget = 6\n'
                            'seeds = 2\nmetrics = ["space", "tanh"]\n'
                            'optimizers = ["halton", "random"]\n', base=tmp_path)
    result = run_study(study, tmp_path / "r.db", executor="inline", progress=False)
    assert result["failed"] == [] and result["runs"] == 8
    with Store(tmp_path / "r.db", readonly=True) as store:
        cells = {(c.metric, c.optimizer): c for c in summarize(store)}
        ev = store.evaluations(store.runs()[0]["id"])[0]
    assert set(cells) == {("space", "halton"), ("space", "random"), ("tanh", "halton"),
                          ("tanh", "random")}
    assert ev.values["tanh"] == pytest.approx(math.tanh(ev.values["space"]))
