"""A damaged store reads the same everywhere (issue 27, item 14): ``summary`` refused
nothing where ``report`` refused a stored ``satisfied = 7``, and ``export`` copied a
damaged store without a word."""

from __future__ import annotations

import sqlite3

import pytest
from test_study import TINY

from stlopt.cli import main
from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store, StoreError

ONE = TINY.replace("seeds = 2", "seeds = 1").replace('["space", "new"]', '["space"]') \
    .replace('["cma", "random"]', '["random"]').replace("budget = 10", "budget = 4")


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    db = tmp_path_factory.mktemp("damage") / "clean.db"
    run_study(study_from_toml(ONE), db, workers=1, progress=False, executor="inline")
    return db


def _damaged(clean, tmp_path, sql: str):
    db = tmp_path / "bad.db"
    db.write_bytes(clean.read_bytes())
    con = sqlite3.connect(db)
    con.execute(sql)
    con.commit()
    con.close()
    return db


def test_flags_refuse_a_satisfaction_that_is_not_0_or_1(clean, tmp_path):
    db = _damaged(clean, tmp_path, "UPDATE evaluations SET satisfied=7 WHERE idx=2")
    with Store(db, readonly=True) as store:
        rid = store.runs()[0]["id"]
        with pytest.raises(StoreError, match=r"evaluation 3 is damaged \(satisfied is 7"):
            store.flags(rid)
    with Store(clean, readonly=True) as store:
        assert len(store.flags(store.runs()[0]["id"])) == 4


def test_summary_refuses_what_report_refuses(clean, tmp_path, capsys):
    db = _damaged(clean, tmp_path, "UPDATE evaluations SET satisfied=7 WHERE idx=2")
    assert main(["summary", str(db)]) == 1
    err = capsys.readouterr().err
    assert "evaluation 3 is damaged (satisfied is 7, not 0 or 1)" in err
    assert "Traceback" not in err
    assert main(["summary", str(clean)]) == 0


@pytest.mark.parametrize("sql, finding", [
    ("UPDATE evaluations SET satisfied=7 WHERE idx=1", "evaluation 2 is damaged"),
    ("UPDATE evaluations SET trace=X'78DEADBEEF' WHERE idx=3",
     "evaluation 4: its trace is damaged"),
    ("DELETE FROM evaluations WHERE idx=0", "is marked done with 3 of its 4 evaluations"),
    ("UPDATE evaluations SET run_id=999 WHERE idx=0", "1 evaluations belong to no run"),
])
def test_export_warns_of_the_damage_it_copies(clean, tmp_path, capsys, sql, finding):
    db = _damaged(clean, tmp_path, sql)
    out = tmp_path / "copy.db"
    assert main(["export", str(db), str(out)]) == 0  # the copy is made: it is the user's data
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert lines and all("warning:" in ln and "is damaged, and so is the copy" in ln
                         for ln in lines), err
    assert finding in err, err
    assert out.exists()


def test_export_of_a_clean_store_says_nothing(clean, tmp_path, capsys):
    assert main(["export", str(clean), str(tmp_path / "copy.db")]) == 0
    assert capsys.readouterr().err == ""
