"""The report of a task that is not the paper's: regions (targets, stay-inside
constraints and obstacles told apart), windows and parameter pairs read off the task and
its parameterisation, the figures' runs chosen by what the study holds, a task without a
target, a Gymnasium task, the suite, a study of several tasks; checked in headless
Chromium like the paper's report."""

import html
import re

import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from stlopt.report import html as report_html
from stlopt.report.figures import Plane, box_excursion, planes
from stlopt.report.html import write_report
from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store
from stlopt.tasks import Task, packaged_task, packaged_tasks
from stlopt.tasks.files import task_from_toml
from stlopt.tasks.regions import plane, regions
from stlopt.trace import Trace
from study.test_multitask import task_file
from test_report import chromium_dom

GENERIC = """OBSTACLE := 0.45 < x < 0.52 & -0.12 < y < 0.02;
GOAL := 0.56 < x < 0.66 & 0.02 < y < 0.12;
G[0, 16] !(OBSTACLE) & F[5, 9] GOAL"""
NO_REGION = "FLOOR := y > -0.3; F[2, 6] (x + y > 0.9) & G[0, 16] FLOOR"
PAPER_NAMES = ("region C", "[13, 15]", "x3", "region B", "region A", "[3, 4]", "[8, 10]")

STUDY = """
[study]
name = "generic"
{tasks}
budget = 6
seeds = 2
metrics = ["space", "smooth"]
optimizers = ["random", "cma"]
"""


class Texts:
    """Every title, suptitle, axis label and annotation the figures are drawn with,
    while the context is open."""

    def __init__(self):
        self.titles: list[str] = []
        self.labels: list[str] = []
        self._patch = pytest.MonkeyPatch()

    def __enter__(self):
        for cls, name, into in ((Axes, "set_title", self.titles),
                                (Figure, "suptitle", self.titles),
                                (Axes, "set_xlabel", self.labels),
                                (Axes, "set_ylabel", self.labels),
                                (Axes, "annotate", self.labels)):
            self._patch.setattr(cls, name, self._recording(getattr(cls, name), into))
        return self

    def __exit__(self, *exc):
        self._patch.undo()

    @staticmethod
    def _recording(method, into):
        def wrapper(self, text, *args, **kw):
            into.append(str(text))
            return method(self, text, *args, **kw)
        return wrapper


def captions(page: str) -> list[str]:
    found = re.findall(r"<figcaption>(.*?)</figcaption>|<p class=\"note\">(.*?)</p>|"
                       r'alt="(.*?)"', page, flags=re.S)
    return [html.unescape(re.sub("<[^>]+>", "", "".join(f))) for f in found]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("generic")
    task_file(root / "generic.toml", "generic", GENERIC)
    task_file(root / "plain.toml", "plain", NO_REGION)
    return root


def _report(files, tasks, name):
    text = STUDY.format(tasks=tasks).replace('"generic"', f'"{name}"', 1)
    db = files / f"{name}.db"
    run_study(study_from_toml(text, base=files), db, executor="inline", progress=False)
    with Texts() as texts:
        index = write_report(db, files / f"{name}-out")
    return index, index.read_text(), texts


def test_regions_and_waypoints_are_read_off_the_task(tmp_path):
    task = task_from_toml(task_file(tmp_path / "t.toml", "generic", GENERIC).read_text())
    assert [(r.label, r.window, r.kind) for r in regions(task.formula, task.spec)] == [
        ("OBSTACLE", (0.0, 16.0), "avoid"), ("GOAL", (5.0, 9.0), "eventually")]
    assert [r.label for r in regions(task.formula)] == ["A", "B"]  # without the text
    assert planes(task, ("x", "y")) == [Plane(f"waypoint {k}", f"x{k}", f"y{k}", ("x", "y"))
                                        for k in (1, 2, 3)]


def test_report_of_another_task_names_its_own_regions(files):
    index, page, texts = _report(files, 'task = "generic.toml"', "generic")
    shown = captions(page) + texts.titles
    for name in PAPER_NAMES:
        assert not [s for s in shown if name in s], (name, [s for s in shown if name in s])
    assert not [s for s in texts.labels if "region C" in s or "[13, 15]" in s]
    assert "Fig. 4: distance to region GOAL" in page and "GOAL in [5, 9] s" in page
    assert any("distance to region GOAL during [5, 9] s" in t for t in texts.titles)
    assert "distance to region GOAL in [5, 9] s" in texts.labels
    assert "avoid OBSTACLE [0, 16] s" in texts.labels  # Fig. 1's patch labels
    # the runs shown are chosen by SR, and the captions say so; none by a name
    assert "chosen as the run of highest SR" in page or "SR cannot choose" in page
    assert page.count("<img ") == 6 and "not drawn" not in page
    out = chromium_dom(index)
    assert '<body data-images="loaded" data-count="6">' in out.stdout, out.stderr[-2000:]


