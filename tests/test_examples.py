"""The examples run as a user would run them (they cannot rot unnoticed)."""

from __future__ import annotations

import runpy
from pathlib import Path

EXAMPLES = Path(__file__).parent.parent / "examples"


def test_own_simulator_example_runs_and_reports(capsys):
    runpy.run_path(str(EXAMPLES / "own_simulator.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "nominal: satisfied False" in out
    assert "bo + space: SR" in out and "best parameters: {'kp':" in out
