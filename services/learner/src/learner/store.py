"""Where sessions are checkpointed: Redis in production, SQLite (WAL) on one machine.

A learner writes a session's checkpoint after every step and every feedback signal, and marks
the sessions that still run as active, so that a restarted learner (or another replica) resumes
them (docs/design.md, Services). A robot's curriculum, the formulas it knows (K_i), is kept
here too.
Records are opaque bytes under a kind ("session", "robot") and an id.

Any learner on the store may drive any session; which one does is a lease on the session's
robot (``Lease``), so that two learners never drive one robot. A lease lasts a number of
seconds unless its holder renews it, and each one taken gets a fencing token one higher than
the robot's last: a checkpoint written with a lease whose token is no longer the robot's latest
(its learner stalled, and another took the robot) is refused with ``LeaseLost``. Redis keeps a
lease's time itself (``PX``); SQLite, on one machine, by the wall clock its processes share.

Redis keys, all under the hash tag ``{prefix}`` (``ling.storage.tagged``), so that a record,
its kind's active set and its robot's fence are in one cluster slot for the transaction or the
script that writes them together:

| key | type | what |
|---|---|---|
| ``{prefix}:<kind>:<id>`` | string | a record |
| ``{prefix}:active:<kind>`` | set | the ids of the kind's active records |
| ``{prefix}:lease:<robot>`` | string, ``PX`` | ``<token> <session> <owner> <address>`` |
| ``{prefix}:fence:<robot>`` | string | the robot's latest token |
| ``{prefix}:schema`` | string | ``2``: the keys are under the hash tag |

Before the hash tag the keys were ``<prefix>:...`` (a lease ``<prefix>:lease:{<robot>}``); the
first learner of this release on a Redis moves them under it (``RedisStore._migrate``).
"""

from __future__ import annotations

import contextlib
import logging
import sqlite3
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import redis

from ling.errors import Unavailable
from ling.settings import RedisTarget
from ling.storage import glob_escaped, reachable, redis_client, tagged

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Lease:
    """Learner ``owner``, reached at ``address``, drives ``session_id`` on ``robot_id``; the
    ``token`` fences its checkpoints."""

    robot_id: str
    session_id: str
    owner: str
    address: str
    token: int

    def text(self) -> str:
        """Everything but the robot and the token, as stored (none of them holds a space)."""
        return f"{self.session_id} {self.owner} {self.address}"

    @classmethod
    def parse(cls, robot_id: str, token: int, text: str) -> Lease:
        session_id, owner, address = text.split(" ", 2)
        return cls(robot_id, session_id, owner, address, token)


class LeaseLost(Unavailable):
    """A checkpoint written under a lease that another learner has taken since."""

    def __init__(self, lease: Lease) -> None:
        super().__init__(
            f"robot {lease.robot_id} is driven by another learner now: the checkpoint of "
            f"session {lease.session_id} under lease {lease.token} was refused"
        )


class Store(Protocol):
    def put(
        self, kind: str, key: str, data: bytes, active: bool = False, fence: Lease | None = None
    ) -> None:
        """Write a record; ``active`` records are those ``active()`` lists. With ``fence``,
        only while it is its robot's latest lease, else LeaseLost."""

    def get(self, kind: str, key: str) -> bytes | None: ...

    def active(self, kind: str) -> list[bytes]:
        """Every active record of ``kind``."""

    def active_keys(self, kind: str) -> list[str]:
        """The ids of the active records of ``kind``, in order."""

    def acquire(
        self, robot_id: str, session_id: str, owner: str, address: str, seconds: float
    ) -> Lease | None:
        """The robot's lease for ``seconds``, with a new token, if nobody holds it now."""

    def renew(self, leases: Sequence[Lease], seconds: float) -> list[bool]:
        """Hold each of ``leases`` ``seconds`` more (a learner's every tick, in one round trip
        per ``RENEW_BATCH``); False for one once another lease of its robot was taken (one
        that ran out with nobody taking the robot since is held again)."""

    def release(self, lease: Lease) -> None:
        """Give the robot up at once, if ``lease`` is still its latest; its token is spent
        then (no renewal or fenced write takes it up again)."""

    def holders(self, robot_ids: Sequence[str]) -> dict[str, Lease]:
        """The leases held now of those robots (a robot nobody holds is left out)."""

    def ping(self) -> None:
        """Raise when the store cannot be reached (the service's health check)."""

    def close(self) -> None: ...


