"""The SQLite store of studies, runs and evaluations; all of stlopt's SQL is here.

WAL journal, one transaction per evaluation: a process killed at any moment loses
at most the evaluation in flight, and a resumed run replays what was stored. Every
run carries its canonical configuration and its hash (`identity.run_config`), so a
run is continued or reported only under the configuration it was made with.

Readers (``summary``, ``report``) open the file read-only: they never create a
database, add tables to another application's file or switch its journal mode, and
they work on a read-only file system. Every damaged part (a missing table or
column, a bad schema version, undecodable JSON or trace, a run marked done without
its evaluations) is a `StoreError` that names it.

Schema (version 2):

- ``meta(key PRIMARY KEY, value)``: ``schema_version``, ``application`` = ``stlopt``.
- ``studies(id, name UNIQUE, config JSON, created)``: ``config`` holds the study's
  identity (`identity.study_identity`) and the study file's text.
- ``runs(id, study_id, key UNIQUE per study, task, env, metric, metric_params JSON,
  optimizer, options JSON, seed, budget, state, error, task_toml, created, finished,
  config JSON, config_hash, stop JSON)``: ``state`` is ``running``, ``done`` or
  ``failed`` (with ``error``); ``stop`` holds the optimiser's diagnostics (e.g.
  BO's failed GP fits).
- ``evaluations(run_id, idx, x JSON, params JSON, value, values JSON, satisfied,
  wall_time, trace BLOB, PRIMARY KEY (run_id, idx))``.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
import urllib.parse
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from .errors import StoreError
from .identity import StudyChangedError, config_hash, differences, run_config
from .loop import Evaluation, RunConfig

__all__ = ["Store", "StoreError", "SCHEMA_VERSION", "StoreLock"]

SCHEMA_VERSION = 2

_TABLES = {
    "meta": ("key", "value"),
    "studies": ("id", "name", "config", "created"),
    "runs": ("id", "study_id", "key", "task", "env", "metric", "metric_params", "optimizer",
             "options", "seed", "budget", "state", "error", "task_toml", "created", "finished",
             "config", "config_hash", "stop"),
    "evaluations": ("run_id", "idx", "x", "params", "value", "values", "satisfied",
                    "wall_time", "trace"),
}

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
    config TEXT NOT NULL, config_hash TEXT NOT NULL, stop TEXT,
    UNIQUE (study_id, key));
CREATE TABLE IF NOT EXISTS evaluations (
    run_id INTEGER NOT NULL REFERENCES runs(id), idx INTEGER NOT NULL,
    x TEXT NOT NULL, params TEXT NOT NULL, value REAL NOT NULL, "values" TEXT NOT NULL,
    satisfied INTEGER NOT NULL, wall_time REAL NOT NULL, trace BLOB NOT NULL,
    PRIMARY KEY (run_id, idx));
"""

_RUN_COLS = ("id", "study_id", "key", "task", "env", "metric", "metric_params", "optimizer",
             "options", "seed", "budget", "state", "error", "config_hash", "stop")


class RunRow(TypedDict):
    """A row of the runs table as `Store.runs` gives it (its JSON columns decoded): a
    plain dict at run time, typed by column for readers."""

    id: int
    study_id: int
    key: str
    task: str
    env: str
    metric: str
    metric_params: dict[str, object]
    optimizer: str
    options: dict[str, object]
    seed: int
    budget: int
    state: str  # running, done or failed
    error: str | None
    config_hash: str
    stop: dict[str, object]


def _loads(text: str | bytes, where: str) -> Any:  # JSON: whatever it holds
    try:
        return json.loads(text)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{where} is not valid JSON ({exc}): the database is damaged") from None