def test_report_of_several_tasks_has_a_section_each_and_the_cross_task_view(files):
    index, page, texts = _report(files, 'tasks = ["generic.toml", "plain.toml"]', "several")
    assert "<h2>Cross-task view</h2>" in page and "mean SR rank" in page
    assert "<h2>Task generic</h2>" in page and "<h2>Task plain</h2>" in page
    plain = page[page.index("<h2>Task plain</h2>"):]
    # a task without a region to reach: its paths and waypoints are drawn, Fig. 4 shows
    # how far the path left its one region to stay inside (y > -0.3), and it keeps
    # convergence, Table II and the ECDF
    assert "Fig. 4: largest distance out of region FLOOR" in plain
    assert "the specification has no region to reach; FLOOR is its last region to stay " \
        "inside, in [0, 16] s" in plain
    assert "task2-plain-convergence.png" in plain and "task2-plain-ts-ecdf.png" in plain
    assert "<h3>Table II</h3>" in plain
    for name in PAPER_NAMES:
        assert not [s for s in captions(page) + texts.titles if name in s], name
    with Store(index.parent.parent / "several.db", readonly=True) as store:
        assert {r["task"] for r in store.runs()} == {"generic", "plain"}
    assert "| task | optimizer |" in (index.parent / "table2.md").read_text()
    n = page.count("<img ")
    assert n == 12  # 6 each
    out = chromium_dom(index)
    assert f'<body data-images="loaded" data-count="{n}">' in out.stdout, out.stderr[-2000:]


def test_a_task_without_a_pair_of_parameters_skips_those_figures(files, monkeypatch):
    monkeypatch.setattr(report_html.figures, "planes", lambda task, pair: [])
    _, page, _ = _report(files, 'task = "generic.toml"', "nowaypoints")
    assert page.count("<img ") == 4
    assert "<b>Fig. 2: robustness against the parameters</b>: not drawn, no two " \
        "coordinates of a waypoint are parameters" in html.unescape(page)
    assert "<b>Fig. 3: a GP surrogate</b>: not drawn" in page


# ------------------------------------------------------- stay-inside constraints
ARENA = """GOAL := 0.60 < x < 0.70 & 0.10 < y < 0.20;
OBS := 0.45 < x < 0.52 & -0.05 < y < 0.05;
ARENA := 0.30 < x < 0.75 & -0.30 < y < 0.30;
F[6, 10] GOAL & G[0, 10] !OBS & G[0, 10] ARENA"""


@pytest.mark.parametrize("spec, expected", [
    (ARENA, [("GOAL", "eventually"), ("OBS", "avoid"), ("ARENA", "stay")]),
    # reached, then held: a target, not an arena
    ("A := 0.6 < x < 0.7 & 0.1 < y < 0.2; F[2, 8] G[0, 4] A & G[0, 16] y < 0.3",
     [("A", "always"), ("B", "stay")]),
    ("G[0, 10] G[0, 1] (0 < x < 1 & 0 < y < 1)", [("A", "stay")]),
    ("G[0, 10] F[0, 5] (0 < x < 1 & 0 < y < 1)", [("A", "eventually")]),
    # B kept until A: B is stayed in, A reached
    ("(0 < x < 1 & 0 < y < 1) U[0, 8] (2 < x < 3 & 0 < y < 1)", [("A", "stay"),
                                                               ("B", "eventually")]),
    ("(!(0 < x < 1 & 0 < y < 1)) U[0, 8] (2 < x < 3 & 0 < y < 1)", [("A", "avoid"),
                                                                  ("B", "eventually")]),
    # boxes joined by | and & under one operator, read one by one (stlpy's scenarios)
    ("G1 := 7 < x < 8 & 8 < y < 9; G2 := 9 < x < 10 & 1 < y < 2; O1 := 2 < x < 5 & 4 < y < 6;"
     "O2 := 5 < x < 9 & 3 < y < 5; F[0, 25] (G1 | G2) & G[0, 25] (!O1 & !O2)",
     [("G1", "eventually"), ("G2", "eventually"), ("O1", "avoid"), ("O2", "avoid")]),
    ("!F[0, 5] ((0 < x < 1 & 0 < y < 1) | (2 < x < 3 & 0 < y < 1))", [("A", "avoid"),
                                                                    ("B", "avoid")]),
    ("F[0, 9] (G[0, 2] (0 < x < 1 & 0 < y < 1) | F[1, 2] (2 < x < 3 & 0 < y < 1))",
     [("A", "always"), ("B", "eventually")]),
])
def test_targets_arenas_and_obstacles_are_told_apart(spec, expected):
    from stlopt.stl import parse

    regs = regions(parse(spec), spec)
    assert [(r.label, r.kind) for r in regs] == expected
    assert [r.reach for r in regs] == [k in ("eventually", "always") for _, k in expected]


