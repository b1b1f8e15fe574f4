"""Where sessions are checkpointed: Redis in production, SQLite (WAL) on one machine.

A learner writes a session's checkpoint after every step and every feedback signal, and marks
the sessions that still run as active, so that a restarted learner (or another replica) resumes
them (docs/design.md, Services). A robot's curriculum, the formulas it knows (K_i), is kept
here too.
Records are opaque bytes under a kind ("session", "robot") and an id.
"""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path
from typing import Protocol

import redis

from ling.ownership import Ownership
from ling.settings import RedisTarget
from ling.storage import reachable


class Store(Protocol):
    def put(self, kind: str, key: str, data: bytes, active: bool = False) -> None:
        """Write a record; ``active`` records are those ``active()`` lists."""

    def get(self, kind: str, key: str) -> bytes | None: ...

    def active(self, kind: str) -> list[bytes]:
        """Every active record of ``kind``."""

    def ping(self) -> None:
        """Raise when the store cannot be reached (the service's health check)."""

    def close(self) -> None: ...


_sqlite_reachable = reachable("the session store (SQLite)")
_redis_reachable = reachable("the session store's Redis")


class SqliteStore:
    """One file; safe for the threads of one process (a lock around one connection), and
    owned by that process (``<file>.lock``): a second learner on the file would resume and
    drive the same sessions, so it gets ``ling.ownership.InUse`` naming the first."""

    def __init__(self, path: Path) -> None:
        self._owner = Ownership(path.with_name(path.name + ".lock"), "a learner")
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")  # durable across process crashes
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS records (kind TEXT NOT NULL, key TEXT NOT NULL,"
            " active INTEGER NOT NULL, data BLOB NOT NULL, PRIMARY KEY (kind, key))"
        )
        self._lock = threading.Lock()

    @_sqlite_reachable
    def put(self, kind: str, key: str, data: bytes, active: bool = False) -> None:
        with self._lock:
            self._db.execute(
                "INSERT INTO records VALUES (?, ?, ?, ?) ON CONFLICT (kind, key)"
                " DO UPDATE SET active = excluded.active, data = excluded.data",
                (kind, key, int(active), data),
            )

    @_sqlite_reachable
    def get(self, kind: str, key: str) -> bytes | None:
        with self._lock:
            row = self._db.execute(
                "SELECT data FROM records WHERE kind = ? AND key = ?", (kind, key)
            ).fetchone()
        return None if row is None else bytes(row[0])

    @_sqlite_reachable
    def active(self, kind: str) -> list[bytes]:
        with self._lock:
            rows = self._db.execute(
                "SELECT data FROM records WHERE kind = ? AND active = 1 ORDER BY key", (kind,)
            ).fetchall()
        return [bytes(r[0]) for r in rows]

    @_sqlite_reachable
    def ping(self) -> None:
        with self._lock:
            self._db.execute("SELECT 1 FROM records LIMIT 1").fetchall()

    def close(self) -> None:
        with self._lock:
            self._db.close()
        self._owner.release()


class RedisStore:
    """A string per record and a set of the active ones per kind, written together (MULTI)."""

    def __init__(self, target: RedisTarget, prefix: str = "ling:learner") -> None:
        self._redis = redis.Redis.from_url(target.url, **target.options())
        self._prefix = prefix
        self._redis.ping()  # fail at start, not at the first checkpoint

    def _key(self, kind: str, key: str) -> str:
        return f"{self._prefix}:{kind}:{key}"

    def _active(self, kind: str) -> str:
        return f"{self._prefix}:active:{kind}"

    @_redis_reachable
    def put(self, kind: str, key: str, data: bytes, active: bool = False) -> None:
        with self._redis.pipeline(transaction=True) as pipe:
            pipe.set(self._key(kind, key), data)
            if active:
                pipe.sadd(self._active(kind), key)
            else:
                pipe.srem(self._active(kind), key)
            pipe.execute()

    @_redis_reachable
    def get(self, kind: str, key: str) -> bytes | None:
        data = self._redis.get(self._key(kind, key))
        return None if data is None else bytes(data)  # type: ignore[arg-type]

    @_redis_reachable
    def active(self, kind: str) -> list[bytes]:
        keys = sorted(k.decode() for k in self._redis.smembers(self._active(kind)))  # type: ignore[union-attr]
        values = self._redis.mget([self._key(kind, k) for k in keys]) if keys else []
        return [bytes(v) for v in values if v is not None]  # type: ignore[union-attr]

    @_redis_reachable
    def ping(self) -> None:
        self._redis.ping()

    def close(self) -> None:
        self._redis.close()


def open_store(target: RedisTarget | None, prefix: str, database: Path) -> Store:
    return RedisStore(target, prefix) if target else SqliteStore(database)