def holder(store: Store, robot_id: str) -> Lease | None:
    """The robot's lease now; None when nobody holds it."""
    return store.holders([robot_id]).get(robot_id)


#: Leases renewed in one round trip (one script run: Redis serves nothing else meanwhile), and
#: holders read in one MGET.
RENEW_BATCH, HOLDERS_BATCH = 200, 1_000
BUSY_TIMEOUT_MS = 5_000  # how long a write waits for another learner's on the same file
_sqlite_reachable = reachable("the session store (SQLite)")
_redis_reachable = reachable("the session store's Redis")


class SqliteStore:
    """One file, shared by the learners of one machine (WAL; a lock around each process's one
    connection for its threads). A write that checks a lease first is one IMMEDIATE
    transaction, so that no other process takes the robot between the check and the write."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self._db.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_MS}")  # other learners' writes
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")  # durable across process crashes
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS records (kind TEXT NOT NULL, key TEXT NOT NULL,"
            " active INTEGER NOT NULL, data BLOB NOT NULL, PRIMARY KEY (kind, key))"
        )
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS leases (robot_id TEXT PRIMARY KEY, token INTEGER NOT"
            " NULL, holder TEXT NOT NULL, expires REAL NOT NULL)"
        )
        self._lock = threading.Lock()

    @_sqlite_reachable
    def put(
        self, kind: str, key: str, data: bytes, active: bool = False, fence: Lease | None = None
    ) -> None:
        with self._lock, self._transaction():
            if fence is not None and self._token(fence.robot_id) != fence.token:
                raise LeaseLost(fence)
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
    def active_keys(self, kind: str) -> list[str]:
        with self._lock:
            rows = self._db.execute(
                "SELECT key FROM records WHERE kind = ? AND active = 1 ORDER BY key", (kind,)
            ).fetchall()
        return [str(r[0]) for r in rows]

    @_sqlite_reachable
    def acquire(
        self, robot_id: str, session_id: str, owner: str, address: str, seconds: float
    ) -> Lease | None:
        with self._lock, self._transaction():
            if self._held(robot_id) is not None:
                return None
            lease = Lease(robot_id, session_id, owner, address, self._token(robot_id) + 1)
            self._db.execute(
                "INSERT INTO leases VALUES (?, ?, ?, ?) ON CONFLICT (robot_id) DO UPDATE SET"
                " token = excluded.token, holder = excluded.holder, expires = excluded.expires",
                (robot_id, lease.token, lease.text(), time.time() + seconds),
            )
            return lease

    @_sqlite_reachable
    def renew(self, leases: Sequence[Lease], seconds: float) -> list[bool]:
        if not leases:  # an idle learner takes no write lock of the shared file
            return []
        with self._lock, self._transaction():
            expires = time.time() + seconds
            return [
                self._db.execute(
                    "UPDATE leases SET expires = ? WHERE robot_id = ? AND token = ?",
                    (expires, lease.robot_id, lease.token),
                ).rowcount
                == 1
                for lease in leases
            ]

    @_sqlite_reachable
    def release(self, lease: Lease) -> None:
        with self._lock:
            self._db.execute(
                "UPDATE leases SET expires = 0, token = token + 1 WHERE robot_id = ? AND token = ?",
                (lease.robot_id, lease.token),
            )

    @_sqlite_reachable
    def holders(self, robot_ids: Sequence[str]) -> dict[str, Lease]:
        with self._lock:
            held = {robot_id: self._held(robot_id) for robot_id in robot_ids}
        return {robot_id: lease for robot_id, lease in held.items() if lease is not None}

    def _held(self, robot_id: str) -> Lease | None:
        row = self._db.execute(
            "SELECT token, holder FROM leases WHERE robot_id = ? AND expires > ?",
            (robot_id, time.time()),
        ).fetchone()
        return None if row is None else Lease.parse(robot_id, int(row[0]), row[1])

    def _token(self, robot_id: str) -> int:
        row = self._db.execute(
            "SELECT token FROM leases WHERE robot_id = ?", (robot_id,)
        ).fetchone()
        return 0 if row is None else int(row[0])

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[None]:
        """One IMMEDIATE transaction: the write lock taken before anything is read."""
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield
            self._db.execute("COMMIT")
        except BaseException:
            if self._db.in_transaction:  # a failed COMMIT too leaves it open
                self._db.execute("ROLLBACK")
            raise

    @_sqlite_reachable
    def ping(self) -> None:
        with self._lock:
            self._db.execute("SELECT 1 FROM records LIMIT 1").fetchall()

    def close(self) -> None:
        with self._lock:
            self._db.close()


# The lease scripts (KEYS: the robot's lease, its fence: the token of its latest lease).
_ACQUIRE = """
if redis.call('EXISTS', KEYS[1]) == 1 then return false end
local token = redis.call('INCR', KEYS[2])
redis.call('SET', KEYS[1], token .. ' ' .. ARGV[1], 'PX', ARGV[2])
return token
"""
# KEYS: each robot's lease and fence in turn; ARGV: the milliseconds, then each lease's token
# and text in turn. Returns 1 or 0 per lease.
_RENEW = """
local renewed = {}
for i = 1, #KEYS / 2 do
  local token = ARGV[2 * i]
  if tonumber(redis.call('GET', KEYS[2 * i]) or '0') == tonumber(token) then
    redis.call('SET', KEYS[2 * i - 1], token .. ' ' .. ARGV[2 * i + 1], 'PX', ARGV[1])
    renewed[i] = 1
  else
    renewed[i] = 0
  end
