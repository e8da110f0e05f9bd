"""A full disk stops a study once, with one message, and the study resumes exactly
(issue 27, item 13). Before: every run printed "internal error OperationalError: cannot
rollback - no transaction is active (please report it)" (SQLite had rolled back by
itself, and the second ROLLBACK replaced the disk-full error).

The disk is "full" when the database reaches a page limit (SQLite's
``max_page_count``: the same SQLITE_FULL error as a full disk), set on every connection
by a ``sitecustomize`` module, so that it also holds in the pool's worker processes.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap

import pytest
from test_study import TINY, dump

from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store, StoreError

TEXT = TINY.replace("budget = 10", "budget = 40")

SITE = textwrap.dedent("""
    import os
    import sqlite3

    _connect = sqlite3.connect

    def connect(*args, **kwargs):
        con = _connect(*args, **kwargs)
        con.execute(f"PRAGMA max_page_count = {int(os.environ['FULL_AT_PAGES'])}")
        return con

    sqlite3.connect = connect
""")


def _pages(db) -> int:
    con = sqlite3.connect(db)
    try:
        return con.execute("PRAGMA page_count").fetchone()[0]
    finally:
        con.close()


@pytest.mark.parametrize("executor", ["local", "inline"])
def test_a_full_disk_stops_the_study_once_and_it_resumes_exactly(tmp_path, executor):
    clean = tmp_path / "clean.db"
    run_study(study_from_toml(TEXT), clean, workers=2, progress=False)
    full_size = _pages(clean)
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITE)
    spec = tmp_path / "s.toml"
    spec.write_text(TEXT)
    db = tmp_path / "r.db"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), *sys.path]),
           "FULL_AT_PAGES": str(full_size // 2)}
    cmd = [sys.executable, "-m", "stlopt.cli", "study", str(spec), "--db", str(db),
           "--workers", "2", "--no-progress", "--executor", executor]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 1, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, out.stderr  # one message, not one per run
    assert "the disk is full" in lines[0] and "re-run to resume" in lines[0], lines[0]
    assert "internal error" not in out.stderr and "Traceback" not in out.stderr
    with Store(db, readonly=True) as store:  # nothing marked failed: every run resumes
        assert {r["state"] for r in store.runs()} <= {"running", "done"}
        assert 0 < sum(len(store.evaluations(r["id"])) for r in store.runs()) < 8 * 40
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert dump(db) == dump(clean)


def test_a_failed_commit_is_the_disk_full_error_not_a_rollback_error(tmp_path):
    db = tmp_path / "r.db"
    store = Store(db)
    store.db.execute(f"PRAGMA max_page_count = {_pages(db) + 1}")
    with pytest.raises(StoreError, match="the disk is full") as info, \
            store.transaction() as con:
        con.execute("CREATE TABLE filler (x BLOB)")
        con.execute("INSERT INTO filler VALUES (?)", (b"\0" * 200_000,))
    assert "rollback" not in str(info.value)
    store.close()
