"""The studies kept in results/ (compact exports, xz-compressed) still give the tables the
README shows and a report, from a fresh clone: the numbers can be checked without
re-running the studies."""

from __future__ import annotations

import csv
import io
import lzma
import shutil
from pathlib import Path

import pytest

from stlopt.cli import main
from stlopt.study.store import Store
from stlopt.study.summary import format_summary, summarize

ROOT = Path(__file__).resolve().parents[1]
KEPT = sorted((ROOT / "results").glob("*.db.xz"))
SUMMARY = {"optimizers-planar": ROOT / "bench" / "results" / "optimizers-study-summary.csv",
           "paper-panda": ROOT / "bench" / "results" / "panda-study-summary.csv"}


def _unpack(path: Path, tmp: Path) -> Path:
    db = tmp / path.name.removesuffix(".xz")
    with lzma.open(path) as src, db.open("wb") as dst:
        shutil.copyfileobj(src, dst)
    return db


def _rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_results_are_kept():
    assert {p.name.removesuffix(".db.xz") for p in KEPT} <= set(SUMMARY)
    assert KEPT, "no kept study in results/"


@pytest.mark.parametrize("path", KEPT, ids=[p.name for p in KEPT])
def test_a_kept_study_gives_its_summary_and_a_report(path, tmp_path):
    db = _unpack(path, tmp_path)
    with Store(db, readonly=True) as store:
        (study,) = store.studies()
        got = _rows(format_summary(summarize(store, study["name"]), "csv"))
    want = _rows(SUMMARY[study["name"]].read_text())
    assert got == want
    assert main(["report", str(db), "-o", str(tmp_path / "report")]) == 0
    assert (tmp_path / "report" / "index.html").is_file()
    assert (tmp_path / "report" / "fig1-paths.png").stat().st_size > 1000
