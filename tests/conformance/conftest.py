"""The `toy_plugins` fixture: the toy package installed on sys.path and discovered."""

from __future__ import annotations

import sys

import pytest
from plugin_site import ENTRY_POINTS, install, registries


@pytest.fixture
def toy_plugins(tmp_path, monkeypatch):
    """The toys installed and discovered (by the registries' entry-point loader)."""
    site = install(tmp_path / "site")
    monkeypatch.syspath_prepend(str(site))
    regs = registries()
    for reg in regs.values():
        reg.discover(again=True)
    yield site
    for group, (name, _) in ENTRY_POINTS.items():
        reg = regs[group]
        if name in reg._entries:
            reg.unregister(name)
        reg.broken.pop(name, None)
        reg._discovered = False
    for mod in [m for m in sys.modules if m == "stlopt_toys" or m.startswith("stlopt_toys.")]:
        del sys.modules[mod]