class Store:
    """A study database. ``readonly=True`` for readers: the file must exist and is
    opened with SQLite's read-only mode (immutable on a read-only file system)."""

    def __init__(self, path: str | Path, *, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        if readonly:
            self.db = self._open_readonly()
        else:
            self.db = self._open_writer()
        self._check()

    # ------------------------------------------------------------ opening
    def _open_writer(self) -> sqlite3.Connection:
        if self.path.is_dir():
            raise StoreError(f"{self.path} is a folder, not a database file")
        if not self.path.parent.is_dir():
            raise StoreError(f"{self.path}: the folder {str(self.path.parent)!r} does not exist")
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        try:
            db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
            if not fresh:
                self._refuse_foreign(db)
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=NORMAL")
            if fresh:
                db.executescript(_SCHEMA)
                db.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                           (str(SCHEMA_VERSION),))
                db.execute("INSERT OR IGNORE INTO meta VALUES ('application', 'stlopt')")
        except sqlite3.DatabaseError as exc:
            raise StoreError(self._explain(exc)) from None
        return db

    def _open_readonly(self) -> sqlite3.Connection:
        if not self.path.exists():
            raise StoreError(f"no database {str(self.path)!r}")
        if self.path.is_dir():
            raise StoreError(f"{self.path} is a folder, not a database file")
        if self.path.stat().st_size == 0:
            raise StoreError(f"{self.path} is an empty file, not a study database")
        quoted = urllib.parse.quote(str(self.path.resolve()))
        last: Exception | None = None
        wal = Path(f"{self.path}-wal")
        for mode in ("mode=ro", "mode=ro&immutable=1"):
            if "immutable" in mode and wal.exists() and wal.stat().st_size > 0:
                raise self._unreadable_wal(wal)
            try:
                db = sqlite3.connect(f"file:{quoted}?{mode}", uri=True, timeout=60.0,
                                     isolation_level=None)
                empty = db.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()[0] == 0
                if empty and wal.exists() and wal.stat().st_size > 0:
                    db.close()
                    raise self._unreadable_wal(wal)
                self._refuse_foreign(db)
                return db
            except StoreError:
                raise
            except sqlite3.DatabaseError as exc:  # WAL on a read-only folder: immutable
                last = exc
        raise StoreError(self._explain(last))  # type: ignore[arg-type]

    def _unreadable_wal(self, wal: Path) -> StoreError:
        """Immutable mode ignores the write-ahead log: the newest data would be missing."""
        return StoreError(
            f"{self.path}: its write-ahead log {wal.name} holds data that cannot be read in a "
            f"read-only folder (SQLite needs to create {self.path.name}-shm there); copy the "
            "database with its -wal file to a writable folder, or run `sqlite3 FILE 'PRAGMA "
            "wal_checkpoint'` where it is writable")

    def _explain(self, exc: Exception) -> str:
        text = str(exc)
        if "not a database" in text or "malformed" in text or "file is encrypted" in text:
            return f"{self.path}: not a usable stlopt database ({text})"
        if "full" in text:
            return f"{self.path}: the disk is full ({text}); free space and re-run to resume"
        return f"{self.path}: {text}"

    def _refuse_foreign(self, db: sqlite3.Connection) -> None:
        names = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not names:
            return
        if "meta" not in names or not names & {"studies", "runs"}:
            shown = ", ".join(sorted(names)[:6])
            raise StoreError(f"{self.path} is a SQLite database of another application "
                             f"(tables {shown}), not a study database; it was left unchanged")

    def _check(self) -> None:
        """The schema this stlopt reads, every table and column present."""
        try:
            row = self.db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            tables = {name: [c[1] for c in self.db.execute(f"PRAGMA table_info({name})")]
                      for name in _TABLES}
        except sqlite3.DatabaseError as exc:
            raise StoreError(self._explain(exc)) from None
        if row is None:
            raise StoreError(f"{self.path}: no schema version in table meta: the database is "
                             "damaged or not a study database")
        try:
            version = int(row[0])
        except (TypeError, ValueError):
            raise StoreError(f"{self.path}: schema version {row[0]!r} is not a number: the "
                             "database is damaged") from None
        if version != SCHEMA_VERSION:
            older = (" (written by stlopt 0.1, whose runs carry no configuration identity: "
                     "re-run its studies into a new database)" if version < SCHEMA_VERSION
                     else " (written by a newer stlopt: upgrade to read it)")
            raise StoreError(f"{self.path}: schema version {version}, this stlopt reads "
                             f"version {SCHEMA_VERSION}{older}")
        for name, cols in _TABLES.items():
            have = tables[name]
            if not have:
                raise StoreError(f"{self.path}: table {name!r} is missing: the database is "
                                 "damaged")
            missing = [c for c in cols if c not in have]
            if missing:
                raise StoreError(f"{self.path}: table {name!r} lacks column(s) "
                                 f"{', '.join(missing)}: the database is damaged")

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        if self.readonly:
            raise StoreError(f"{self.path}: opened read-only")
        try:
            self.db.execute("BEGIN IMMEDIATE")
        except sqlite3.DatabaseError as exc:
            raise StoreError(self._explain(exc)) from None
        try:
            yield self.db
        except sqlite3.DatabaseError as exc:
            self._rollback()
            raise StoreError(self._explain(exc)) from None
        except BaseException:
            self._rollback()
            raise
        try:
            self.db.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            self._rollback()
            raise StoreError(self._explain(exc)) from None

    def _rollback(self) -> None:
        """Undo the open transaction, if SQLite has not already: on a full disk it rolls
        back by itself, and a second ROLLBACK ("cannot rollback - no transaction is
        active") used to replace the disk-full error with an internal one."""
        if self.db.in_transaction:
            with suppress(sqlite3.DatabaseError):
                self.db.execute("ROLLBACK")

    def _query(self, sql: str, args: tuple[object, ...] = ()) -> list[tuple[Any, ...]]:
        try:
            return self.db.execute(sql, args).fetchall()
        except sqlite3.DatabaseError as exc:
            raise StoreError(self._explain(exc)) from None

    # ------------------------------------------------------------ studies
    def find_study(self, name: str) -> tuple[int, dict[str, object]] | None:
        rows = self._query("SELECT id, config FROM studies WHERE name=?", (name,))
        if not rows:
            return None
        return int(rows[0][0]), _loads(rows[0][1], f"study {name!r}: its configuration")

    def create_study(self, name: str, config: dict[str, object]) -> int:
        with self.transaction() as db:
            cur = db.execute("INSERT INTO studies (name, config, created) VALUES (?, ?, ?)",
                             (name, json.dumps(config, sort_keys=True), time.time()))
            return int(cur.lastrowid)

    def set_study_config(self, study_id: int, config: dict[str, object]) -> None:
        with self.transaction() as db:
            db.execute("UPDATE studies SET config=? WHERE id=?",
                       (json.dumps(config, sort_keys=True), study_id))

    def studies(self) -> list[dict[str, object]]:
        """Every study with its run counts per state, oldest first."""
        out = []
        for sid, name, config, created in self._query(
                "SELECT id, name, config, created FROM studies ORDER BY id"):
            states = dict(self._query("SELECT state, COUNT(*) FROM runs WHERE study_id=? "
                                      "GROUP BY state", (sid,)))
            out.append({"id": int(sid), "name": name, "created": created,
                        "config": _loads(config, f"study {name!r}: its configuration"),
                        "states": {k: int(v) for k, v in states.items()}})
        return out

    def study_id(self, name: str) -> int:
        found = self.find_study(name)
        if found is None:
            names = [s["name"] for s in self.studies()]
            listed = ", ".join(repr(n) for n in names) or "none"
            raise StoreError(f"{self.path}: no study named {name!r}; studies: {listed}")
        return found[0]

    # ------------------------------------------------------------ runs
    def register_run(self, study_id: int, key: str, spec: RunConfig) -> int:
        """The id of the run ``key`` of the study, created from ``spec`` if new. An
        existing run made with another configuration is refused with the differences."""
        config = run_config(spec)
        digest = config_hash(config)
        with self.transaction() as db:
            row = db.execute("SELECT id, config_hash, config FROM runs WHERE study_id=? AND "
                             "key=?", (study_id, key)).fetchone()
            if row:
                if row[1] != digest:
                    old = _loads(row[2], f"run {key!r}: its configuration")
                    diff = "\n  ".join(differences(old, config)) or "(hash only)"
                    raise StudyChangedError(
                        f"{self.path}: run {key!r} was made with another configuration:\n  "
                        f"{diff}\ncontinuing it would mix two experiments in one run; use "
                        "another study name or database")
                return int(row[0])
            cur = db.execute(
                "INSERT INTO runs (study_id, key, task, env, metric, metric_params, optimizer,"
                " options, seed, budget, state, task_toml, created, config, config_hash) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?, ?, ?)",
                (study_id, key, spec.task.name, spec.env_name, spec.metric,
                 json.dumps(config["metric_params"], sort_keys=True), spec.optimizer,
                 json.dumps(config["options"], sort_keys=True), spec.seed, spec.budget,
                 spec.task.text or "", time.time(), json.dumps(config, sort_keys=True), digest))
            return int(cur.lastrowid)

    def add(self, run_id: int, ev: Evaluation) -> None:
        """One evaluation, in its own transaction (the unit of crash safety)."""
        with self.transaction() as db:
            db.execute(
                'INSERT INTO evaluations (run_id, idx, x, params, value, "values", satisfied,'
                " wall_time, trace) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run_id, ev.index, json.dumps(ev.x.tolist()), json.dumps(ev.params.tolist()),
                 ev.value, json.dumps(ev.values), int(ev.satisfied), ev.wall_time, ev.trace))

    def finish(self, run_id: int, *, error: str | None = None,
               stop: dict[str, object] | None = None) -> None:
        with self.transaction() as db:
            db.execute("UPDATE runs SET state=?, error=?, finished=?, stop=? WHERE id=?",
                       ("failed" if error else "done", error, time.time(),
                        json.dumps(stop or {}, sort_keys=True), run_id))

    def evaluations(self, run_id: int) -> list[Evaluation]:
        rows = self._query(
            'SELECT idx, x, params, value, "values", satisfied, wall_time, trace FROM '
            "evaluations WHERE run_id=? ORDER BY idx", (run_id,))
        out = []
        for i, x, p, v, vals, s, w, t in rows:
            where = f"run {run_id}, evaluation {int(i) + 1}"
            try:
                xs = np.array(_loads(x, f"{where}: x"), dtype=float)
                ps = np.array(_loads(p, f"{where}: params"), dtype=float)
                values = _loads(vals, f"{where}: values")
                if xs.ndim != 1 or ps.shape != xs.shape:
                    raise ValueError("x and params must be lists of one length")
                if not isinstance(values, dict) or not all(
                        v is None or isinstance(v, int | float) for v in values.values()):
                    raise ValueError("values must map metric names to numbers")
                if s not in (0, 1):
                    raise ValueError(f"satisfied is {s!r}, not 0 or 1")
                out.append(Evaluation(int(i), xs, ps, float(v), values, bool(s), float(w),
                                      bytes(t)))
            except (TypeError, ValueError) as exc:
                raise StoreError(f"{self.path}: {where} is damaged ({exc})") from None
        return out

    def runs(self, study_id: int | None = None) -> list[RunRow]:
        query = f"SELECT {', '.join(_RUN_COLS)} FROM runs"
        args: tuple[object, ...] = ()
        if study_id is not None:
            query += " WHERE study_id=?"
            args = (study_id,)
        out = []
        for row in self._query(query + " ORDER BY id", args):
            d = dict(zip(_RUN_COLS, row, strict=True))
            where = f"run {d['key']!r}"
            if d["state"] not in ("running", "done", "failed"):
                raise StoreError(f"{self.path}: {where} has the state {d['state']!r} (running, "
                                 "done or failed expected): the database is damaged")
            d["metric_params"] = _loads(d["metric_params"], f"{where}: metric_params")
            d["options"] = _loads(d["options"], f"{where}: options")
            d["stop"] = _loads(d["stop"], f"{where}: stop") if d["stop"] else {}
            out.append(d)
        return out

    def task_toml(self, run_id: int) -> str:
        return str(self._query("SELECT task_toml FROM runs WHERE id=?", (run_id,))[0][0])

    def export(self, dest: str | Path, *, keep_traces: set[int] | None = None) -> Path:
        """A consistent copy of the whole database in one file (``VACUUM INTO``: the WAL's
        committed transactions included, nothing half-written), for resuming or reporting
        on another machine. A study running meanwhile is copied as of its last commit.
        ``keep_traces``: a compact copy, with the traces of only these runs (the others'
        emptied: every value, flag and parameter is kept, so summaries and reports work,
        but not a resume, which the traces are not needed for either, nor re-scoring)."""
        dest = Path(dest)
        if dest.exists():
            raise StoreError(f"{dest} exists: export writes a new file")
        if not dest.parent.is_dir():
            raise StoreError(f"{dest}: the folder {str(dest.parent)!r} does not exist")
        try:
            self.db.execute("VACUUM INTO ?", (str(dest),))
            if keep_traces is not None:
                out = sqlite3.connect(dest)
                try:
                    ids = ",".join(str(int(i)) for i in sorted(keep_traces)) or "-1"
                    out.execute(f"UPDATE evaluations SET trace = x'' WHERE run_id NOT IN ({ids})")
                    out.commit()
                    out.execute("VACUUM")
                finally:
                    out.close()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"cannot export {self.path} to {dest}: {exc}") from None
        return dest

    def orphans(self) -> int:
        """Evaluations whose run is gone (a deleted runs row): a damaged store."""
        return int(self._query("SELECT COUNT(*) FROM evaluations WHERE run_id NOT IN "
                               "(SELECT id FROM runs)")[0][0])

    def flags(self, run_id: int) -> list[bool]:
        """Satisfaction of each evaluation; a stored value other than 0 / 1 is damage
        (``summary`` counted ``satisfied = 7`` as satisfied while ``report`` refused)."""
        rows = self._query("SELECT idx, satisfied FROM evaluations WHERE run_id=? ORDER BY idx",
                           (run_id,))
        for i, s in rows:
            if s not in (0, 1):
                raise StoreError(f"{self.path}: run {run_id}, evaluation {int(i) + 1} is "
                                 f"damaged (satisfied is {s!r}, not 0 or 1)")
        return [bool(s) for _, s in rows]

    def damage(self, limit: int = 5) -> list[str]:
        """What is damaged in the store (at most ``limit`` findings): the checks readers
        make (tables, JSON, states, satisfaction flags, traces, runs marked done without
        their evaluations, evaluations of no run), made over every row, so that a copy
        (``export``) can say what it carries along."""
        from .codec import decode_trace

        found: list[str] = []
        orphans = self.orphans()
        if orphans:
            found.append(f"{orphans} evaluations belong to no run")
        try:
            runs = self.runs()
        except StoreError as exc:
            return [*found, str(exc)]
        for run in runs:
            where = f"run {run['key']!r}"
            try:
                evs = self.evaluations(run["id"])
                if run["state"] == "done" and len(evs) != run["budget"]:
                    found.append(f"{where} is marked done with {len(evs)} of its "
                                 f"{run['budget']} evaluations")
                for e in evs:
                    if e.trace:  # empty: a compact export's dropped trace
                        decode_trace(e.trace, where=f"{where}, evaluation {e.index + 1}: "
                                                    "its trace")
            except StoreError as exc:
                found.append(str(exc))
            if len(found) >= limit:
                break
        return found[:limit]

    def progress(self, study_id: int) -> tuple[int, int]:
        """(evaluations stored, runs no longer running) of a study."""
        n_eval = self._query("SELECT COUNT(*) FROM evaluations e JOIN runs r ON e.run_id = r.id"
                             " WHERE r.study_id=?", (study_id,))[0][0]
        n_done = self._query("SELECT COUNT(*) FROM runs WHERE study_id=? AND state!='running'",
                             (study_id,))[0][0]
        return int(n_eval), int(n_done)


