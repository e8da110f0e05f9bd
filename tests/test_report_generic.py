"""The report of a task that is not the paper's: regions, windows and parameters read
off the task, the figures' runs chosen by what the study holds, a task without regions,
a study of several tasks; checked in headless Chromium like the paper's report."""

import html
import re

import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from stlopt.report import html as report_html
from stlopt.report.figures import waypoints
from stlopt.report.html import write_report
from stlopt.study.config import study_from_toml
from stlopt.study.runner import run_study
from stlopt.study.store import Store
from stlopt.tasks.regions import regions
from stlopt.tasks.task import task_from_toml
from study.test_multitask import task_file
from test_report import chromium_dom

GENERIC = """OBSTACLE := 0.45 < x < 0.52 & -0.12 < y < 0.02;
GOAL := 0.56 < x < 0.66 & 0.02 < y < 0.12;
G[0, 16] !(OBSTACLE) & F[5, 9] GOAL"""
NO_REGION = "F[2, 6] (x + y > 0.9) & G[0, 16] y > -0.3"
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
    assert waypoints(task.param_names) == [(1, "x1", "y1"), (2, "x2", "y2"), (3, "x3", "y3")]
    assert waypoints(("gain", "x", "y1", "x2")) == []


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
    # a task without regions: its paths and waypoints are drawn, Fig. 4 is a note, and it
    # keeps convergence, Table II and the ECDF
    assert "<b>Fig. 4: distance to a region</b>: not drawn, the specification has no region" \
        in plain
    assert "task2-plain-convergence.png" in plain and "task2-plain-ts-ecdf.png" in plain
    assert "<h3>Table II</h3>" in plain
    for name in PAPER_NAMES:
        assert not [s for s in captions(page) + texts.titles if name in s], name
    with Store(index.parent.parent / "several.db", readonly=True) as store:
        assert {r["task"] for r in store.runs()} == {"generic", "plain"}
    assert "| task | optimizer |" in (index.parent / "table2.md").read_text()
    n = page.count("<img ")
    assert n == 11  # 6 for generic, 5 for plain (no Fig. 4)
    out = chromium_dom(index)
    assert f'<body data-images="loaded" data-count="{n}">' in out.stdout, out.stderr[-2000:]


def test_a_task_whose_parameters_name_no_waypoints_skips_those_figures(files, monkeypatch):
    monkeypatch.setattr(report_html.figures, "waypoints", lambda names: [])
    _, page, _ = _report(files, 'task = "generic.toml"', "nowaypoints")
    assert page.count("<img ") == 4
    assert "<b>Fig. 2: robustness against the waypoints</b>: not drawn, the task's parameters" \
        " name no waypoints" in html.unescape(page)
    assert "<b>Fig. 3: a GP surrogate over a waypoint</b>: not drawn" in page
