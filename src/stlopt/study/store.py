"""The SQLite store of studies, runs and evaluations.

WAL journal, one transaction per evaluation: a process killed at any moment loses
at most the evaluation in flight, and a resumed run replays what was stored. Every
configuration is serialised into the database (task file text, metric parameters,
optimiser options), and the schema carries a version from the first release.

Schema (version 1):

- ``meta(key PRIMARY KEY, value)``: ``schema_version``.
- ``studies(id, name UNIQUE, config JSON, created)``.
- ``runs(id, study_id, key UNIQUE per study, task, env, metric, metric_params JSON,
  optimizer, options JSON, seed, budget, state, task_toml, created, finished)``:
  ``state`` is ``running``, ``done`` or ``failed`` (with ``error``).
- ``evaluations(run_id, idx, x JSON, params JSON, value, values JSON, satisfied,
  wall_time, trace BLOB, PRIMARY KEY (run_id, idx))``.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Error
from .run import Evaluation, RunSpec

__all__ = ["Store", "StoreError", "SCHEMA_VERSION"]

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS studies (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, config TEXT NOT NULL,
    created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY, study_id INTEGER NOT NULL REFERENCES studies(id),
    key TEXT NOT NULL, task TEXT NOT NULL, env TEXT NOT NULL, metric TEXT NOT NULL,
    metric_params TEXT NOT NULL, optimizer TEXT NOT NULL, options TEXT NOT NULL,
    seed INTEGER NOT NULL, budget INTEGER NOT NULL, state TEXT NOT NULL,
    error TEXT, task_toml TEXT NOT NULL, created REAL NOT NULL, finished REAL,
    UNIQUE (study_id, key));
CREATE TABLE IF NOT EXISTS evaluations (
    run_id INTEGER NOT NULL REFERENCES runs(id), idx INTEGER NOT NULL,
    x TEXT NOT NULL, params TEXT NOT NULL, value REAL NOT NULL, "values" TEXT NOT NULL,
    satisfied INTEGER NOT NULL, wall_time REAL NOT NULL, trace BLOB NOT NULL,
    PRIMARY KEY (run_id, idx));
"""


class StoreError(Error, RuntimeError):
    """A database that cannot be used (another schema version, a corrupt file)."""


class Store:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not a usable stlopt database ({exc})") from None
        row = self.db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        if row is None:
            self.db.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                            (str(SCHEMA_VERSION),))
        elif int(row[0]) != SCHEMA_VERSION:
            raise StoreError(f"{self.path}: schema version {row[0]}, this stlopt reads "
                             f"version {SCHEMA_VERSION}")

    def close(self) -> None:
        self.db.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield self.db
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    # ------------------------------------------------------------ studies and runs
    def study(self, name: str, config: dict[str, Any]) -> int:
        with self.transaction() as db:
            row = db.execute("SELECT id FROM studies WHERE name=?", (name,)).fetchone()
            if row:
                return int(row[0])
            cur = db.execute("INSERT INTO studies (name, config, created) VALUES (?, ?, ?)",
                             (name, json.dumps(config, sort_keys=True), time.time()))
            return int(cur.lastrowid)

    def run(self, study_id: int, key: str, spec: RunSpec, task_toml: str) -> int:
        """The id of the run ``key`` of the study, created from ``spec`` if new (its
        evaluations so far via `evaluations`)."""
        with self.transaction() as db:
            row = db.execute("SELECT id FROM runs WHERE study_id=? AND key=?",
                             (study_id, key)).fetchone()
            if row:
                return int(row[0])
            cur = db.execute(
                "INSERT INTO runs (study_id, key, task, env, metric, metric_params, optimizer,"
                " options, seed, budget, state, task_toml, created) VALUES "
                "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?)",
                (study_id, key, spec.task.name, spec.env_name, spec.metric,
                 json.dumps(dict(spec.metric_params), sort_keys=True), spec.optimizer,
                 json.dumps(dict(spec.options), sort_keys=True), spec.seed, spec.budget,
                 task_toml, time.time()))
            return int(cur.lastrowid)

    def add(self, run_id: int, ev: Evaluation) -> None:
        """One evaluation, in its own transaction (the unit of crash safety)."""
        with self.transaction() as db:
            db.execute(
                'INSERT INTO evaluations (run_id, idx, x, params, value, "values", satisfied,'
                " wall_time, trace) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run_id, ev.index, json.dumps(ev.x.tolist()), json.dumps(ev.params.tolist()),
                 ev.value, json.dumps(ev.values), int(ev.satisfied), ev.wall_time, ev.trace))

    def finish(self, run_id: int, *, error: str | None = None) -> None:
        with self.transaction() as db:
            db.execute("UPDATE runs SET state=?, error=?, finished=? WHERE id=?",
                       ("failed" if error else "done", error, time.time(), run_id))

    def evaluations(self, run_id: int) -> list[Evaluation]:
        rows = self.db.execute(
            'SELECT idx, x, params, value, "values", satisfied, wall_time, trace FROM '
            "evaluations WHERE run_id=? ORDER BY idx", (run_id,)).fetchall()
        return [Evaluation(int(i), np.array(json.loads(x)), np.array(json.loads(p)), float(v),
                           json.loads(vals), bool(s), float(w), bytes(t))
                for i, x, p, v, vals, s, w, t in rows]

    def runs(self, study_id: int | None = None) -> list[dict[str, Any]]:
        query = ("SELECT id, study_id, key, task, env, metric, metric_params, optimizer, "
                 "options, seed, budget, state, error FROM runs")
        args: tuple[Any, ...] = ()
        if study_id is not None:
            query += " WHERE study_id=?"
            args = (study_id,)
        cols = ("id", "study_id", "key", "task", "env", "metric", "metric_params", "optimizer",
                "options", "seed", "budget", "state", "error")
        out = []
        for row in self.db.execute(query + " ORDER BY id", args):
            d = dict(zip(cols, row, strict=True))
            d["metric_params"] = json.loads(d["metric_params"])
            d["options"] = json.loads(d["options"])
            out.append(d)
        return out
