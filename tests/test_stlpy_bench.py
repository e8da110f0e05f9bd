"""bench/stlpy_scenarios.py on a tiny grid: its pieces (the layout of stlpy's controls,
the judging of a result, the batched multi-start Adam) and one end-to-end run."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from stlopt.tasks import packaged_task

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("stlpy_scenarios",
                                                  ROOT / "bench" / "stlpy_scenarios.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["stlpy_scenarios"] = mod  # its dataclasses look their module up
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop("stlpy_scenarios", None)


def test_controls_layout_is_stlpys(bench):
    """stlopt's ux0, uy0, ux1, uy1 .. is stlpy's u[:, k] = (ux_k, uy_k)."""
    u = bench.to_stlpy_u(np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    np.testing.assert_array_equal(u, [[1.0, 3.0, 5.0], [2.0, 4.0, 6.0]])


def test_judge_counts_a_result_outside_the_bounds_as_failed(bench):
    task = packaged_task("stlpy-reach-avoid")
    good = task.params_from(task.satisfying)
    rho, ok = bench.judge(task, good)
    assert ok and rho > 0.01
    # the same trajectory's controls doubled leave |u| <= 0.5 somewhere: not a success,
    # whatever the robustness
    big = good * 2.0
    assert np.abs(big).max() > 0.5 + 1e-6
    assert not bench.judge(task, big)[1]


def test_batched_adam_starts_where_the_run_loop_would(bench):
    """Zero steps: every start is its start point, unit-box start i mapped to controls."""
    task = packaged_task("stlpy-reach-avoid")
    out, _ = bench.batched_adam(task, "lse", 3, 0, 0.05, True)
    for i, (rho, _ok) in enumerate(out):
        want, _ = bench.judge(task, task.from_unit(bench.start_unit(i, task.dim)))
        assert rho == pytest.approx(want)


def test_a_tiny_run_prints_the_table(bench, tmp_path):
    out = io.StringIO()
    path = tmp_path / "rows.json"
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = bench.main(["--scenarios", "reach-avoid", "--starts", "2", "--batched", "lse",
                         "--gradient-budget", "40", "--optimizers", "cma", "--budget", "8",
                         "--stlpy", "", "--json", str(path)])
    assert rc == 0
    text = out.getvalue()
    assert "## reach-avoid (stlpy ReachAvoid, T = 10, 22 controls)" in text
    assert "| batched adam/lse |" in text and "| cma/space (waypoints) |" in text
    rows = json.loads(path.read_text())["scenarios"]["reach-avoid"]
    assert [r["solver"] for r in rows] == ["batched adam/lse", "cma/space (waypoints)"]
    assert all(r["starts"] == 2 for r in rows)


def test_stlpys_smooth_solver_imports_with_the_drake_on_pypi(bench):
    pytest.importorskip("stlpy", reason="stlpy is not installed (the stlpy extra)")
    pytest.importorskip("pydrake", reason="drake is not installed (the stlpy extra)")
    _, solvers = bench.stlpy_modules()
    assert hasattr(solvers, "DrakeSmoothSolver") and hasattr(solvers, "ScipyGradientSolver")
