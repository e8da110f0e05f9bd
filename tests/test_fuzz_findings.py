"""Defects the fuzzer (bench/fuzz.py) found, each pinned by its reproducer."""

import re

import numpy as np
import pytest
import torch

import stlopt
from stlopt.stl.ast import BinOp, Const, Predicate, Var
from stlopt.tasks import paper_task
from stlopt.tasks.files import task_from_toml
from stlopt.tasks.task import TaskError


@pytest.mark.parametrize("dtype", [torch.float32, torch.float16])
@pytest.mark.parametrize("metric", ["space", "lse", "smooth", "agm", "new", "time"])
def test_low_precision_torch_traces_evaluate_in_float64(dtype, metric):
    """Before: float32 / float16 traces crashed LSE and smooth (a padding value that the
    dtype cannot hold) and constants beyond their range."""
    x = torch.tensor([0.0, 1.0, 0.5], dtype=dtype, requires_grad=metric != "time")
    tr = stlopt.Trace({"x": x}, dt=1.0, bounds={"x": (-2.0, 2.0)})
    sig = stlopt.robustness("F[0,1] x > 0.25 & G[0,5] x < 2", tr, metric, at="all")
    ref = stlopt.robustness("F[0,1] x > 0.25 & G[0,5] x < 2",
                            stlopt.Trace({"x": x.detach().double()}, dt=1.0,
                                         bounds={"x": (-2.0, 2.0)}), metric, at="all")
    assert sig.values.dtype == torch.float64
    torch.testing.assert_close(sig.values.detach(), ref.values)
    if metric != "time":
        sig.values.sum().backward()
        assert x.grad is not None and torch.isfinite(x.grad).all()
    assert stlopt.robustness("1e39 > 2", tr) == pytest.approx(1e39)


def test_a_formula_built_in_code_that_divides_by_zero_is_an_error():
    phi = Predicate(Var("x"), ">", BinOp("/", Const(1.0), Const(0.0)))
    tr = stlopt.Trace({"x": np.array([0.0])}, dt=1.0)
    for metric in stlopt.METRICS:
        with pytest.raises(stlopt.EvaluationError, match="divides by zero"):
            stlopt.robustness(phi, tr, metric, scale=1.0) if metric == "agm" else \
                stlopt.robustness(phi, tr, metric)
    with pytest.raises(stlopt.EvaluationError, match="divides by zero"):
        stlopt.satisfied(phi, tr)


def test_a_hidden_infinite_division_is_refused_not_differentiated_into_nan():
    """``z / (z / w)`` at w = 0 is -0: finite, but its gradients were NaN."""
    z = torch.tensor([-0.39], dtype=torch.float64, requires_grad=True)
    w = torch.tensor([0.0], dtype=torch.float64, requires_grad=True)
    with pytest.raises(stlopt.EvaluationError, match="'z / w' is not finite on the trace"):
        stlopt.robustness("z / (z / w) > 0", stlopt.Trace({"z": z, "w": w}, dt=1.0), "lse")
    ok = stlopt.robustness("z / (z / w) > 0", stlopt.Trace({"z": z, "w": w + 2}, dt=1.0))
    assert float(ok) == pytest.approx(2.0)


def test_infinite_channel_bounds_are_refused_at_load():
    text = paper_task().text.replace("y = [-0.35, 0.35]", "y = [-0.35, inf]")
    with pytest.raises(TaskError, match=r"channels\.y: expected \[lo, hi\] of finite numbers"):
        task_from_toml(text, source="t.toml")


def test_resampling_onto_a_huge_grid_is_refused_before_allocating(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("t,x\n0,1\n0.5,2\n")
    with pytest.raises(stlopt.TraceError, match="samples"):
        stlopt.Trace.from_csv(path, resample=1e-9)


def test_values_beyond_a_metrics_range_are_refused_not_overflowed():
    """Before: LSE on torch was off by a factor k at 1e300 (k r overflowed), NEW gave inf
    on NumPy, and an overflowing predicate gave -inf under space but an error under avg."""
    tr = stlopt.Trace({"x": np.array([0.0, 1.0])}, dt=1.0)
    for metric, limit in (("lse", "1e+299"), ("new", "1e+150")):
        with pytest.raises(stlopt.EvaluationError, match=f"beyond the {re.escape(limit)} that"):
            stlopt.robustness("F[0, 1] x > 1e+300", tr, metric, at="all")
    assert stlopt.robustness("F[0, 1] x > 1e+300", tr) == pytest.approx(-1e300 + 1)
    for metric in ("space", "avg"):
        with pytest.raises(stlopt.EvaluationError, match="overflows float64"):
            stlopt.robustness("F[0, 1] x * 1e300 * 1e300 > 0", tr, metric)


def test_a_rate_the_settings_accept_builds_its_environment():
    """Before: rate = 100/3 passed the settings check (a multiple within rounding) but the
    environment's exact % check raised a raw ValueError."""
    text = paper_task().text.replace("rate = 100.0\nwn", f"rate = {100 / 3!r}\nwn")
    tr = task_from_toml(text).make_env("planar").run(paper_task().nominal)
    assert tr.dt == pytest.approx(0.03)
    assert tr.T == 534  # round(16 s x 33.33 Hz) + 1


def test_resampling_that_does_not_fit_in_memory_is_a_trace_error(tmp_path, monkeypatch):
    import stlopt.trace as trace_module

    path = tmp_path / "t.csv"
    path.write_text("t,x\n0,1\n0.5,2\n")

    def no_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(trace_module.np, "interp", no_memory)
    with pytest.raises(stlopt.TraceError, match="more than this machine's memory holds"):
        stlopt.Trace.from_csv(path, resample=0.001)


def test_a_soft_extremum_never_crosses_the_window_extremum():
    """The 20,000-case run on the final code: smooth's soft minimum of a one-sample
    window at an exact 0 (a violated strict predicate) came out +1.7e-19."""
    x = np.array([1e-12, -1e-12] * 8 + [1e-12])
    tr = stlopt.Trace({"x": x}, dt=2.0)
    for metric in ("smooth", "lse"):
        g = stlopt.robustness("G[0, 98] x > 1e-12", tr, metric, at="all").values
        f = stlopt.robustness("F[0, 98] x < -1e-12", tr, metric, at="all").values
        space_g = stlopt.robustness("G[0, 98] x > 1e-12", tr, at="all").values
        assert np.all(g <= space_g) and g[-1] == 0.0
        space_f = stlopt.robustness("F[0, 98] x < -1e-12", tr, at="all").values
        if metric == "lse":  # the soft max is above the max; smooth's mean is below it
            assert np.all(f >= space_f)
        else:
            assert np.all(f <= space_f)


def test_a_rate_whose_ratio_overflows_is_a_task_error():
    with pytest.raises(TaskError, match="the ratio overflows"):
        task_from_toml(paper_task().text.replace("rate = 100.0\nwn", "rate = 1e-310\nwn"))
