"""Issue 25's "done when": a package outside stlopt adds a metric, an environment, an
optimiser and a parameterisation, each one module and one entry point (its
dist-info, written by `conftest.install`); every conformance suite picks each up from
the registries, and a study with spawned workers (`stlopt study --workers 2`, the
default process pool) runs on them. Nothing in stlopt names a toy."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from plugin_site import ENTRY_POINTS, install, registries

import stlopt
from stlopt.tasks.files import load_task
from stlopt.testing import (
    METRIC_CHECKS,
    check_env,
    check_metric,
    check_optimizer,
    check_parameterization,
)

TOYS = {name: group for group, (name, _) in ENTRY_POINTS.items()}


def test_the_registries_discover_the_toys(toy_plugins):
    regs = registries()
    for name, group in TOYS.items():
        assert name in list(regs[group]), (group, name)  # enumerated like a built-in
        assert regs[group][name].name == name
        assert not regs[group].broken
    assert sys.modules["stlopt_toys.metric"].__file__.startswith(str(toy_plugins))


def test_every_suite_picks_up_the_toys(toy_plugins):
    regs = registries()
    task = load_task(toy_plugins / "stlopt_toys" / "line.toml")
    assert task.parameterization.kind == "toy-polar" and task.environment == "toy-line"
    # the suites run over whatever the registries hold: the toys among the built-ins
    toys = {g: [n for n in regs[g] if n in TOYS] for g in regs}
    assert all(len(v) == 1 for v in toys.values()), toys
    (metric,) = toys["stlopt.metrics"]
    assert check_metric(metric) == {c: "ok" for c in METRIC_CHECKS}  # every one applies
    (env,) = toys["stlopt.environments"]
    assert set(check_env(env, task=task).values()) == {"ok"}
    assert check_env(env, task=task, settings={"noise": 0.1}, noisy=True)["determinism"] == "ok"
    (opt,) = toys["stlopt.optimizers"]
    assert set(check_optimizer(opt).values()) == {"ok"}
    assert set(check_optimizer(opt, task=task, metric=metric).values()) == {"ok"}
    (kind,) = toys["stlopt.parameterizations"]
    assert set(check_parameterization(kind).values()) == {"ok"}
    assert set(check_parameterization(task).values()) == {"ok"}


def test_the_toy_task_runs_its_parameterisation(toy_plugins):
    task = load_task(toy_plugins / "stlopt_toys" / "line.toml")
    r, theta = 0.5, 1.0
    tr = task.make_env().run(np.array([r, theta]))
    t = np.arange(21) / 10
    np.testing.assert_allclose(tr["x"], r * math.cos(theta) + r * math.sin(theta) * t)
    assert bool(stlopt.satisfied(task.formula, tr))  # x(0.5) = 0.48 < 0.5, x(2) = 1.11 > 0.8


def test_a_study_with_spawned_workers_runs_on_the_toys(tmp_path):
    """A fresh `stlopt study` process and its two spawned workers import stlopt alone:
    they find the toys through the entry points (before the metric and optimiser groups
    existed, the study file's "toy-tanh" was an unknown metric)."""
    site = install(tmp_path / "site")
    src = Path(stlopt.__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(src)])}
    db = tmp_path / "r.db"
    out = subprocess.run([sys.executable, "-m", "stlopt.cli", "study",
                          str(site / "stlopt_toys" / "study.toml"), "--workers", "2",
                          "--db", str(db), "--no-progress"],
                         capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "study toys: 8 runs (0 already done)" in out.stdout, out.stdout
    from stlopt.study.store import Store

    with Store(db, readonly=True) as store:
        runs = store.runs()
        assert len(runs) == 8 and {r["state"] for r in runs} == {"done"}
        assert {(r["metric"], r["optimizer"]) for r in runs} == {
            (m, o) for m in ("toy-tanh", "space") for o in ("toy-halton", "random")}
        for run in runs:
            evs = store.evaluations(run["id"])
            assert len(evs) == 4
            for ev in evs:  # the toy metric scored in the worker: tanh is monotone
                assert ev.values["toy-tanh"] == pytest.approx(math.tanh(ev.values["space"]),
                                                              rel=1e-12, abs=1e-15)
            if run["optimizer"] == "toy-halton":  # the toy optimiser asked them
                np.testing.assert_allclose(evs[0].params, [0.3, 0.0])  # the nominal first
                assert all(np.all((e.x >= 0) & (e.x < 1)) for e in evs)
