"""A metric's capabilities are fields of its registry entry, and the monitor, the step
reward, dense time and the CLI read them there: a copy of space robustness under a new
name, with one capability changed, behaves by its entry, not by its name."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from stlopt import METRICS, Monitor
from stlopt.monitor import MonitorError


@pytest.fixture
def copy_of_space():
    made: list[str] = []

    def make(name: str, **fields: object) -> str:
        METRICS.register(dataclasses.replace(METRICS["space"], name=name, **fields))
        made.append(name)
        return name

    yield make
    for name in made:
        METRICS.unregister(name)


def test_the_monitor_reads_online_and_min_max_from_the_entry(copy_of_space):
    refused = copy_of_space("toy-offline", online="it reads the whole episode")
    with pytest.raises(MonitorError, match=r"toy-offline.*it reads the whole episode"):
        Monitor("F[0, 1] x > 0", refused, dt=1.0)
    # the same values either way; only the route differs
    streamed = Monitor("F[0, 2] x > 0", copy_of_space("toy-minmax"), dt=1.0)
    windowed = Monitor("F[0, 2] x > 0", copy_of_space("toy-soft", min_max=False), dt=1.0)
    assert (streamed.route, windowed.route) == ("streaming", "window")
    with pytest.raises(MonitorError, match="streaming route serves"):
        Monitor("F[0, 2] x > 0", "toy-soft", dt=1.0, route="streaming")
    x = np.array([-1.0, 0.5, -2.0, 3.0, -1.0, -1.0])
    t = np.arange(x.size, dtype=float)
    a = [v.value for v in streamed.update_many(t, x=x)]
    b = [v.value for v in windowed.update_many(t, x=x)]
    assert a == b == [0.5, 3.0, 3.0, 3.0]


def test_the_step_reward_reads_window_local_from_the_entry(copy_of_space):
    gymnasium = pytest.importorskip("gymnasium")
    from stlopt.gym_reward import STLReward

    env = gymnasium.make("MountainCarContinuous-v0")
    local = STLReward(env, "F[0, 1] position > 0", {"position": 0},
                      metric=copy_of_space("toy-local"), mode="step", dt=1.0)
    whole = STLReward(env, "F[0, 1] position > 0", {"position": 0},
                      metric=copy_of_space("toy-global", window_local=False), mode="step",
                      dt=1.0)
    assert local._local and not whole._local


def test_dense_time_reads_min_max_from_the_entry(copy_of_space, tmp_path, capsys):
    from stlopt.cli import main

    log = tmp_path / "log.csv"
    log.write_text("t,x\n0,1\n0.5,2\n1.7,-1\n")
    copy_of_space("toy-soft", min_max=False)
    copy_of_space("toy-minmax")
    assert main(["eval", "F[0, 1] x > 0", str(log), "--metric", "toy-soft",
                 "--interpolation", "hold"]) == 1
    assert "dense time" in capsys.readouterr().err
    assert main(["eval", "F[0, 1] x > 0", str(log), "--metric", "toy-minmax",
                 "--interpolation", "hold"]) == 0
    # the held value: the max of x over [0, 1] is 2
    assert re.search(r"toy-minmax +2 ", capsys.readouterr().out)
