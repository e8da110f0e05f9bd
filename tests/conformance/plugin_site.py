"""The toy plug-in package (toy_plugins/stlopt_toys), installed as pip installs one:
its modules and a dist-info folder whose entry_points.txt registers each toy in its
group. Nothing registers them from code. (A module of its own, not conftest: the test
folders' conftest modules share one name.)"""

from __future__ import annotations

import shutil
from pathlib import Path

TOYS = Path(__file__).parent / "toy_plugins"
ENTRY_POINTS = {
    "stlopt.metrics": ("toy-tanh", "stlopt_toys.metric:INFO"),
    "stlopt.environments": ("toy-line", "stlopt_toys.env:INFO"),
    "stlopt.optimizers": ("toy-halton", "stlopt_toys.optimizer:INFO"),
    "stlopt.parameterizations": ("toy-polar", "stlopt_toys.parameterization:INFO"),
}


def registries():
    from stlopt.envs import ENVIRONMENTS
    from stlopt.optim import OPTIMIZERS
    from stlopt.semantics import METRICS
    from stlopt.tasks.parameterization import PARAMETERIZATIONS

    return {"stlopt.metrics": METRICS, "stlopt.environments": ENVIRONMENTS,
            "stlopt.optimizers": OPTIMIZERS, "stlopt.parameterizations": PARAMETERIZATIONS}


def install(where: Path) -> Path:
    """The package and its dist-info under ``where`` (a sys.path entry)."""
    shutil.copytree(TOYS / "stlopt_toys", where / "stlopt_toys")
    info = where / "stlopt_toys-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: stlopt-toys\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("".join(
        f"[{group}]\n{name} = {target}\n\n" for group, (name, target) in ENTRY_POINTS.items()))
    return where


