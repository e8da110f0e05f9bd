import numpy as np
import pytest

from stlopt.tasks import TaskError, load_task, paper_task
from stlopt.tasks.files import task_from_toml
from stlopt.tasks.regions import regions

_REST = "".join(f"""
[[parameter]]
name = "{n}"
lower = {lo}
upper = {hi}
nominal = {nom}
""" for n, lo, hi, nom in [("d2", 1, 8, 5), ("d3", 1, 8, 5), ("x1", 0, 1, 0.5), ("y1", 0, 1, 0.5),
                           ("x2", 0, 1, 0.5), ("y2", 0, 1, 0.5), ("x3", 0, 1, 0.5),
                           ("y3", 0, 1, 0.5)])

GOOD = """
[task]
name = "t"
spec = "F[0, 1] x > 0.5"
[[parameter]]
name = "d1"
lower = 1
upper = 8
nominal = 5
""" + _REST + """
[channels]
x = [0, 1]
"""


def test_paper_task():
    t = paper_task()
    assert t.param_names == ("d1", "d2", "d3", "x1", "y1", "x2", "y2", "x3", "y3")
    np.testing.assert_allclose(t.nominal, [5, 5, 5, 0.55, 0.12, 0.45, 0.10, 0.50, -0.15])
    np.testing.assert_allclose(t.lower, [1, 1, 1, 0.3, -0.35, 0.3, -0.35, 0.3, -0.35])
    np.testing.assert_allclose(t.from_unit(t.to_unit(t.nominal)), t.nominal)
    assert [(r.label, r.window) for r in regions(t.formula)] == [
        ("A", (3.0, 4.0)), ("B", (8.0, 10.0)), ("C", (13.0, 15.0))]
    assert regions(t.formula)[1].box == {"x": (0.35, 0.45), "y": (-0.05, 0.05)}


