"""One entry-point loader for every registry (`Registry.discover`): a plug-in that
cannot be loaded fails alone, with its group, its target and why, in every group."""

from __future__ import annotations

import sys

import pytest
from plugin_site import registries

import stlopt
from stlopt.registry import PluginError

MODULES = {
    "ep_raises": "raise RuntimeError('no licence server')\n",
    "ep_wrong": "class NotAnInfo:\n    pass\n",
    "ep_named": ("from stlopt.optim import OptimizerInfo\n"
                 "INFO = OptimizerInfo('other-name', 'stlopt.optim.random_search:RandomSearch',"
                 " 'misnamed')\n"),
}
POINTS = {
    "stlopt.metrics": {"ep-raises": "ep_raises:INFO", "ep-wrong": "ep_wrong:NotAnInfo"},
    "stlopt.optimizers": {"ep-named": "ep_named:INFO"},
    "stlopt.parameterizations": {"ep-missing": "ep_no_such_module:INFO"},
}


@pytest.fixture
def broken(tmp_path, monkeypatch):
    for name, text in MODULES.items():
        (tmp_path / f"{name}.py").write_text(text)
    info = tmp_path / "ep_broken-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-broken\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("".join(
        f"[{g}]\n" + "".join(f"{k} = {v}\n" for k, v in pts.items()) + "\n"
        for g, pts in POINTS.items()))
    monkeypatch.syspath_prepend(str(tmp_path))
    regs = registries()
    for reg in regs.values():
        reg.discover(again=True)
    yield regs
    for group, pts in POINTS.items():
        for name in pts:
            regs[group].broken.pop(name, None)
        regs[group]._discovered = False
    for name in MODULES:
        sys.modules.pop(name, None)


@pytest.mark.parametrize(("group", "name", "why"), [
    ("stlopt.metrics", "ep-raises", r"RuntimeError: no licence server \(at ep_raises.py:1\)"),
    ("stlopt.metrics", "ep-wrong", "the entry point must name a MetricInfo \\(its registry "
                                   "entry\\), got type"),
    ("stlopt.optimizers", "ep-named", "it provides an entry named 'other-name': the names must "
                                      "agree"),
    ("stlopt.parameterizations", "ep-missing", "ModuleNotFoundError: No module named "
                                               "'ep_no_such_module'"),
])
def test_a_broken_plugin_fails_alone(broken, group, name, why):
    reg = broken[group]
    assert name in reg and name not in list(reg)  # known (its own error), not listed
    with pytest.raises(PluginError, match=rf"{reg.kind} plug-in {name!r} \(.*, entry point "
                       rf"group {group}\) failed to load: {why}"):
        reg[name]
    # the built-ins are untouched
    tr = stlopt.Trace.from_arrays(dt=1.0, x=[1.0, 2.0])
    assert stlopt.robustness("F[0, 1] x > 1.5", tr) == 0.5
    assert "random" in broken["stlopt.optimizers"] and "waypoints" in broken[
        "stlopt.parameterizations"]


def test_a_task_file_naming_a_broken_kind_says_why(broken, tmp_path):
    from stlopt.tasks.files import task_from_toml

    with pytest.raises(stlopt.Error, match=r"parameterization: kind: parameterization plug-in "
                       r"'ep-missing' .*failed to load: ModuleNotFoundError"):
        task_from_toml('[task]\nname = "t"\nspec = "F[0, 1] x > 0"\n[parameterization]\n'
                       'kind = "ep-missing"\n[[parameter]]\nname = "d1"\nlower = 1\n'
                       'upper = 2\nnominal = 1.5\n')
