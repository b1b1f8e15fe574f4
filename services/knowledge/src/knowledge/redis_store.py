"""The production store: Redis hashes and sorted sets, a stream as the change feed.

Plain Redis (7.0 and later), no module. Keys, all under one hash tag ``{prefix}`` so that they
land in one Cluster slot:

| key | type | holds |
|---|---|---|
| ``{prefix}:entry:<id>`` | hash | the entry's fields (``Entry.fields``; confirmations as JSON) |
| ``{prefix}:ids`` | sorted set, score 0 | every id, for loading in pages (by lex order) |
| ``{prefix}:owner:["<fleet>","<trainer>"]`` | sorted set, score 0 | a trainer's ids in a fleet |
| ``{prefix}:fleet:<fleet>`` | sorted set, score 0 | the ids shared with a fleet |
| ``{prefix}:changes`` | stream | the change feed: ``kind`` and the entry's fields |
| ``{prefix}:schema`` | string | ``2`` once the entries are indexed by owner (``_migrate``) |

The owner is a JSON list because names may hold any character, ':' too: no (fleet, trainer)
can pass for another.

A write is an optimistic transaction: WATCH the entry, read it, decide, then MULTI: write, index,
XADD (trimmed to about ``FEED_LENGTH``); EXEC, and again from the read if the entry changed in
between, after a random pause that doubles with each conflict (so that writers racing for one
entry spread out instead of colliding again in step). A new entry WATCHes its owner's sorted set
too, whose size is the count its quota is held to. The revision is the stream id.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Iterator, Sequence
from typing import Any, ParamSpec, TypeVar, cast

import redis
from redis.typing import EncodableT, FieldT

from knowledge.entries import Change, ChangeKind, Entry, Scope
from knowledge.store import FEED_LENGTH, Decision, Store, admitted
from ling.errors import Aborted
from ling.limits import MAX_TRAINER_ENTRIES
from ling.settings import RedisTarget
from ling.storage import reachable, redis_client, tagged

_BATCH = 1_000
_RETRIES = 30
#: The first pause after a conflict, and the longest (seconds).
_BACKOFF = (0.001, 0.05)
# HINCRBY would create a hash for an entry deleted in the meantime; -1 marks one that is gone.
_MARK_USED = """
local counts = {}
for i, key in ipairs(KEYS) do
  if redis.call('EXISTS', key) == 1 then
    counts[i] = redis.call('HINCRBY', key, 'used_count', 1)
  else
    counts[i] = -1
  end
end
return counts
"""


# The trainer and fleet of each entry (nil for one that is gone), in one round trip.
_OWNERS = """
local owners = {}
for i, key in ipairs(KEYS) do
  owners[i] = redis.call('HMGET', key, 'trainer', 'fleet')