end
return renewed
"""
_RELEASE = """
if tonumber(redis.call('GET', KEYS[2]) or '0') == tonumber(ARGV[1]) then
  redis.call('DEL', KEYS[1])
  redis.call('INCR', KEYS[2])
end
return 1
"""
# KEYS: the record, the active set, the robot's fence; ARGV: token, data, active, id.
_FENCED_PUT = """
if tonumber(redis.call('GET', KEYS[3]) or '0') ~= tonumber(ARGV[1]) then return 0 end
redis.call('SET', KEYS[1], ARGV[2])
if ARGV[3] == '1' then redis.call('SADD', KEYS[2], ARGV[4])
else redis.call('SREM', KEYS[2], ARGV[4]) end
return 1
"""


#: What the learner keeps in Redis: the kinds of records, and the sets and lease keys.
_KINDS = ("session", "pending", "latest", "robot", "outbox", "active", "lease", "fence")
#: ``{prefix}:schema`` once the keys are under the hash tag (``RedisStore._migrate``).
_SCHEMA = b"2"


class RedisStore:
    """A string per record and a set of the active ones per kind, written together (MULTI,
    or one script when fenced), on one Redis or a cluster (the module's docstring)."""

    def __init__(self, target: RedisTarget, prefix: str = "ling:learner") -> None:
        self._redis = redis_client(target)
        self._prefix = prefix
        self._redis.ping()  # fail at start, not at the first checkpoint
        self._acquire = self._redis.register_script(_ACQUIRE)
        self._renew = self._redis.register_script(_RENEW)
        self._release = self._redis.register_script(_RELEASE)
        self._fenced_put = self._redis.register_script(_FENCED_PUT)
        if not target.cluster:  # a cluster never had the old keys: they span slots
            self._migrate()

    def _key(self, kind: str, key: str) -> str:
        return tagged(self._prefix, kind, key)

    def _active(self, kind: str) -> str:
        return tagged(self._prefix, "active", kind)

    def _lease_keys(self, robot_id: str) -> list[str]:
        return [tagged(self._prefix, "lease", robot_id), tagged(self._prefix, "fence", robot_id)]

    def _migrate(self) -> None:
        """The keys of the layout before the hash tag moved under it, once (``{prefix}:schema``
        says so afterwards), each at most once: RENAMENX never overwrites a key some learner
        wrote under the tag. Only the learner's own kinds move, not another prefix's keys that
        begin with this one. The learner's Redis user needs both patterns while it moves them
        (docs/deploy.md, Upgrading); a refusal stops the start, saying so."""
        schema = tagged(self._prefix, "schema")
        if self._redis.get(schema) == _SCHEMA:
            return
        moved = 0
        for kind in _KINDS:
            old = f"{self._prefix}:{kind}:"
            for name in self._redis.scan_iter(match=glob_escaped(old) + "*", count=1_000):
                rest = bytes(name).decode()[len(old) :].replace("{", "").replace("}", "")
                try:
                    renamed = self._redis.renamenx(name, tagged(self._prefix, kind, rest))
                except redis.ResponseError as exc:
                    if "no such key" in str(exc).lower():
                        continue  # another learner moved it first
                    raise
                moved += bool(renamed)
                if not renamed:
                    log.warning("%s was not moved: a key under the hash tag has its name", name)
        self._redis.set(schema, _SCHEMA)
        if moved:
            log.info(
                "moved %d keys of %s: under the hash tag {%s}", moved, self._prefix, self._prefix
            )

    @_redis_reachable
    def put(
        self, kind: str, key: str, data: bytes, active: bool = False, fence: Lease | None = None
    ) -> None:
        if fence is not None:
            keys = [self._key(kind, key), self._active(kind), self._lease_keys(fence.robot_id)[1]]
            if not self._fenced_put(keys, [fence.token, data, int(active), key]):
                raise LeaseLost(fence)
            return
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
    def active_keys(self, kind: str) -> list[str]:
        return sorted(k.decode() for k in self._redis.smembers(self._active(kind)))  # type: ignore[union-attr]

    @_redis_reachable
    def active(self, kind: str) -> list[bytes]:
        keys = self.active_keys(kind)
        values = self._redis.mget([self._key(kind, k) for k in keys]) if keys else []
        return [bytes(v) for v in values if v is not None]  # type: ignore[union-attr]

    @_redis_reachable
    def acquire(
        self, robot_id: str, session_id: str, owner: str, address: str, seconds: float
    ) -> Lease | None:
        lease = Lease(robot_id, session_id, owner, address, 0)
        token = self._acquire(self._lease_keys(robot_id), [lease.text(), _ms(seconds)])
        return None if token is None else replace(lease, token=int(token))

    @_redis_reachable
    def renew(self, leases: Sequence[Lease], seconds: float) -> list[bool]:
        renewed: list[bool] = []
        for start in range(0, len(leases), RENEW_BATCH):
            batch = leases[start : start + RENEW_BATCH]
            keys = [key for lease in batch for key in self._lease_keys(lease.robot_id)]
            args = [
                _ms(seconds),
                *(part for lease in batch for part in (lease.token, lease.text())),
            ]
            renewed += [bool(flag) for flag in self._renew(keys, args)]
        return renewed

    @_redis_reachable
    def release(self, lease: Lease) -> None:
        self._release(self._lease_keys(lease.robot_id), [lease.token])

    @_redis_reachable
    def holders(self, robot_ids: Sequence[str]) -> dict[str, Lease]:
        held = {}
        for start in range(0, len(robot_ids), HOLDERS_BATCH):
            batch = robot_ids[start : start + HOLDERS_BATCH]
            raws = self._redis.mget([self._lease_keys(robot_id)[0] for robot_id in batch])
            for robot_id, raw in zip(batch, raws, strict=True):  # type: ignore[arg-type]
                if raw is not None:
                    token, _, text = bytes(raw).decode().partition(" ")
                    held[robot_id] = Lease.parse(robot_id, int(token), text)
        return held

    @_redis_reachable
    def ping(self) -> None:
        self._redis.ping()

    def close(self) -> None:
        self._redis.close()


def _ms(seconds: float) -> int:
    return max(1, round(seconds * 1000))


def open_store(target: RedisTarget | None, prefix: str, database: Path) -> Store:
    return RedisStore(target, prefix) if target else SqliteStore(database)
