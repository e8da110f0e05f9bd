"""Plug-in environments as a new user writes them (issue 26, point 4): a factory
function that returns an environment, a ``**settings`` factory, and one that takes no
``bounds=``. Each was refused or silently lost the task's channel bounds before."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

import stlopt
from stlopt.envs import ENVIRONMENTS
from stlopt.tasks.files import task_from_toml
from stlopt.tasks.task import TaskError

MODULE = '''
import numpy as np
import stlopt


class Unicycle:
    """Drives at `speed` along a circle of turn rate `turn` (its one parameter)."""

    channels = ("x", "y")

    def __init__(self, speed):
        self.speed = speed

    def run(self, params, seed=None):
        (turn,) = params
        t = np.arange(101) * 0.1
        return stlopt.Trace.from_arrays(dt=0.1, x=self.speed * t * np.cos(turn * t),
                                        y=self.speed * t * np.sin(turn * t))


def make_env(**settings):
    return Unicycle(settings.get("speed", 0.1))


def make_fixed(speed=0.1):
    return Unicycle(speed)


def make_broken(speed=0.1):
    raise RuntimeError("no robot attached")
'''


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    name = "uni_plugin_" + tmp_path.name.replace("-", "_")
    (tmp_path / f"{name}.py").write_text(MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield name
    sys.modules.pop(name, None)
    for key in [k for k in ENVIRONMENTS._entries if k.startswith(name)]:
        del ENVIRONMENTS._entries[key]


def task_text(env: str, settings: str = "") -> str:
    return textwrap.dedent(f'''
        [task]
        name = "uni"
        environment = "{env}"
        spec = "G[0, 10] x < 0.9"

        [[parameter]]
        name = "turn"
        lower = 0.0
        upper = 1.0
        nominal = 0.0

        [channels]
        x = [-2.0, 2.0]
        y = [-2.0, 2.0]
        ''') + (f'\n[environments."{env}"]\n{settings}\n' if settings else "")


def test_a_factory_function_is_read_for_its_channels(plugin):
    task = task_from_toml(task_text(f"{plugin}:make_fixed", "speed = 0.2"))
    env = task.make_env()
    assert env.channels == ("x", "y")
    trace = env.run(task.nominal)
    assert trace["x"][-1] == pytest.approx(2.0)  # speed 0.2 (the setting) for 10 s


def test_a_settings_factory_gets_the_settings_it_accepts(plugin):
    task = task_from_toml(task_text(f"{plugin}:make_env", "speed = 0.05"))
    trace = task.make_env().run(task.nominal)
    assert trace["x"][-1] == pytest.approx(0.5)
    # its value, not an error: G x < 0.9 with x = 0.05 t, so min(0.9 - x) = 0.4
    assert stlopt.robustness(task.formula, trace) == pytest.approx(0.4)


def test_the_tasks_bounds_reach_a_factory_without_a_bounds_keyword(plugin):
    """AGM needs the bounds: before, a factory without ``bounds=`` dropped them, so
    AGM was n/a on the task's own [channels]."""
    task = task_from_toml(task_text(f"{plugin}:make_fixed"))
    trace = task.make_env().run(task.nominal)
    assert trace.bounds == {"x": (-2.0, 2.0), "y": (-2.0, 2.0)}
    # AGM's predicate 0.9 - x scaled by its largest |value| over x in [-2, 2], 2.9; x
    # passes 0.9 at t = 9 s, so G takes the arithmetic branch: the mean of min(0, r)
    x = 0.1 * np.arange(101) * 0.1
    expected = np.mean(np.minimum(0.0, (0.9 - x) / 2.9))
    assert stlopt.robustness(task.formula, trace, "agm") == pytest.approx(expected)
    batch = task.make_env().run_batch(np.array([[0.0], [0.5]]))
    assert batch.bounds["x"] == (-2.0, 2.0)


def test_a_factory_that_cannot_be_built_says_so(plugin):
    with pytest.raises(TaskError, match=r"declares no channels, and building it with its "
                                        r"defaults .* failed \(RuntimeError: no robot"):
        task_from_toml(task_text(f"{plugin}:make_broken"))


def test_a_typed_setting_is_still_checked(plugin):
    with pytest.raises(TaskError, match=r"parameter 'speed' .* must be a finite number"):
        task_from_toml(task_text(f"{plugin}:make_fixed", 'speed = "fast"'))


def test_a_report_without_the_plugin_on_the_path_says_what_it_left_out(plugin, tmp_path,
                                                                       monkeypatch, capsys):
    """Issue 26, point 8: the terminal said only "wrote ... (4 files)"."""
    from stlopt.cli import main
    from stlopt.study.config import study_from_toml
    from stlopt.study.execute import run_study

    (tmp_path / "uni.toml").write_text(task_text(f"{plugin}:make_fixed"))
    study = study_from_toml('[study]\nname = "uni"\ntask = "uni.toml"\nbudget = 3\nseeds = 1\n'
                            'metrics = ["space"]\noptimizers = ["random"]\n', base=tmp_path)
    db = tmp_path / "uni.db"
    run_study(study, db, executor="inline", progress=False)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(tmp_path)])
    sys.modules.pop(plugin, None)
    for key in [k for k in ENVIRONMENTS._entries if k.startswith(plugin)]:
        del ENVIRONMENTS._entries[key]  # as in a fresh process without the plug-in
    assert main(["report", str(db), "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"wrote {tmp_path / 'out' / 'index.html'} (")
    left = [line for line in out if line.startswith("not drawn: ")]
    assert [line.split(": ", 2)[1] for line in left] == [
        "Fig. 1", "Fig. 2", "Fig. 3", "Fig. 4"], out
    assert all("the task could not be rebuilt from the store" in line and plugin in line
               for line in left), left
