"""Deprecated name of `stlopt.stl`, the specification language (renamed in 0.2: "spec"
meant four things here). ``stlopt.spec`` and its submodules keep working as aliases."""

import sys

from ..stl import *  # noqa: F403 - the same names
from ..stl import __all__, ast, parser, printer, transforms  # noqa: F401

for _name, _module in {"ast": ast, "parser": parser, "printer": printer,
                       "transforms": transforms}.items():
    sys.modules[f"{__name__}.{_name}"] = _module