def test_a_path_that_leaves_an_arena_is_measured_by_how_far():
    from stlopt.stl import parse

    arena = regions(parse(ARENA), ARENA)[2]
    assert arena.label == "ARENA" and arena.stay
    x = [0.5, 0.8, 0.5, 0.5]  # 0.05 past x = 0.75 at t = 1
    y = [0.0, 0.0, 0.34, 0.0]  # 0.04 past y = 0.30 at t = 2
    trace = Trace.from_arrays(dt=1.0, x=x, y=y)
    assert box_excursion(trace, arena) == pytest.approx(0.05)
    inside = Trace.from_arrays(dt=1.0, x=[0.5] * 4, y=[0.0] * 4)
    assert box_excursion(inside, arena) == 0.0


@pytest.mark.parametrize("written", [
    "(x - 7.5) * (x - 7.5) + (y - 8.5) * (y - 8.5) < 0.5625",
    "0.5625 > (y - 8.5) * (y - 8.5) + (x - 7.5) * (x - 7.5)",
    "x * x - 15 * x + 56.25 + (8.5 - y) * (8.5 - y) <= 0.5625",
])
def test_a_round_goal_is_a_disc_however_its_square_is_written(written):
    from stlopt.stl import parse

    (goal,) = regions(parse(f"F[0, 2] {written}"))
    assert goal.reach and goal.disc == pytest.approx(("x", "y", 7.5, 8.5, 0.75))
    assert goal.box == {"x": pytest.approx((6.75, 8.25)), "y": pytest.approx((7.75, 9.25))}
    # distance outside the disc, not its bounding box: the box's corner is 0.75 (sqrt 2 - 1) out
    trace = Trace.from_arrays(dt=1.0, x=[7.5, 8.25, 7.5], y=[8.5, 9.25, 10.25])
    assert box_excursion(trace, goal) == pytest.approx(1.0)
    assert goal.outside({"x": [8.25], "y": [9.25]}) == pytest.approx(0.75 * (2**0.5 - 1))


@pytest.mark.parametrize("written", [
    "(x - 1) * (x - 1) + 2 * (y - 1) * (y - 1) < 1",  # an ellipse
    "(x - 1) * (x - 1) + (y - 1) * (y - 1) > 1",  # outside a disc
    "(x - 1) * (x - 1) < 1",  # one channel
    "(x - 1) * (x - 1) + (y - 1) * (y - 1) < -1",  # empty
    "(x - 1) * (x - 1) * 1e300 * 1e300 + (y - 1) * (y - 1) < 1",  # overflows: inf, nan
    "(x - 1) * (x - 1) + (y - 1) * (y - 1) / (x - x) < 1",  # 0 / 0
])
def test_what_is_not_a_disc_is_not_drawn_as_one(written):
    from stlopt.stl import parse

    assert all(r.disc is None for r in regions(parse(f"F[0, 2] {written}")))


class Patches:
    """Every rectangle added to an axes while open: (its corner, filled, linestyle)."""

    def __init__(self):
        self.boxes: list[tuple[tuple[float, float], bool, str]] = []
        self._patch = pytest.MonkeyPatch()

    def __enter__(self):
        original = Axes.add_patch
        boxes = self.boxes

        def add_patch(ax, p):
            boxes.append((tuple(round(v, 6) for v in p.get_xy()), bool(p.get_fill()),
                          p.get_linestyle()))
            return original(ax, p)

        self._patch.setattr(Axes, "add_patch", add_patch)
        return self

    def __exit__(self, *exc):
        self._patch.undo()


def test_report_of_a_task_with_an_arena_reads_it_as_a_constraint(files):
    """The issue's case: Fig. 4 was the distance to ARENA (a flat 0) and GOAL was never
    shown; Fig. 1 filled the arena like a target, hiding GOAL."""
    task_file(files / "arena.toml", "arena", ARENA)
    with Patches() as patches:
        _, page, texts = _report(files, 'task = "arena.toml"', "arena")
    assert "Fig. 4: distance to region GOAL" in page and "ARENA" not in page.split(
        "Fig. 4")[1].split("</figcaption>")[0]
    assert any("distance to region GOAL during [6, 10] s" in t for t in texts.titles)
    assert "stay in ARENA [0, 10] s" in texts.labels and "GOAL [6, 10] s" in texts.labels
    assert "filled: to reach, dashed outline: to stay inside, hatched: to avoid" in page
    arena = [b for b in patches.boxes if b[0] == (0.3, -0.3)]
    goal = [b for b in patches.boxes if b[0] == (0.6, 0.1)]
    assert arena and all(not filled and ls == "--" for _, filled, ls in arena), arena
    assert goal and any(filled for _, filled, _ in goal), goal
    assert page.count("<img ") == 6 and "not drawn" not in page