def test_load_from_file(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(GOOD)
    t = load_task(path)
    assert t.name == "t" and t.channel_bounds == {"x": (0.0, 1.0)}
    with pytest.raises(TaskError, match=r"cannot read task file"):
        load_task(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace('name = "t"', 'nmae = "t"'),
         "t.toml: task.nmae: unknown key (did you mean 'name'?); expected one of name, "
         "description, environment, spec"),
        (lambda s: s.replace("upper = 8", "upper = 0"),
         "t.toml: parameter[0]: lower (1) must be below upper (0)"),
        (lambda s: s.replace("nominal = 5", "nominal = 9"),
         "t.toml: parameter[0].nominal: 9 is outside [1, 8]"),
        (lambda s: s.replace("nominal = 5", 'nominal = "five"'),
         "t.toml: parameter[0].nominal: expected a finite number, got 'five'"),
        (lambda s: s.replace("x = [0, 1]", "x = [1, 0]"),
         "t.toml: channels.x: expected lo < hi, got [1, 0]"),
        (lambda s: s.replace('spec = "F[0, 1] x > 0.5"', 'spec = "F[0, 1] z > 0.5"'),
         "t.toml: task.spec: the specification reads channel(s) z, which environment 'planar' "
         "does not produce (x, y)"),
        (lambda s: s + "\n[metrics.lse]\nk = -1\n",
         "t.toml: metrics.lse: parameter 'k' of metric 'lse' must be a finite number > 0, got -1"),
        (lambda s: s + "\n[environments.plannar]\nnoise = 1\n",
         "t.toml: environments.plannar: unknown key (did you mean 'planar'?); expected one of "
         "planar, panda"),
        (lambda s: s.replace("[channels]", "[channels"), "t.toml: invalid TOML: "),
        # environment settings, checked at load time (before: tracebacks, a trajectory
        # diverging to 1e34 with exit 0, or noise silently off)
        (lambda s: s + "\n[environments.planar]\nrate = 30\n",
         "t.toml: environments.planar: environment 'planar': rate = 30 Hz must divide "
         "sim_rate = 100 Hz (e.g. 100, 50, 25, 20, 10), or set sim_rate to a multiple of it"),
        (lambda s: s + "\n[environments.planar]\nrate = 3\n",
         "t.toml: environments.planar: environment 'planar': rate = 3 Hz must divide"),
        (lambda s: s + "\n[environments.planar]\nrate = 0\n",
         "t.toml: environments.planar: parameter 'rate' of environment 'planar' must be a "
         "finite number of Hz > 0, got 0"),
        (lambda s: s + "\n[environments.planar]\nwn = -8\n",
         "t.toml: environments.planar: parameter 'wn' of environment 'planar' must be a finite "
         "number of rad/s > 0, got -8"),
        (lambda s: s + "\n[environments.planar]\nwn = 0\n", "parameter 'wn'"),
        (lambda s: s + "\n[environments.planar]\nnoise = nan\n",
         "t.toml: environments.planar: parameter 'noise' of environment 'planar' must be a "
         "finite number >= 0, got nan"),
        (lambda s: s + "\n[environments.planar]\nnoise = -1\n", "parameter 'noise'"),
        (lambda s: s + "\n[environments.planar]\nhome = [0.5]\n",
         "t.toml: environments.planar: parameter 'home' of environment 'planar' must be a list "
         "of 2 finite numbers, got [0.5]"),
        (lambda s: s + '\n[environments.planar]\nhome = "ab"\n', "parameter 'home'"),
        (lambda s: s + "\n[environments.planar]\nduration = -1\n", "parameter 'duration'"),
        (lambda s: s + "\n[environments.planar]\nduration = 1e9\n",
         "t.toml: environments.planar: environment 'planar': duration = 1e+09 s at 100 Hz is "
         "1e+11 steps, more than 1e+07"),
        (lambda s: s + "\n[environments.planar]\nspeed = 1\n",
         "t.toml: environments.planar: unknown parameter 'speed' for environment 'planar'"),
        (lambda s: s + "\n[environments.panda]\ncontrol_rate = 1000\n",
         "t.toml: environments.panda: environment 'panda': control_rate must be 500 Hz"),
        # the parameters the parameterisation reads (the paper layout by default)
        (lambda s: s.split("[[parameter]]\nname = \"x3\"")[0] + "[channels]\nx = [0, 1]\n",
         "t.toml: parameterization: the waypoints parameterization reads d1, d2, d3, x1, y1, "
         "x2, y2, x3, y3; no parameter or fixed value for x3, y3"),
        (lambda s: s.replace("[channels]", '[[parameter]]\nname = "extra"\nlower = 0\n'
                             "upper = 1\nnominal = 0\n[channels]"),
         "t.toml: parameterization: parameter(s) extra are not read by the waypoints "
         "parameterization (it reads d1, d2, d3, x1, y1, x2, y2, x3, y3)"),
    ],
)
def test_broken_task_files_name_file_key_and_expectation(edit, message):
    with pytest.raises(TaskError) as info:
        task_from_toml(edit(GOOD), source="t.toml")
    text = str(info.value)
    assert text.startswith(message) if message.startswith("t.toml") else message in text, text


def test_bad_spec_in_task_points_into_it():
    with pytest.raises(TaskError) as info:
        task_from_toml(GOOD.replace("F[0, 1] x > 0.5", "F[1, 0] x > 0.5"), source="t.toml")
    assert str(info.value).startswith("t.toml: task.spec:1:2: reversed interval [1, 0]")


def test_params_from_checks_names_and_bounds():
    t = paper_task()
    assert t.params_from({"d1": 2.0})[0] == 2.0
    with pytest.raises(TaskError, match=r"unknown parameter 'd4'.*parameters: d1, d2"):
        t.params_from({"d4": 1.0})
    with pytest.raises(TaskError, match=r"parameter x1 = 0.9 is outside its bounds \[0.3, 0.75\]"):
        t.params_from({"x1": 0.9})
    with pytest.raises(TaskError, match="unknown environment 'pnda'"):
        t.make_env("pnda")
