"""API misuse gives an `stlopt.Error` that says what is wrong, never a deep traceback;
smooth's parameters by role (``k_or``, ``k_and``) with their old names as aliases."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, robustness, satisfied

S1 = [1.0, 3.0, -2.0, 4.0, 0.5]


@pytest.fixture
def tr():
    return Trace.from_arrays(dt=1.0, x=S1)


@pytest.mark.parametrize("call", [robustness, satisfied])
def test_not_a_trace(call):
    for bad, name in [(None, "NoneType"), ({"x": [1.0, 2.0]}, "dict"),
                      (np.ones(3), "ndarray")]:
        with pytest.raises(stlopt.TraceError) as info:
            call("x > 0", bad)
        assert str(info.value) == ("the trace must be a stlopt.Trace (Trace.from_arrays, "
                                   f"Trace.from_csv, ...), got {name}")


@pytest.mark.parametrize("call", [robustness, satisfied])
def test_not_a_specification(call, tr):
    for bad, name in [(None, "NoneType"), (3, "int"), (["x > 0"], "list")]:
        with pytest.raises(stlopt.SpecError, match="the specification must be text or a "
                           rf"stlopt.Formula \(stlopt.parse\), got {name}"):
            call(bad, tr)


@pytest.mark.parametrize("call", [robustness, satisfied])
def test_bad_times(call, tr):
    for at, shown in [([0], r"\[0\] \(list\)"), ((0.0,), r"\(0.0,\) \(tuple\)"),
                      (True, r"True \(bool\)"), (b"all", r"b'all' \(bytes\)")]:
        with pytest.raises(stlopt.EvaluationError, match=rf"at= takes a time in seconds "
                           rf"\(a number\), None \(the first sample\) or 'all' \(the signal\), "
                           rf"got {shown}"):
            call("x > 0", tr, at=at)
    for at in (float("nan"), float("inf"), -float("inf"), np.float64("nan")):
        with pytest.raises(stlopt.EvaluationError, match="at= must be a finite time in "
                           "seconds, got"):
            call("x > 0", tr, at=at)
    with pytest.raises(stlopt.EvaluationError, match="at= takes a time"):
        call("x > 0", tr, at="first")


def test_numbers_of_any_kind_are_times(tr):
    for at in (2, 2.0, np.float64(2.0), np.int64(2), np.array(2.0), torch.tensor(2.0)):
        assert robustness("x > 0", tr, at=at) == -2.0


def test_parameter_misuse(tr):
    with pytest.raises(stlopt.ParameterError, match="parameter 'k' of metric 'lse' must be "
                       "a finite number > 0, got 'a'"):
        robustness("x > 0", tr, "lse", k="a")
    with pytest.raises(stlopt.ParameterError, match="parameter 'k' of metric 'lse' must be "
                       "a finite number > 0, got True"):
        robustness("x > 0", tr, "lse", k=True)
    with pytest.raises(stlopt.ParameterError, match="parameter 'nu' of metric 'new' must be "
                       "a finite number > 0, got None"):
        robustness("x > 0", tr, "new", nu=None)
    with pytest.raises(stlopt.ParameterError, match="parameter 'scale' of metric 'agm' must "
                       "be a finite number > 0, got \\[1\\]"):
        robustness("x > 0", tr, "agm", scale=[1])
    with pytest.raises(stlopt.UnknownNameError, match="unknown metric 'lsee' \\(did you mean "
                       "'lse'\\?\\)"):
        robustness("x > 0", tr, "lsee")
    with pytest.raises(stlopt.UnknownNameError, match="unknown metric None"):
        robustness("x > 0", tr, None)


# ------------------------------------------------------------------ smooth's names
def test_smooth_parameters_are_named_by_role(tr):
    info = stlopt.METRICS["smooth"]
    assert info.params == {"k_or": 10.0, "k_and": 10.0}
    assert info.resolve_params({}) == {"k_or": 10.0, "k_and": 10.0}
    assert info.resolve_params({"k1": 2, "k2": 3}) == {"k_or": 2.0, "k_and": 3.0}
    assert info.resolve_params({"k_or": 2, "k2": 3}) == {"k_or": 2.0, "k_and": 3.0}
    # k_or sharpens OR (the Boltzmann mean), k_and AND (the log-sum-exp soft min): F
    # depends on k_or alone, G on k_and alone
    f, g = "F[0,4] x > 0", "G[0,4] x > 0"
    w = np.exp(2.0 * np.array(S1))
    assert robustness(f, tr, "smooth", k_or=2.0, k_and=50.0) == \
        pytest.approx((np.array(S1) * w).sum() / w.sum(), rel=1e-14)
    assert robustness(g, tr, "smooth", k_or=50.0, k_and=3.0) == \
        pytest.approx(-np.log(np.exp(-3.0 * np.array(S1)).sum()) / 3.0, rel=1e-14)


def test_old_names_are_aliases_with_the_same_values(tr):
    spec = "F[0,2] x > 0 & G[1,3] x > -3 | (x > 1 U[0,2] x < 2)"
    for (a, b) in [(2.0, 7.0), (0.5, 30.0)]:
        new = robustness(spec, tr, "smooth", k_or=a, k_and=b, at="all").values
        old = robustness(spec, tr, "smooth", k1=a, k2=b, at="all").values
        mixed = robustness(spec, tr, "smooth", k1=a, k_and=b, at="all").values
        np.testing.assert_array_equal(new, old)
        np.testing.assert_array_equal(new, mixed)


def test_an_alias_beside_its_name_is_an_error(tr):
    with pytest.raises(stlopt.ParameterError) as info:
        robustness("x > 0", tr, "smooth", k1=2.0, k_or=3.0)
    assert str(info.value) == ("parameter 'k1' of metric 'smooth' is the old name of 'k_or': "
                               "give one of them, not both (got k1=2.0 and k_or=3.0)")
    with pytest.raises(stlopt.ParameterError, match="'k2' of metric 'smooth' is the old name "
                       "of 'k_and'"):
        stlopt.METRICS["smooth"].resolve_params({"k2": 1, "k_and": 1})
    # an alias is checked under the name it was given
    with pytest.raises(stlopt.ParameterError, match="parameter 'k1' of metric 'smooth' must be "
                       "a finite number > 0, got -1"):
        robustness("x > 0", tr, "smooth", k1=-1)
    with pytest.raises(stlopt.ParameterError, match=r"unknown parameter 'k3' for metric "
                       r"'smooth'.*valid parameters: k_or \(default 10.0"):
        robustness("x > 0", tr, "smooth", k3=1)


def test_task_files_with_the_old_names_still_work(tmp_path):
    """A task's metric table may say k1 / k2 (validated by the task loader)."""
    from pathlib import Path

    from stlopt.tasks.files import load_task

    text = (Path(stlopt.__path__[0]) / "tasks" / "paper.toml").read_text()
    if "[metrics.smooth]" in text:
        pytest.skip("the shipped task already has a smooth table")
    path = tmp_path / "t.toml"
    path.write_text(text + "\n[metrics.smooth]\nk1 = 20.0\nk2 = 5.0\n")
    task = load_task(path)
    params = task.metric_params["smooth"]
    assert stlopt.METRICS["smooth"].resolve_params(params) == {"k_or": 20.0, "k_and": 5.0}
