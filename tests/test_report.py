"""The study report, opened as a person would: in headless Chromium."""

import shutil
import subprocess
from pathlib import Path

import pytest

from stlopt.cli import main
from stlopt.report.html import ReportError, write_report
from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store

STUDY = """
[study]
name = "report-test"
budget = 12
seeds = 2
metrics = ["smooth", "new"]
optimizers = ["bo", "random"]
[optimizer.bo]
num_restarts = 2
raw_samples = 32
"""

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    db = root / "r.db"
    run_study(study_from_toml(STUDY), db, workers=2, progress=False)
    from stlopt.properties import audit, format_table

    props = root / "props.json"
    props.write_text(format_table(audit(("space", "lse"), samples=10), "json"))
    return db, write_report(db, root / "out", properties=props)


def test_report_files(report):
    _, index = report
    names = {p.name for p in index.parent.iterdir()}
    assert {"index.html", "fig1-paths.png", "fig2-parameters.png", "fig3-surrogate.png",
            "fig4-distance.png", "convergence.png", "ts-ecdf.png", "table2.md"} <= names
    page = index.read_text()
    assert page.count("<img ") == 6 and "Table II" in page and "report-test" in page
    assert "Table I, measured" in page and "scale-invariant" in page
    assert "Partial study" not in page  # every run finished
    # the paper's four figures, their regions and windows read off the paper's spec
    assert all(f"<b>Fig. {i}: " in page for i in (1, 2, 3, 4)), page
    assert "Fig. 4: distance to region C" in page and "C in [13, 15] s" in page
    for png in index.parent.glob("*.png"):
        assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 5_000


def test_report_of_a_partial_study_says_so(report, tmp_path):
    db, _ = report
    part = tmp_path / "part.db"
    shutil.copy(db, part)
    store = Store(part)
    with store.db:
        store.db.execute("UPDATE runs SET state='running' WHERE key LIKE '%seed=1'")
    store.close()
    page = write_report(part, tmp_path / "out").read_text()
    assert "<b>Partial study:</b> 4 of 8 runs finished" in page


def chromium_dom(index: Path) -> subprocess.CompletedProcess:
    """The report's page as headless Chromium renders it (``--dump-dom``): the page's
    script marks ``<body data-images="loaded" data-count="N">`` once every image decoded.
    Shared with tests/test_report_generic.py."""
    assert CHROMIUM, "Chromium is needed for this test (.ci/run installs Debian's chromium)"
    profile = index.parent / "chromium-profile"
    return subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", f"--user-data-dir={profile}", "--virtual-time-budget=15000",
         "--dump-dom", index.as_uri()], capture_output=True, text=True, timeout=120)


def test_report_in_headless_chromium(report):
    _, index = report
    out = chromium_dom(index)
    assert '<body data-images="loaded" data-count="6">' in out.stdout, out.stderr[-2000:]


def test_report_errors(tmp_path, capsys):
    from stlopt.study.store import Store

    Store(tmp_path / "empty.db").close()
    with pytest.raises(ReportError, match="no study"):
        write_report(tmp_path / "empty.db", tmp_path / "o")
    assert main(["report", str(tmp_path / "missing.db")]) == 1
    assert "no database" in capsys.readouterr().err
    assert not Path(tmp_path / "o" / "index.html").exists()
