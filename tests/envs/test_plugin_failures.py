"""A plug-in that fails fails alone, with its name in the message (issue 27, items 5
and 6). Before: one broken ``stlopt.environments`` entry point of any installed package
disabled every task, the built-in planar one too; a plug-in module that raised at
import, had a SyntaxError, or whose ``run()`` raised gave a traceback from
``stlopt simulate`` and ``stlopt optimize``."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from stlopt.cli import main
from stlopt.envs import ENVIRONMENTS
from stlopt.envs.registry import EnvSettingsError
from stlopt.tasks import packaged_task
from stlopt.tasks.files import task_from_toml

GOOD = '''
import numpy as np
import stlopt


class Ramp:
    channels = ("x",)
    n_params = 1

    def __init__(self, *, bounds=None):
        self.bounds = bounds

    def run(self, params, seed=None):
        t = np.linspace(0, 2, 21)
        return stlopt.Trace.from_arrays(dt=t[1], x=params[0] * t, bounds=self.bounds)


class Failing(Ramp):
    def run(self, params, seed=None):
        raise RuntimeError("the solver diverged")
'''

MODULES = {
    "pf_good": GOOD,
    "pf_raises": "raise RuntimeError('no licence server')\n",
    "pf_syntax": "def broken(:\n    pass\n",
    "pf_nochannels": "class Sim:\n    def run(self, params, seed=None):\n        return None\n",
}
POINTS = {"pfgood": "pf_good:Ramp", "pffailing": "pf_good:Failing",
          "pfraises": "pf_raises:Sim", "pfsyntax": "pf_syntax:Sim",
          "pfnochannels": "pf_nochannels:Sim"}


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """Modules and a dist-info folder as pip installs them: one good plug-in and
    three broken ones in the same entry point group."""
    for name, text in MODULES.items():
        (tmp_path / f"{name}.py").write_text(text)
    info = tmp_path / "pf_plugins-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: pf-plugins\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[stlopt.environments]\n" + "".join(f"{k} = {v}\n" for k, v in POINTS.items()))
    monkeypatch.syspath_prepend(str(tmp_path))
    ENVIRONMENTS._discovered = False
    ENVIRONMENTS.broken.clear()
    yield tmp_path
    for name in [*POINTS, "pf_raises:Sim", "pf_syntax:Sim"]:
        if name in ENVIRONMENTS._entries:
            ENVIRONMENTS.unregister(name)
    ENVIRONMENTS._discovered = False
    ENVIRONMENTS.broken.clear()
    for name in MODULES:
        sys.modules.pop(name, None)


def _task_file(tmp_path, env):
    path = tmp_path / f"task-{env.replace(':', '-')}.toml"
    path.write_text(textwrap.dedent(f'''
        [task]
        name = "ramp"
        environment = "{env}"
        spec = "F[1, 2] x > 1.5"
        [[parameter]]
        name = "a"
        lower = 0.0
        upper = 2.0
        nominal = 0.2
    '''))
    return path


def test_a_broken_plugin_fails_alone(installed):
    names = list(ENVIRONMENTS)  # discovery: no error
    assert "planar" in names and "pfgood" in names and "pffailing" in names
    assert not {"pfraises", "pfsyntax", "pfnochannels"} & set(names)
    packaged_task("paper").make_env()  # the built-in environment works
    assert task_from_toml(_task_file(installed, "pfgood").read_text()).make_env() is not None
    for name, needle in [("pfraises", "RuntimeError: no licence server (at pf_raises.py:1)"),
                         ("pfsyntax", "SyntaxError: invalid syntax"),
                         ("pfnochannels", "must declare its channels")]:
        with pytest.raises(EnvSettingsError) as info:
            ENVIRONMENTS[name]
        message = str(info.value)
        assert message.startswith(f"environment plug-in {name!r} ({POINTS[name]}, entry point "
                                  "group stlopt.environments) failed to load: "), message
        assert needle in message, message


@pytest.mark.parametrize("env, needle", [
    ("pfraises", "plug-in 'pfraises' (pf_raises:Sim, entry point group "
                 "stlopt.environments) failed to load: RuntimeError: no licence server"),
    ("pf_raises:Sim", "environment 'pf_raises:Sim': importing module 'pf_raises' failed: "
                      "RuntimeError: no licence server (at pf_raises.py:1)"),
    ("pf_syntax:Sim", "environment 'pf_syntax:Sim': importing module 'pf_syntax' failed: "
                      "SyntaxError: invalid syntax"),
])
@pytest.mark.parametrize("command", ["simulate", "optimize"])
def test_the_cli_names_a_plugin_that_cannot_load(installed, capsys, env, needle, command):
    path = _task_file(installed, env)
    extra = ["--nominal"] if command == "simulate" else ["--budget", "3", "--optimizer",
                                                         "random"]
    assert main([command, str(path), *extra]) == 1
    err = capsys.readouterr().err
    assert needle in err, err
    said = [ln for ln in err.splitlines() if ln.startswith("stlopt")]  # not the progress bar
    assert len(said) == 1 and said[0].startswith("stlopt: error: "), err
    assert "Traceback" not in err, err


@pytest.mark.parametrize("command", ["simulate", "optimize"])
def test_the_cli_names_a_plugin_whose_run_raises(installed, capsys, command):
    path = _task_file(installed, "pffailing")
    extra = ["--nominal"] if command == "simulate" else ["--budget", "3", "--optimizer",
                                                         "random"]
    assert main([command, str(path), *extra]) == 1
    err = capsys.readouterr().err
    assert ("in environment 'pffailing': RuntimeError raised outside stlopt: the solver "
            "diverged at pf_good.py:20") in err, err
    assert "STLOPT_DEBUG=1 shows the traceback" in err
    said = [ln for ln in err.splitlines() if ln.startswith("stlopt")]  # not the progress bar
    assert len(said) == 1 and said[0].startswith("stlopt: error: "), err
    assert "Traceback" not in err, err


def test_stlopt_debug_shows_the_traceback(installed):
    path = _task_file(installed, "pffailing")
    env = {**os.environ, "STLOPT_DEBUG": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-m", "stlopt.cli", "simulate", str(path),
                          "--nominal"], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 1
    assert "Traceback" in out.stderr and "RuntimeError: the solver diverged" in out.stderr
