"""The embedded store: one SQLite file in WAL mode, for a machine without Redis.

Table ``entries`` holds the entries, table ``changes`` the feed (revision = its AUTOINCREMENT
rowid, never reused, so it only increases); an entry's confirmations are a JSON list in its row
(a file made before they existed gains the column, empty, on opening). Several processes may
open the same file: writes take the write lock up front (BEGIN IMMEDIATE), readers never block
them (WAL). Another process's changes are seen by polling every ``POLL_S``; this process's own
at once. ``synchronous=NORMAL``: a committed change survives a crash of the process, not always
a power cut.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

from knowledge.entries import Change, ChangeKind, Entry, Scope
from knowledge.store import FEED_LENGTH, Decision, Store, admitted
from ling.limits import MAX_TRAINER_ENTRIES
from ling.waiting import poll

POLL_S = 0.05
_BATCH = 1_000
_SCHEMA = """
CREATE TABLE IF NOT EXISTS entries (
    id TEXT PRIMARY KEY, command TEXT NOT NULL, formula TEXT NOT NULL,
    environment TEXT NOT NULL, trainer TEXT NOT NULL, robot TEXT NOT NULL, fleet TEXT NOT NULL,
    scope TEXT NOT NULL, taught_count INTEGER NOT NULL, used_count INTEGER NOT NULL,
    created INTEGER NOT NULL, updated INTEGER NOT NULL,
    confirmations TEXT NOT NULL DEFAULT '[]'
) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS entries_by_trainer ON entries (trainer, id);
CREATE INDEX IF NOT EXISTS entries_by_fleet ON entries (fleet, scope, id);
CREATE TABLE IF NOT EXISTS changes (
    revision INTEGER PRIMARY KEY AUTOINCREMENT, kind TEXT NOT NULL, entry TEXT NOT NULL
);
"""
_UPSERT = (
    "INSERT OR REPLACE INTO entries VALUES (:id, :command, :formula, :environment, :trainer, "
    ":robot, :fleet, :scope, :taught_count, :used_count, :created, :updated, :confirmations)"
)
_CONFIRMATIONS = "ALTER TABLE entries ADD COLUMN confirmations TEXT NOT NULL DEFAULT '[]'"


class SqliteStore(Store):
    def __init__(self, path: Path, quota: int = MAX_TRAINER_ENTRIES) -> None:
        super().__init__(quota)
        path.parent.mkdir(parents=True, exist_ok=True)
        # autocommit mode: transactions are explicit (BEGIN IMMEDIATE)
        self._db = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA busy_timeout = 10000")
        self._db.execute("PRAGMA journal_mode = WAL")
        self._db.execute("PRAGMA synchronous = NORMAL")
        self._db.executescript(_SCHEMA)
        with self._db:  # another process may be adding the column too
            self._db.execute("BEGIN IMMEDIATE")
            columns = {row["name"] for row in self._db.execute("PRAGMA table_info(entries)")}
            if "confirmations" not in columns:
                self._db.execute(_CONFIRMATIONS)
        self._lock = threading.Lock()  # one connection, shared by the threads of the process
        self._written = threading.Condition()  # notified on this process's writes
        self._writes = 0

    def _write(self, entry_id: str, decide: Decision) -> tuple[Entry | None, Change | None]:
        with self._lock, self._db:
            self._db.execute("BEGIN IMMEDIATE")
            row = self._db.execute("SELECT * FROM entries WHERE id = ?", (entry_id,)).fetchone()
            before = None if row is None else Entry.from_fields(dict(row))
            decision = decide(before)
            if decision is None:
                return before, None
            kind, entry = decision
            if before is None:
                (held,) = self._db.execute(
                    "SELECT count(*) FROM entries WHERE trainer = ? AND fleet = ?",
                    (entry.trainer, entry.fleet),
                ).fetchone()
                admitted(entry, held, self.quota)
            if kind is ChangeKind.DELETE:
                self._db.execute("DELETE FROM entries WHERE id = ?", (entry_id,))
            else:
                self._db.execute(_UPSERT, entry.fields())
            revision = self._db.execute(
                "INSERT INTO changes (kind, entry) VALUES (?, ?)",
                (kind.value, json.dumps(entry.fields())),
            ).lastrowid
            assert revision is not None
            if revision % _BATCH == 0:
                self._db.execute(
                    "DELETE FROM changes WHERE revision <= ?", (revision - FEED_LENGTH,)
                )
        with self._written:
            self._writes += 1
            self._written.notify_all()
        return before, Change(kind, entry, str(revision))

    def _visible(self, trainer: str, fleet: str, after: str, limit: int) -> list[Entry]:
        return self._entries(
            "SELECT * FROM entries WHERE id > ? AND fleet = ? AND (trainer = ? OR scope = ?) "
            "ORDER BY id LIMIT ?",
            (after, fleet, trainer, Scope.FLEET.value, limit),
        )

    def get(self, entry_id: str) -> Entry | None:
        found = self._entries("SELECT * FROM entries WHERE id = ?", (entry_id,))
        return found[0] if found else None

    def entries(self) -> Iterator[Entry]:
        after = ""
        while page := self._entries(
            "SELECT * FROM entries WHERE id > ? ORDER BY id LIMIT ?", (after, _BATCH)
        ):
            yield from page
            after = page[-1].id

    def mark_used(self, entry_ids: Sequence[str]) -> dict[str, int]:
        if not entry_ids:
            return {}
        marks = ",".join("?" * len(entry_ids))
        with self._lock:
            rows = self._db.execute(
                f"UPDATE entries SET used_count = used_count + 1 WHERE id IN ({marks}) "
                "RETURNING id, used_count",
                tuple(entry_ids),
            ).fetchall()
        return {row["id"]: row["used_count"] for row in rows}

    def head(self) -> str:
        with self._lock:
            row = self._db.execute("SELECT coalesce(max(revision), 0) FROM changes").fetchone()
        return str(row[0])

    def changes(self, after: str, timeout: float) -> list[Change]:
        def read(left: float) -> list[Change] | None:
            with self._written:
                seen = self._writes
            with self._lock:
                rows = self._db.execute(
                    "SELECT revision, kind, entry FROM changes WHERE revision > ? "
                    "ORDER BY revision LIMIT ?",
                    (int(after), _BATCH),
                ).fetchall()
            if rows:
                return [
                    Change(
                        ChangeKind(row["kind"]),
                        Entry.from_fields(json.loads(row["entry"])),
                        str(row["revision"]),
                    )
                    for row in rows
                ]
            with self._written:  # woken by a write here; another process's is seen by polling
                if self._writes == seen:
                    self._written.wait(min(POLL_S, left))
            return None

        return poll(read, timeout, interval=0.0) or []

    def ping(self) -> None:
        with self._lock:
            self._db.execute("SELECT 1 FROM changes LIMIT 1").fetchall()

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def _entries(self, sql: str, parameters: tuple[str | int, ...]) -> list[Entry]:
        with self._lock:
            return [Entry.from_fields(dict(row)) for row in self._db.execute(sql, parameters)]
