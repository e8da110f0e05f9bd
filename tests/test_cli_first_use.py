"""What a new user met on a first try of the CLI and the Python task (issue 26, points
5 and 9): packaged task names, the same default metric and precision everywhere, what
``-inf`` means in a robustness signal, a short ``print(task)`` and a task's name."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

import stlopt
from stlopt.cli import build_parser, main
from stlopt.tasks import packaged_task


@pytest.mark.parametrize("command", [
    ["simulate", "mountain-car", "--json"],
    ["optimize", "obstacle", "--optimizer", "random", "--budget", "2", "--no-progress",
     "--json"],
])
def test_commands_that_take_a_task_take_a_packaged_name(command, capsys):
    assert main(command) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["task"] == command[1]


def test_a_mistyped_packaged_name_lists_the_packaged_tasks(capsys):
    assert main(["simulate", "mountain-cat"]) == 1
    err = capsys.readouterr().err
    assert "did you mean 'mountain-car'" in err and "packaged tasks: paper" in err


def test_python_optimize_takes_a_packaged_name_as_the_cli_does(tmp_path):
    by_name = stlopt.optimize("obstacle", optimizer="random", budget=3, seed=4)
    by_task = stlopt.optimize(packaged_task("obstacle"), optimizer="random", budget=3, seed=4)
    assert [e.params.tolist() for e in by_name.evaluations] == \
        [e.params.tolist() for e in by_task.evaluations]
    with pytest.raises(stlopt.Error, match="did you mean 'mountain-car'"):
        stlopt.optimize("mountain-cat")
    with pytest.raises(TypeError, match="got int"):
        stlopt.optimize(3)


def test_optimize_defaults_to_the_metric_of_eval_and_monitor():
    parser = build_parser()
    defaults = {c: parser.parse_args([c, *args]).metric for c, args in
                (("optimize", ["paper"]), ("eval", ["x > 0", "t.csv"]), ("monitor", ["x > 0"]))}
    assert defaults == {"optimize": "space", "eval": "space", "monitor": "space"}


def test_monitor_prints_values_at_the_precision_of_evals_csv(monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO("t,x\n0,0.1\n1,0.123456789012345\n"))
    assert main(["monitor", "x > 0"]) == 0
    rows = capsys.readouterr().out.split()
    assert rows == ["t,value", "0,0.1", "1,0.123456789"]  # .10g, as eval --at all


def test_eval_signal_says_what_infinite_values_mean(tmp_path, capsys):
    csv = tmp_path / "tr.csv"
    csv.write_text("t,x\n" + "".join(f"{k / 10:g},{k / 10:g}\n" for k in range(11)))
    assert main(["eval", "F[0.3, 0.5] x > 2", str(csv), "--at", "all"]) == 0
    out, err = capsys.readouterr()
    rows = out.splitlines()
    assert rows[-1] == "1,-inf,0,0"  # an empty F window at the last sample
    assert "the last 5 samples have complete=0" in err
    assert "-inf is the value of an empty F or U window" in err
    assert main(["eval", "F[0.3, 0.5] x > 2", str(csv), "--at", "all", "--out",
                 str(tmp_path / "s.csv")]) == 0
    assert "note: the last 5 samples have complete=0" in capsys.readouterr().out


def test_print_task_is_one_short_line():
    task = packaged_task("paper")
    text = repr(task)
    assert "\n" not in text and len(text) < 200, text
    assert text.startswith("Task('paper', spec='A := 0.60 < x < 0.70")
    assert "parameters=[d1, d2, d3, x1, y1, ... (9)], environment='planar')" in text


def _ramp(p):
    t = np.arange(0, 1.01, 0.1)
    return {"t": t, "x": p["a"] * t}


def simulate(p):
    return _ramp(p)


def test_a_python_tasks_name_is_its_functions_unless_that_is_generic():
    def ramp(p):
        return _ramp(p)

    made = [stlopt.Task(spec="F[0, 1] x > 0.5", parameters=[("a", 0.0, 1.0)], simulate=f)
            for f in (ramp, simulate, lambda p: _ramp(p))]
    assert [t.name for t in made] == ["ramp", "task", "task"]
    named = stlopt.Task(spec="x > 0", parameters=[("a", 0.0, 1.0)], simulate=simulate,
                        name="unicycle")
    assert named.name == "unicycle"


def _leaving_trace() -> str:
    """x dips to 0 (0.3 below its bound 0.3) at t = 1 and rises to 0.9 (0.15 above 0.75)
    at t = 15: AGM scales x > 0.4 by its largest |x - 0.4| over [0.3, 0.75], 0.35, so
    both are clipped (-0.4 / 0.35 and 0.5 / 0.35)."""
    t = np.arange(0, 20.001, 0.1)
    x = np.full_like(t, 0.5)
    x[10], x[150] = 0.0, 0.9
    return "t,x\n" + "".join(f"{a:.1f},{b:g}\n" for a, b in zip(t, x, strict=True))


def test_agms_clipping_says_which_bound_by_how_much(tmp_path):
    from stlopt.semantics.agm import NormalizationWarning

    (tmp_path / "leaving.csv").write_text(_leaving_trace())
    trace = stlopt.Trace.from_csv(tmp_path / "leaving.csv", bounds={"x": (0.3, 0.75)})
    with pytest.warns(NormalizationWarning) as caught:
        stlopt.robustness(stlopt.parse("G[0, 20] x > 0.4"), trace, "agm")
    (w,) = caught
    assert str(w.message) == (
        "AGM clipped 2 value(s) of predicate 'x > 0.4' to [-1, 1]: channel x fell to 0, 0.3 "
        "below its lower bound 0.3; channel x rose to 0.9, 0.15 above its upper bound 0.75")
    assert w.message.count == 2
    assert w.message.keys == ("x > 0.4 | x<", "x > 0.4 | x>")
    # a scale given too small, inside the bounds: said so
    inside = stlopt.Trace.from_arrays(dt=1.0, x=[0.5, 0.7], bounds={"x": (0.3, 0.75)})
    with pytest.warns(NormalizationWarning, match=r"its scale 0.1 is smaller than the "
                                                  r"predicate's values reach"):
        stlopt.robustness(stlopt.parse("G[0, 1] x > 0.4"), inside, "agm", scale=0.1)


def test_monitor_says_agms_clipping_once_per_bound_in_one_line(monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO(_leaving_trace()))
    assert main(["monitor", "G[0, 1] x > 0.4", "--metric", "agm",
                 "--bounds", "x=0.3:0.75"]) == 0
    out, err = capsys.readouterr()
    assert len(out.splitlines()) == 1 + 191  # the header and one value per complete sample
    warned = [line for line in err.splitlines() if "warning" in line]
    assert warned == [
        "stlopt: warning: AGM clipped 1 value(s) of predicate 'x > 0.4' to [-1, 1]: channel x "
        "fell to 0, 0.3 below its lower bound 0.3",
        "stlopt: warning: AGM clipped 1 value(s) of predicate 'x > 0.4' to [-1, 1]: channel x "
        "rose to 0.9, 0.15 above its upper bound 0.75"], err
    assert ".py" not in err


BLOCKED = '''
import importlib.abc, sys
class Missing(importlib.abc.MetaPathFinder):  # as in an environment without the extras
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in ("torch", "matplotlib"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, Missing())
import stlopt
from stlopt.tasks import packaged_task
calls = {
    "optimize": lambda: stlopt.optimize(packaged_task("paper"), metric="smooth",
                                        optimizer="gradient", budget=2),
    "plot_episode": lambda: __import__("stlopt.report.episode").report.episode.plot_episode(
        stlopt.Trace.from_arrays(dt=1.0, x=[0.0, 1.0]), stlopt.parse("x > 0"), "e.png"),
    "report figures": lambda: __import__("stlopt.report.figures").report.figures._plt(),
}
for what, call in calls.items():
    try:
        call()
    except stlopt.Error as exc:
        print(f"{what}: {type(exc).__name__}: {exc}")
'''


def test_a_missing_extra_is_named_from_python_too(tmp_path):
    """Issue 26, point 7: stlopt.optimize(optimizer="gradient") without torch raised a
    bare ModuleNotFoundError (the CLI named the extra)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", BLOCKED], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [
        "optimize: MissingExtraError: optimizer 'gradient' needs torch, which is not "
        "installed: pip install 'stlopt[torch]'",
        "plot_episode: MissingExtraError: plot_episode needs matplotlib, which is not "
        "installed: pip install 'stlopt[plot]'",
        "report figures: MissingExtraError: the report's figures needs matplotlib, which is "
        "not installed: pip install 'stlopt[plot]'"], done.stdout + done.stderr
