"""Optional dependencies: which extra brings which module, and the error that says so.

A missing extra used to surface as a raw ``ModuleNotFoundError`` from deep inside
(``No module named 'botorch'``); every entry point maps it to the one command that
fixes it instead.
"""

from __future__ import annotations

from .errors import Error

__all__ = ["EXTRAS", "MissingExtraError", "missing_extra"]

# top-level module -> the extra of stlopt that installs it
EXTRAS = {
    "torch": "torch", "botorch": "bo", "gpytorch": "bo", "linear_operator": "bo",
    "cma": "cma", "mujoco": "sim", "gymnasium_robotics": "sim", "gymnasium": "gym",
    "matplotlib": "plot", "optuna": "peers", "ray": "dist", "pandas": "test", "rtamt": "test",
}


class MissingExtraError(Error, ImportError):
    """An optional dependency that is not installed: names the extra to install."""


def missing_extra(exc: ModuleNotFoundError, what: str) -> Error:
    """The error for ``what`` (e.g. "optimizer 'bo'") failing to import a module."""
    top = (exc.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    if extra is None:
        return MissingExtraError(f"{what} needs the Python module {top or exc}, which is not "
                                 "installed")
    return MissingExtraError(f"{what} needs {top}, which is not installed: "
                             f"pip install 'stlopt[{extra}]'")
