"""The environment suite over every registered environment (each through the first
packaged task that runs on it), and on broken toys it must catch."""

from __future__ import annotations

import numpy as np
import pytest

import stlopt
from stlopt.envs import ENVIRONMENTS, EnvInfo, number
from stlopt.tasks.files import task_from_toml
from stlopt.testing import ENV_CHECKS, ContractError, check_env, check_one
from stlopt.testing.envs import task_for


@pytest.mark.parametrize("check", ENV_CHECKS)
@pytest.mark.parametrize("env", list(ENVIRONMENTS))
def test_every_registered_environment(env, check):
    assert task_for(env) is not None, f"no packaged task runs on {env!r}"
    assert check_one(check_env, env, check) == "ok"


def test_noise_is_seeded():
    report = check_env("planar", settings={"noise": 0.05}, noisy=True)
    assert report["determinism"] == "ok" and report["batch"].startswith("n/a: batch = loop")
    # noise-free settings claimed noisy: two seeds give one trace, which the suite says
    with pytest.raises(ContractError, match=r"'determinism' contract: with noisy settings "
                       r".*seeds 0 and 1 give the same trace"):
        check_env("planar", checks=["determinism"], noisy=True)


# ------------------------------------------------------------ broken toys
class Line:
    """x = a + b t (y too, unless told not to), optionally with noise."""

    def __init__(self, *, duration: float = 2.0, noise: float = 0.0, bounds=None):
        self.duration, self.noise, self.bounds = duration, noise, dict(bounds or {})

    def x(self, params, rng):
        params = np.asarray(params, dtype=float)
        t = np.arange(round(self.duration * 10) + 1) / 10
        x = params[..., :1] + params[..., 1:2] * t
        return x + (self.noise * rng.normal(size=x.shape) if self.noise else 0.0)

    def channels_of(self, x):
        return {"x": x, "y": -x}

    def run(self, params, seed=None):
        x = self.x(params, np.random.default_rng(seed))
        return stlopt.Trace.from_arrays(dt=0.1, bounds=self.bounds, **self.channels_of(x))

    def run_batch(self, params, seed=None):
        return self.run(params, seed)


class OneChannel(Line):
    def channels_of(self, x):
        return {"x": x}


class BatchOff(Line):
    def run_batch(self, params, seed=None):
        tr = self.run(params, seed)
        return stlopt.Trace.from_arrays(dt=0.1, x=tr["x"] + 1e-6, y=tr["y"])


class Unseeded(Line):
    def run(self, params, seed=None):
        return super().run(params, None)  # a fresh generator every run: the seed is lost


class NoNoiseSetting(Line):
    def __init__(self, *, duration: float = 2.0, bounds=None):
        super().__init__(duration=duration, bounds=bounds)


TASK = """
[task]
name = "line"
environment = "{env}"
spec = "F[0, 2] x > 0.8"
[[parameter]]
name = "a"
lower = 0.0
upper = 1.0
nominal = 0.5
[[parameter]]
name = "b"
lower = 0.0
upper = 1.0
nominal = 0.5
[environments.{env}]
noise = {noise}
"""


def _toy(name, cls, noise=0.0, default_noise=0.0, batched=True):
    info = EnvInfo(name, cls, "a broken toy", channels=("x", "y"), n_params=2, batched=batched,
                   settings=(number("duration", 2.0, lambda v: v > 0, "> 0"),
                             number("noise", default_noise, lambda v: v >= 0, ">= 0")))
    return info, noise


@pytest.mark.parametrize(("toy", "check", "message"), [
    (_toy("t-line", Line), None, None),
    (_toy("t-channels", OneChannel), "channels",
     r"environment 't-channels' fails the 'channels' contract: parameter set 0: the trace has "
     r"channels \['x'\], the entry declares \['x', 'y'\] \(missing: \['y'\]"),
    (_toy("t-batch", BatchOff), "batch",
     r"'batch' contract: row 0 of run_batch against run: channel x differs by 1e-06"),
    (_toy("t-undeclared", Line, batched=False), "batch",
     r"'batch' contract: the environment has run_batch, but its entry does not declare "
     r"batched=True"),
    (_toy("t-seed", Unseeded, noise=0.1), "determinism",
     r"'determinism' contract: two runs of parameter set 0 with seed 0: channel x differs"),
    (_toy("t-settings", NoNoiseSetting), "settings",
     r"'settings' contract: the environment cannot be made with the task's settings .*"
     r"TypeError: .*unexpected keyword argument 'noise'"),
    (_toy("t-default", Line, default_noise=-1.0), "settings",
     r"'settings' contract: setting 'noise': its declared default -1.0 is refused"),
])
def test_the_suite_fails_a_broken_environment(toy, check, message):
    (info, noise) = toy
    ENVIRONMENTS.register(info)
    try:
        task = task_from_toml(TASK.format(env=info.name, noise=noise))
    finally:
        ENVIRONMENTS.unregister(info.name)
    if check is None:  # the unbroken toy passes every check
        assert set(check_env(info, task=task).values()) == {"ok"}
        return
    with pytest.raises(ContractError, match=message):
        check_env(info, task=task, checks=[check])
    assert info.name not in ENVIRONMENTS