end
return owners
"""


P = ParamSpec("P")
R = TypeVar("R")


_reachable = reachable("the knowledge store's Redis")


def _pause(attempt: int) -> None:
    """A random pause after the ``attempt``-th conflict, doubling with each."""
    time.sleep(random.uniform(0, min(_BACKOFF[1], _BACKOFF[0] * 2**attempt)))


#: ``{prefix}:schema`` once every entry is in its owner's sorted set.
_SCHEMA = "2"


class RedisStore(Store):
    def __init__(self, target: RedisTarget, prefix: str, quota: int = MAX_TRAINER_ENTRIES) -> None:
        super().__init__(quota)
        self._redis = redis_client(target, decode_responses=True)
        self._prefix = prefix
        self._stream = self._key("changes")
        self._mark_used = self._redis.register_script(_MARK_USED)
        self._migrate()

    def _key(self, *parts: str) -> str:
        return tagged(self._prefix, *parts)

    def _owner(self, trainer: str, fleet: str) -> str:
        return self._key("owner", json.dumps([fleet, trainer], separators=(",", ":")))

    def _migrate(self) -> None:
        """Index every entry by its owner once, and drop the sorted sets by trainer name alone
        that a store written before owners existed has (they mixed the fleets' trainers).

        Each batch reads the owners of its entries under WATCH and indexes them in one
        transaction, so an entry deleted meanwhile is not indexed again. Idempotent: a
        migration cut short runs again at the next opening.
        """
        schema = self._key("schema")
        if self._redis.get(schema) == _SCHEMA:
            return
        names: set[str] = set()
        low = "-"
        while ids := self._range(self._key("ids"), low, _BATCH):
            names.update(self._index_owners(ids))
            low = f"({ids[-1]}"
        with self._redis.pipeline(transaction=True) as pipe:
            for name in names:
                pipe.delete(self._key("trainer", name))
            pipe.set(schema, _SCHEMA)
            pipe.execute()

    def _index_owners(self, ids: Sequence[str]) -> set[str]:
        """Add each of ``ids`` still there to its owner's sorted set; the trainers' names."""
        keys = [self._key("entry", entry_id) for entry_id in ids]
        for attempt in range(_RETRIES):
            with self._redis.pipeline(transaction=True) as pipe:
                try:
                    pipe.watch(*keys)  # type: ignore[no-untyped-call]  # untyped in redis-py
                    owners = cast(list[list[str | None]], pipe.eval(_OWNERS, len(keys), *keys))
                    pipe.multi()
                    names = set()
                    for entry_id, (trainer, fleet) in zip(ids, owners, strict=True):
                        if trainer is not None:
                            pipe.zadd(self._owner(trainer, fleet or ""), {entry_id: 0})
                            names.add(trainer)
                    pipe.execute()
                    return names
                except redis.WatchError:
                    _pause(attempt)
        raise Aborted(f"entries changed {_RETRIES} times while being indexed by owner")

    @_reachable
    def _write(self, entry_id: str, decide: Decision) -> tuple[Entry | None, Change | None]:
        key = self._key("entry", entry_id)
        for attempt in range(_RETRIES):
            with self._redis.pipeline(transaction=True) as pipe:
                try:
                    pipe.watch(key)  # type: ignore[no-untyped-call]  # redis-py leaves it untyped
                    fields = cast(dict[str, str], pipe.hgetall(key))
                    before = Entry.from_fields(fields) if fields else None
                    decision = decide(before)
                    if decision is None:
                        return before, None
                    kind, entry = decision
                    if before is None:
                        owner = self._owner(entry.trainer, entry.fleet)
                        pipe.watch(owner)  # type: ignore[no-untyped-call]
                        admitted(entry, cast(int, pipe.zcard(owner)), self.quota)
                    pipe.multi()
                    self._index(pipe, kind, entry)
                    pipe.xadd(
                        self._stream,
                        cast("dict[FieldT, EncodableT]", {"kind": kind.value, **entry.fields()}),
                        maxlen=FEED_LENGTH,
                        approximate=True,
                    )
                    revision = pipe.execute()[-1]
                    return before, Change(kind, entry, str(revision))
                except redis.WatchError:
                    _pause(attempt)
        raise Aborted(f"entry {entry_id} changed {_RETRIES} times while being written")

    def _index(self, pipe: redis.client.Pipeline, kind: ChangeKind, entry: Entry) -> None:
        """Queue the writes of one change: the hash and the sorted sets that find it."""
        key = self._key("entry", entry.id)
        own = (self._key("ids"), self._owner(entry.trainer, entry.fleet))
        shared = self._key("fleet", entry.fleet)
        if kind is ChangeKind.DELETE:
            pipe.delete(key)
            for index in (*own, shared):
                pipe.zrem(index, entry.id)
            return
        pipe.hset(key, mapping=entry.fields())
        for index in own:
            pipe.zadd(index, {entry.id: 0})
        if entry.scope is Scope.FLEET:
            pipe.zadd(shared, {entry.id: 0})
        else:
            pipe.zrem(shared, entry.id)

    @_reachable
    def _visible(self, trainer: str, fleet: str, after: str, limit: int) -> list[Entry]:
        low = f"({after}" if after else "-"
        ids = set(self._range(self._owner(trainer, fleet), low, limit))
        if fleet:
            ids.update(self._range(self._key("fleet", fleet), low, limit))
        return self._load(sorted(ids)[:limit])

    @_reachable
    def get(self, entry_id: str) -> Entry | None:
        found = self._load([entry_id])
        return found[0] if found else None

    def entries(self) -> Iterator[Entry]:
        low = "-"
        while ids := self._range(self._key("ids"), low, _BATCH):
            yield from self._load(ids)
            low = f"({ids[-1]}"

    @_reachable
    def mark_used(self, entry_ids: Sequence[str]) -> dict[str, int]:
        if not entry_ids:
            return {}
        keys = [self._key("entry", entry_id) for entry_id in entry_ids]
        counts = cast(list[int], self._mark_used(keys=keys))
        return {i: int(n) for i, n in zip(entry_ids, counts, strict=True) if int(n) >= 0}

    @_reachable
    def head(self) -> str:
        last = cast(list[tuple[str, Any]], self._redis.xrevrange(self._stream, count=1))
        return last[0][0] if last else "0-0"

    @_reachable
    def changes(self, after: str, timeout: float) -> list[Change]:
        block = max(1, int(timeout * 1_000))  # 0 would block forever
        read = cast(
            list[tuple[str, list[tuple[str, dict[str, str]]]]],
            self._redis.xread({self._stream: after}, count=_BATCH, block=block),
        )
        return [
            Change(ChangeKind(fields.pop("kind")), Entry.from_fields(fields), revision)
            for _, messages in read
            for revision, fields in messages
        ]

    @_reachable
    def ping(self) -> None:
        self._redis.ping()

    def close(self) -> None:
        self._redis.close()

    def _range(self, key: str, low: str, limit: int) -> list[str]:
        return cast(list[str], self._redis.zrangebylex(key, low, "+", start=0, num=limit))

    def _load(self, ids: Sequence[str]) -> list[Entry]:
        """The entries of ``ids`` in order, skipping any deleted meanwhile."""
        with self._redis.pipeline(transaction=False) as pipe:
            for entry_id in ids:
                pipe.hgetall(self._key("entry", entry_id))
            found = cast(list[dict[str, str]], pipe.execute())
        return [Entry.from_fields(fields) for fields in found if fields]
