"""Deprecated name of `stlopt.stl`, the specification language (renamed in 0.2: "spec"
meant four things here). ``stlopt.spec`` and its submodules keep working as aliases,
with a DeprecationWarning when first imported; it is loaded only when asked for."""

import sys
import warnings

from ..stl import *  # noqa: F403 - the same names
from ..stl import __all__, ast, parser, printer, transforms  # noqa: F401

warnings.warn("stlopt.spec is the old name of stlopt.stl (renamed in 0.2): import stlopt.stl",
              DeprecationWarning, stacklevel=2)

for _name, _module in {"ast": ast, "parser": parser, "printer": printer,
                       "transforms": transforms}.items():
    sys.modules[f"{__name__}.{_name}"] = _module