class StoreLock:
    """One writing study per database, across processes, released however the holder
    dies (``flock`` on ``DB.lock``). A second ``stlopt study`` on the same file used to
    do all the work again and die of an IntegrityError; it now refuses in one line.

    Workers hold the companion ``DB.lock.workers`` shared: a new study waits until the
    workers of a killed one are gone (they end within a second of their parent)."""

    def __init__(self, db: str | Path) -> None:
        self.path = Path(f"{db}.lock")
        self.fd: int | None = None

    def acquire(self, wait_workers: float = 10.0) -> None:
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise StoreError(f"cannot create the lock file {str(self.path)!r}: "
                             f"{exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise StoreError(f"{str(self.path)[:-5]} is in use by another stlopt study "
                             f"({holder}); wait for it to finish, or use another --db") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} since {time.strftime('%H:%M:%S')}".encode(), 0)
        self.fd = fd
        wfd = os.open(f"{self.path}.workers", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            deadline = time.monotonic() + wait_workers
            while True:
                try:
                    fcntl.flock(wfd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except OSError:
                    if time.monotonic() > deadline:
                        self.release()
                        raise StoreError(f"workers of an earlier study on {str(self.path)[:-5]}"
                                         " are still running; stop them first") from None
                    time.sleep(0.2)
        finally:
            os.close(wfd)

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> StoreLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def hold_worker_lock(db: str | Path) -> None:
    """In a worker: hold ``DB.lock.workers`` shared for the process's lifetime."""
    import fcntl

    try:
        fd = os.open(f"{db}.lock.workers", os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(fd, fcntl.LOCK_SH)
    except OSError:  # a file system without locks: the parent watch still ends workers
        pass
