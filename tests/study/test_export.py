"""A study stopped part way on one machine resumes on another: `stlopt export` writes
one consistent file, and the study run on that file, in another folder, finishes with
the evaluations of an uninterrupted study."""

from __future__ import annotations

import sqlite3

import pytest
from test_study import TINY, dump

from stlopt.cli import main
from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store, StoreError


def test_a_stopped_study_exported_resumes_elsewhere(tmp_path, capsys):
    whole = tmp_path / "whole.db"
    run_study(study_from_toml(TINY), whole, workers=1, progress=False)
    # the stopped study: a copy of it with the last evaluations of one run and two other
    # runs gone, as a kill part way leaves it (runs still marked running)
    here = tmp_path / "machine-a"
    here.mkdir()
    stopped = here / "r.db"
    stopped.write_bytes(whole.read_bytes())
    con = sqlite3.connect(stopped)
    first = con.execute("SELECT id FROM runs ORDER BY id LIMIT 1").fetchone()[0]
    con.execute("DELETE FROM evaluations WHERE run_id=? AND idx >= 6", (first,))
    con.execute("UPDATE runs SET state='running', finished=NULL WHERE id=?", (first,))
    later = [r for (r,) in con.execute("SELECT id FROM runs ORDER BY id DESC LIMIT 2")]
    con.execute(f"DELETE FROM evaluations WHERE run_id IN ({','.join('?' * len(later))})",
                later)
    con.execute(f"UPDATE runs SET state='running', finished=NULL WHERE id IN "
                f"({','.join('?' * len(later))})", later)
    con.commit()
    con.close()

    there = tmp_path / "machine-b"
    there.mkdir()
    out = there / "moved.db"
    assert main(["export", str(stopped), str(out)]) == 0
    shown = capsys.readouterr().out
    assert f"wrote {out}" in shown and "study 'tiny': 5 done, 3 running" in shown
    assert main(["export", str(stopped), str(out)]) == 1  # never overwrites
    assert "exists: export writes a new file" in capsys.readouterr().err
    stopped.unlink()  # the first machine is gone

    with Store(out, readonly=True) as store:
        assert len(store.evaluations(first)) == 6
    run_study(study_from_toml(TINY), out, workers=1, progress=False)
    assert dump(out) == dump(whole)


def test_export_refuses_what_it_cannot_write(tmp_path):
    db = tmp_path / "r.db"
    Store(db).close()
    with Store(db, readonly=True) as store, pytest.raises(StoreError, match="does not exist"):
        store.export(tmp_path / "nowhere" / "x.db")


def test_a_compact_export_keeps_every_value_and_the_reports_traces(tmp_path, capsys):
    from stlopt.report.html import traced_runs
    from stlopt.study.codec import decode_trace
    from stlopt.study.summary import format_summary, summarize

    full = tmp_path / "full.db"
    run_study(study_from_toml(TINY), full, workers=1, progress=False)
    small = tmp_path / "small.db"
    assert main(["export", str(full), str(small), "--compact"]) == 0
    assert "a compact copy" in capsys.readouterr().out
    with Store(full, readonly=True) as a, Store(small, readonly=True) as b:
        keep = traced_runs(a)
        assert keep and keep == traced_runs(b)
        name = a.studies()[0]["name"]
        assert format_summary(summarize(a, name), "csv") == format_summary(summarize(b, name),
                                                                            "csv")
        for run in a.runs(a.studies()[0]["id"]):
            for ea, eb in zip(a.evaluations(run["id"]), b.evaluations(run["id"]), strict=True):
                assert (ea.value, ea.values, ea.satisfied) == (eb.value, eb.values, eb.satisfied)
                assert (eb.trace == ea.trace) if run["id"] in keep else eb.trace == b""
        dropped = next(r["id"] for r in b.runs(b.studies()[0]["id"]) if r["id"] not in keep)
        with pytest.raises(StoreError, match="compact export"):
            decode_trace(b.evaluations(dropped)[0].trace)
    assert main(["report", str(small), "-o", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "fig1-paths.png").stat().st_size > 1000