# ------------------------------------------------- parameter pairs, not names
def test_parameter_pairs_come_from_the_parameterisation_not_the_names(tmp_path):
    def sim(p):
        return {"t": [0.0, 1.0], "x": [0.0, p["x1"]], "y": [0.0, p["y1"]]}

    # named like waypoints, but the simulator takes the parameters themselves
    python = Task(spec="F[0, 1] x > 0.5", parameters=[("x1", 0, 1), ("y1", 0, 1),
                                                       ("gain", 0, 1)], simulate=sim)
    assert planes(python) == [Plane("parameters x1, y1", "x1", "y1"),
                              Plane("parameters y1, gain", "y1", "gain")]
    one = Task(spec="F[0, 1] x > 0.5", parameters=[("x1", 0, 1)], simulate=sim)
    assert planes(one) == []
    car = packaged_task("mountain-car")
    assert [(p.a, p.b, p.channels) for p in planes(car)] == [
        ("u1", "u2", None), ("u3", "u4", None), ("u4", "u5", None)]
    panda = packaged_task("panda-3d")  # waypoints along x, y, z: the drawn plane's two
    assert [(p.a, p.b) for p in planes(panda, ("x", "z"))] == [("x1", "z1"), ("x2", "z2"),
                                                              ("x3", "z3")]
    assert planes(panda, ("x", "y"))[0].channels == ("x", "y")
    # a waypoint whose y is fixed has no pair of parameters
    names = ["d1", "d2", "d3", "x1", "y1", "x2", "x3", "y3"]
    fixed = Task(spec="F[5, 9] x > 0.6", parameters=[(n, 0.0, 1.0) for n in names],
                 environment="planar", parameterization={"kind": "waypoints", "segments": 3,
                                                         "fixed": {"y2": 0.1}})
    assert [p.title for p in planes(fixed)] == ["waypoint 1", "waypoint 3"]
    # waypoints along one axis: no plane of a waypoint, so consecutive parameters
    from types import SimpleNamespace

    from stlopt.tasks.parameterization import Waypoints

    line = SimpleNamespace(param_names=("x1", "x2", "x3"), parameterization=Waypoints(
        segments=3, axes=("x",), durations=(5.0, 5.0, 5.0)))  # no built-in env takes one
    assert [(p.a, p.b, p.channels) for p in planes(line)] == [("x1", "x2", None),
                                                              ("x2", "x3", None)]


@pytest.mark.parametrize("name", packaged_tasks())
def test_every_suite_task_has_a_target_for_fig4_and_its_pairs(name):
    task = packaged_task(name)
    regs = regions(task.formula, task.spec)
    assert any(r.reach for r in regs), [(r.label, r.kind) for r in regs]
    assert planes(task, plane(task.formula, regs)), name


def test_report_of_a_gymnasium_task(tmp_path):
    pytest.importorskip("gymnasium")
    study = """
[study]
name = "car"
task = "mountain-car"
budget = 4
seeds = 1
metrics = ["space"]
optimizers = ["random"]
"""
    db = tmp_path / "car.db"
    run_study(study_from_toml(study, base=tmp_path), db, executor="inline", progress=False)
    with Texts() as texts:
        page = write_report(db, tmp_path / "out").read_text()
    text = html.unescape(page)
    # one channel in its regions: no plane for paths, so its course over time against
    # the flag's window; its target is the flag
    assert "<b>Fig. 1: position over time per evaluation.</b>" in text
    assert "the specification reads one channel" in text
    assert "position over time per evaluation (space + random, seed 0)" in texts.titles
    assert "flag" in texts.labels and "t [s]" in texts.labels
    assert "Fig. 2: robustness against the pairs of parameters" in text
    assert "read off the task's identity parameterisation" in text
    assert "Fig. 4: distance to region flag" in text and "flag in [4, 10] s" in text
    assert any("over parameters u" in t for t in texts.titles)
    assert "waypoint" not in text.split("<h2>Figures</h2>")[1].split("<h2>Table I")[0]
    assert page.count("<img ") == 6
