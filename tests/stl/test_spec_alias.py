"""``stlopt.spec``, the old name of ``stlopt.stl`` (issue 25 item 6): loaded only when
asked for, with a DeprecationWarning, and still the same objects."""

from __future__ import annotations

import subprocess
import sys


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-c", code],
                          capture_output=True, text=True, timeout=120)


def test_import_stlopt_does_not_load_or_warn_about_the_old_name():
    r = _run("import sys, stlopt; stlopt.parse('x > 0'); assert 'stlopt.spec' not in "
             "sys.modules, 'loaded'")
    assert r.returncode == 0, r.stderr


def test_the_old_name_warns_and_is_the_same_language():
    r = _run("import stlopt.spec")
    assert r.returncode != 0 and "stlopt.spec is the old name of stlopt.stl" in r.stderr
    code = ("import warnings; warnings.simplefilter('ignore')\n"
            "import stlopt, stlopt.stl\n"
            "from stlopt.spec.ast import Always\n"
            "assert stlopt.spec.parse is stlopt.stl.parse and Always is stlopt.stl.ast.Always\n"
            "assert stlopt.spec.transforms is stlopt.stl.transforms")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
