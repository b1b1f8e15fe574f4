"""The knowledge stores, one suite over the backends: SQLite in tmp_path, the real Redis and a
real Redis Cluster of three masters.

Redis must be running on 127.0.0.1:6379 (CI starts it); nothing is skipped when it is not; the
cluster is started from redis-server (``ling_tools.redis_cluster``). Every test uses keys
under a prefix of its own and deletes them afterwards.
"""

from __future__ import annotations

import sqlite3
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import pytest
import redis

from knowledge import redis_store
from knowledge.entries import (
    ChangeKind,
    Draft,
    Entry,
    Scope,
    draft,
    entry_id,
    legacy_id,
    query,
    revision_order,
)
from knowledge.redis_store import RedisStore
from knowledge.replica import Replica
from knowledge.sqlite_store import _UPSERT, SqliteStore
from knowledge.store import QuotaExceeded, Store, taught
from ling.errors import FailedPrecondition, NotFound, PermissionDenied
from ling.limits import MAX_TRAINER_ENTRIES
from ling.settings import RedisTarget
from ling.storage import delete_tagged
from ling.waiting import wait_until

REDIS_URL = "redis://127.0.0.1:6379/0"
OpenStore = Callable[..., Store]  # quota=MAX_TRAINER_ENTRIES


@contextmanager
def redis_prefix(target: RedisTarget | None = None) -> Iterator[str]:
    """A fresh key prefix; its keys (on ``target``, the single Redis by default) are deleted
    afterwards."""
    prefix = f"test:knowledge:{uuid.uuid4().hex}"
    try:
        yield prefix
    finally:
        delete_tagged(target or RedisTarget(REDIS_URL), prefix)


@pytest.fixture(params=["sqlite", "redis", "cluster"])
def open_store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[OpenStore]:
    """Opens stores on one fresh backend; two of them are two replicas' views of it."""
    opened: list[Store] = []
    target = RedisTarget(REDIS_URL)
    if request.param == "cluster":
        target = request.getfixturevalue("redis_cluster")
    with redis_prefix(target) as prefix:

        def open_one(quota: int = MAX_TRAINER_ENTRIES) -> Store:
            store: Store = (
                SqliteStore(tmp_path / "knowledge.db", quota)
                if request.param == "sqlite"
                else RedisStore(target, prefix, quota)
            )
            opened.append(store)
            return store

        yield open_one
        for store in opened:
            store.close()


def teaching(
    command: str = "go to the kitchen",
    formula: str = "F table",
    trainer: str = "alice",
    fleet: str = "home",
    scope: Scope = Scope.PRIVATE,
) -> Draft:
    return draft(command, formula, "living_room", trainer, "kuri-1", fleet, scope)


def test_a_put_again_counts_and_keeps_the_id_and_creation(open_store: OpenStore) -> None:
    store = open_store()
    first, created = store.put(teaching("Go to the kitchen!", "F(table)"))
    assert created and first.kind is ChangeKind.PUT
    assert (first.entry.taught_count, first.entry.used_count, first.entry.formula) == (
        1,
        0,
        "F table",
    )
    again, created = store.put(teaching())
    assert not created
    assert again.entry.id == first.entry.id and again.entry.taught_count == 2
    assert again.entry.created == first.entry.created <= again.entry.updated
    assert again.entry.command == "Go to the kitchen!"  # as first said
    other, created = store.put(teaching(trainer="bob"))
    assert created and other.entry.id != first.entry.id
    assert store.get(first.entry.id) == again.entry


def test_concurrent_puts_of_one_entry_are_all_counted(open_store: OpenStore) -> None:
    stores = [open_store(), open_store()]

    def put_many(store: Store) -> None:
        for _ in range(15):
            store.put(teaching())

    threads = [threading.Thread(target=put_many, args=(s,)) for s in stores for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    entry = stores[0].get(entry_id(teaching()))
    assert entry is not None and entry.taught_count == 60


def test_a_trainer_holds_at_most_the_quota_of_entries(open_store: OpenStore) -> None:
    store = open_store(quota=3)
    ids = [store.put(teaching(f"go to place {n}"))[0].entry.id for n in range(3)]
    with pytest.raises(QuotaExceeded, match=r"holds 3 entries.*LING_KNOWLEDGE_TRAINER_ENTRIES"):
        store.put(teaching("go to place 3"))
    again, created = store.put(teaching("go to place 0"))  # counted again: no new entry
    assert not created and again.entry.taught_count == 2
    assert store.put(teaching("go to place 3", trainer="bob"))[1]  # bob's own quota
    assert store.put(teaching("go to place 3", fleet="work"))[1]  # alice of another fleet
    store.delete(ids[0], "alice")
    assert store.put(teaching("go to place 3"))[1]  # room again
    assert store.get(entry_id(teaching("go to place 4"))) is None


def test_concurrent_puts_never_pass_the_quota(open_store: OpenStore) -> None:
    """Two replicas' writers racing with new entries of one trainer: the count is taken in the
    write's transaction, so exactly the quota is stored and every other put refused."""
    stores = [open_store(quota=12), open_store(quota=12)]
    outcomes: list[bool] = []
    lock = threading.Lock()

    def put_many(store: Store, writer: int) -> None:
        for n in range(6):
            try:
                store.put(teaching(f"go to place {writer}-{n}"))
                stored = True
            except QuotaExceeded:
                stored = False
            with lock:
                outcomes.append(stored)

    threads = [threading.Thread(target=put_many, args=(stores[w % 2], w)) for w in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert outcomes.count(True) == 12 and len(outcomes) == 24
    listed, _ = stores[0].list_entries("alice", "home", 100, "")
    assert len(listed) == 12


def test_sharing_takes_the_trainers_consent(open_store: OpenStore) -> None:
    store = open_store()
    entry = store.put(teaching())[0].entry
    with pytest.raises(PermissionDenied):
        store.set_scope(entry.id, "bob", Scope.FLEET)
    with pytest.raises(NotFound):
        store.set_scope("nope", "alice", Scope.FLEET)
    shared, change = store.set_scope(entry.id, "alice", Scope.FLEET)
    assert shared.scope is Scope.FLEET and change is not None
    assert change.kind is ChangeKind.SCOPE and change.entry == shared
    unchanged, change = store.set_scope(entry.id, "alice", Scope.FLEET)
    assert unchanged == shared and change is None  # nothing written, nothing in the feed
    assert store.put(teaching())[0].entry.scope is Scope.FLEET  # a private put never revokes
    revoked, _ = store.set_scope(entry.id, "alice", Scope.PRIVATE)
    assert revoked.scope is Scope.PRIVATE
    assert store.put(teaching(scope=Scope.FLEET))[0].entry.scope is Scope.FLEET  # consent
    lonely = store.put(teaching("rest", "F charger", fleet=""))[0].entry
    with pytest.raises(FailedPrecondition):
        store.set_scope(lonely.id, "alice", Scope.FLEET)


def test_delete_only_by_the_trainer(open_store: OpenStore) -> None:
    store = open_store()
    entry = store.put(teaching())[0].entry
    with pytest.raises(PermissionDenied):
        store.delete(entry.id, "bob")
    change = store.delete(entry.id, "alice")
    assert change.kind is ChangeKind.DELETE and change.entry == entry  # as it was
    assert store.get(entry.id) is None
    with pytest.raises(NotFound):
        store.delete(entry.id, "alice")
    assert store.list_entries("alice", "home", 0, "") == ([], "")
    assert store.put(teaching())[1]  # taught again: a new entry


def test_confirmations_are_stored_once_per_trainer_and_are_changes(open_store: OpenStore) -> None:
    store = open_store()
    entry = store.put(teaching(scope=Scope.FLEET))[0].entry
    head = store.head()
    with pytest.raises(FailedPrecondition):
        store.confirm(entry.id, "alice", "home")  # her own
    with pytest.raises(PermissionDenied):
        store.confirm(entry.id, "bob", "lab")
    with pytest.raises(NotFound):
        store.confirm("nope", "bob", "home")
    confirmed, change = store.confirm(entry.id, "bob", "home")
    assert change is not None and change.kind is ChangeKind.CONFIRM and change.entry == confirmed
    assert [c.trainer for c in confirmed.confirmations] == ["bob"]
    again, change = store.confirm(entry.id, "bob", "home")
    assert again == confirmed and change is None  # twice counts once, and is no change
    assert store.put(teaching())[0].entry.confirmations == confirmed.confirmations  # kept
    assert [c.kind for c in store.changes(head, timeout=1.0)] == [
        ChangeKind.CONFIRM,
        ChangeKind.PUT,
    ]
    assert store.get(entry.id).confirmations == confirmed.confirmations  # type: ignore[union-attr]
    assert store.list_entries("carol", "home", 0, "")[0][0].confirmations == confirmed.confirmations
    private = store.put(teaching("rest", "F charger"))[0].entry
    with pytest.raises(FailedPrecondition):
        store.confirm(private.id, "bob", "home")


def test_concurrent_confirmations_are_all_kept(open_store: OpenStore) -> None:
    """Two replicas, four threads, twenty trainers racing to confirm one entry (the Redis
    store's optimistic transactions retry; SQLite's write lock serializes)."""
    stores = [open_store(), open_store()]
    entry = stores[0].put(teaching(scope=Scope.FLEET))[0].entry
    trainers = [f"t{i:02d}" for i in range(20)]

    def confirm_some(store: Store, names: list[str]) -> None:
        for name in names:
            store.confirm(entry.id, name, "home")
            stores[0].put(teaching())  # and the entry is taught meanwhile

    threads = [
        threading.Thread(target=confirm_some, args=(stores[i % 2], trainers[i::4]))
        for i in range(4)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    stored = stores[1].get(entry.id)
    assert stored is not None and stored.taught_count == 21
    assert sorted(c.trainer for c in stored.confirmations) == trainers


def test_a_file_made_before_confirmations_opens_with_none(tmp_path: Path) -> None:
    path = tmp_path / "old.db"
    with sqlite3.connect(path) as old:  # the schema before confirmations
        old.executescript(
            "CREATE TABLE entries (id TEXT PRIMARY KEY, command TEXT NOT NULL, formula TEXT NOT "
            "NULL, environment TEXT NOT NULL, trainer TEXT NOT NULL, robot TEXT NOT NULL, fleet "
            "TEXT NOT NULL, scope TEXT NOT NULL, taught_count INTEGER NOT NULL, used_count "
            "INTEGER NOT NULL, created INTEGER NOT NULL, updated INTEGER NOT NULL) WITHOUT ROWID;"
        )
        old.execute(
            "INSERT INTO entries VALUES ('abc', 'rest', 'F charger', 'living_room', 'alice', "
            "'kuri-1', 'home', 'fleet', 1, 0, 5, 5)"
        )
    old.close()
    store = SqliteStore(path)
    try:
        assert store.get("abc").confirmations == ()  # type: ignore[union-attr]
        confirmed, _ = store.confirm("abc", "bob", "home")
        assert store.get("abc") == confirmed and len(confirmed.confirmations) == 1
    finally:
        store.close()


def test_used_counts_are_counted_but_are_no_change(open_store: OpenStore) -> None:
    store = open_store()
    entry = store.put(teaching())[0].entry
    head = store.head()
    assert store.mark_used([entry.id, entry.id[::-1]]) == {entry.id: 1}
    assert store.mark_used([entry.id]) == {entry.id: 2}
    assert store.head() == head
    assert store.get(entry.id).used_count == 2  # type: ignore[union-attr]
    assert store.get(entry.id[::-1]) is None  # counting a missing entry does not create it


def test_list_pages_through_own_and_fleet_entries_only(open_store: OpenStore) -> None:
    store = open_store()
    visible = set()
    for i in range(5):
        visible.add(store.put(teaching(f"task {i}"))[0].entry.id)
        visible.add(store.put(teaching(f"task {i}", trainer="bob", scope=Scope.FLEET))[0].entry.id)
        store.put(teaching(f"task {i}", trainer="carol"))  # private to carol
        store.put(teaching(f"task {i}", trainer="dave", fleet="lab", scope=Scope.FLEET))
    pages, token = [], ""
    while True:
        page, token = store.list_entries("alice", "home", 3, token)
        pages.append(page)
        if not token:
            break
    assert [len(p) for p in pages] == [3, 3, 3, 1]
    ids = [e.id for page in pages for e in page]
    assert ids == sorted(visible)
    assert store.list_entries("alice", "", 100, "")[0] == []  # alice of no fleet: another
    assert len(store.list_entries("erin", "home", 0, "")[0]) == 5  # bob's shared ones


def test_the_same_name_in_another_fleet_is_another_trainer(open_store: OpenStore) -> None:
    store = open_store()
    home, created = store.put(teaching())
    assert created
    lab, created = store.put(teaching(fleet="lab", scope=Scope.FLEET))
    assert created and lab.entry.id != home.entry.id  # her own entry, shared in lab
    assert store.get(home.entry.id) == home.entry  # alice of home's: still private, taught once
    assert (lab.entry.fleet, lab.entry.scope, lab.entry.taught_count) == ("lab", Scope.FLEET, 1)
    assert [e.id for e in store.list_entries("alice", "lab", 0, "")[0]] == [lab.entry.id]
    assert [e.id for e in store.list_entries("alice", "home", 0, "")[0]] == [home.entry.id]
    with pytest.raises(FailedPrecondition, match="private"):  # not "her own"
        store.confirm(home.entry.id, "alice", "lab")
    # a private entry of an insecure fleet (no fleet) is a third alice's
    bare, created = store.put(teaching(fleet=""))
    assert created and bare.entry.id not in (home.entry.id, lab.entry.id)
    again, created = store.put(teaching(fleet=""))
    assert not created and (again.entry.id, again.entry.taught_count) == (bare.entry.id, 2)
    assert [e.id for e in store.list_entries("alice", "", 0, "")[0]] == [bare.entry.id]
    if isinstance(store, RedisStore):  # by owner, not by name
        keys = set(store._redis.scan_iter(match=f"{{{store._prefix}}}:*"))
        owners = {k.split(":owner:", 1)[1] for k in keys if ":owner:" in k}
        assert owners == {'["home","alice"]', '["lab","alice"]', '["","alice"]'}


def legacy(command: str, fleet: str, scope: Scope = Scope.PRIVATE) -> Entry:
    """An entry as a store wrote it before the fleet was part of the id."""
    teaching_ = teaching(command, fleet=fleet, scope=scope)
    return replace(taught(None, teaching_, 5), id=legacy_id(teaching_))


@pytest.mark.parametrize("backend", ["sqlite", "redis"])
def test_a_store_written_before_owners_keeps_its_ids_and_counts_on_them(
    backend: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """alice of home and alice of lab taught before; the old Redis layout indexed them both
    under trainer:alice. Their entries keep their ids, and a re-teaching counts on its own.
    (Redis migrates two ids a batch here, so that it takes several.)"""
    monkeypatch.setattr(redis_store, "_BATCH", 2)
    old = [legacy("go to the kitchen", "home"), legacy("rest", "lab"), legacy("wave", "")]
    with redis_prefix() as prefix:
        store: Store
        if backend == "sqlite":
            store = SqliteStore(tmp_path / "knowledge.db")
            with sqlite3.connect(tmp_path / "knowledge.db") as db:
                db.executemany(_UPSERT, [e.fields() for e in old])
            db.close()
        else:
            with redis.Redis.from_url(REDIS_URL, decode_responses=True) as client:
                for entry in old:
                    client.hset(f"{{{prefix}}}:entry:{entry.id}", mapping=entry.fields())
                    client.zadd(f"{{{prefix}}}:ids", {entry.id: 0})
                    client.zadd(f"{{{prefix}}}:trainer:alice", {entry.id: 0})
                store = RedisStore(RedisTarget(REDIS_URL), prefix)
                assert client.get(f"{{{prefix}}}:schema") == "2"
                assert not client.exists(f"{{{prefix}}}:trainer:alice")
        try:
            assert [store.get(e.id) for e in old] == old
            assert [e.id for e in store.list_entries("alice", "home", 0, "")[0]] == [old[0].id]
            assert [e.id for e in store.list_entries("alice", "lab", 0, "")[0]] == [old[1].id]
            assert [e.id for e in store.list_entries("alice", "", 0, "")[0]] == [old[2].id]
            for entry in old:  # the same pair, trainer and fleet: counted, not duplicated
                again, created = store.put(teaching(entry.command, fleet=entry.fleet))
                assert not created and (again.entry.id, again.entry.taught_count) == (entry.id, 2)
            # alice of lab teaching alice of home's pair: her own entry, home's unchanged
            hers, created = store.put(teaching("go to the kitchen", fleet="lab", scope=Scope.FLEET))
            assert created and hers.entry.id == entry_id(teaching("go to the kitchen", fleet="lab"))
            kept = store.get(old[0].id)
            assert kept is not None and (kept.scope, kept.taught_count) == (Scope.PRIVATE, 2)
            # once deleted, a legacy entry is taught anew under the new id
            store.delete(old[2].id, "alice")
            anew, created = store.put(teaching("wave", fleet=""))
            assert created and anew.entry.id == entry_id(teaching("wave", fleet=""))
            assert [e.id for e in store.list_entries("alice", "", 0, "")[0]] == [anew.entry.id]
        finally:
            store.close()
        if backend == "redis":  # opening again finds it migrated and changes nothing
            RedisStore(RedisTarget(REDIS_URL), prefix).close()


def test_the_change_feed_is_in_order_with_increasing_revisions(open_store: OpenStore) -> None:
    store = open_store()
    start = store.head()
    entry = store.put(teaching())[0].entry
    store.put(teaching())
    store.set_scope(entry.id, "alice", Scope.FLEET)
    store.delete(entry.id, "alice")
    changes = store.changes(start, timeout=1.0)
    assert [c.kind for c in changes] == [
        ChangeKind.PUT,
        ChangeKind.PUT,
        ChangeKind.SCOPE,
        ChangeKind.DELETE,
    ]
    assert [c.entry.taught_count for c in changes] == [1, 2, 2, 2]
    orders = [revision_order(c.revision) for c in changes]
    assert orders == sorted(orders) and len(set(orders)) == 4
    assert revision_order(start) < orders[0] and store.head() == changes[-1].revision
    assert store.changes(changes[1].revision, timeout=1.0) == changes[2:]
    began = time.monotonic()
    assert store.changes(store.head(), timeout=0.2) == []
    assert 0.15 < time.monotonic() - began < 2.0  # it waited, and not forever


def test_a_second_replica_sees_the_first_ones_changes(open_store: OpenStore) -> None:
    first, second = Replica(open_store()), None
    try:
        early = first.put(teaching("patrol the window", "G F window", scope=Scope.FLEET))[0]
        second = Replica(open_store())  # loads what is there, then follows the feed
        watch = second.subscribe("home")
        entry = first.put(teaching())[0]
        first.share(entry.id, "alice")
        asked = query("go to the kitchen", "bob", "home", "", 5)

        def first_match() -> list[str]:
            return [m.entry.id for m in second.lookup(asked)][:1]

        sees = wait_until(lambda: first_match() == [entry.id], 5, interval=0.02)
        assert sees, f"the second replica sees only {first_match()}"
        assert second.index.get(early.id) is not None
        first.delete(entry.id, "alice")
        gone = wait_until(lambda: second.index.get(entry.id) is None, 5, interval=0.02)
        assert gone, "the second replica never saw the delete"
        second.end_watches()
        kinds = [change.kind for change in watch]
        assert kinds == [ChangeKind.PUT, ChangeKind.SCOPE, ChangeKind.DELETE]
    finally:
        first.close()
        if second is not None:
            second.close()


def test_a_replica_reads_its_writes_and_counts_uses(open_store: OpenStore) -> None:
    replica = Replica(open_store())
    try:
        mine = replica.subscribe("home")
        theirs = replica.subscribe("lab")
        entry, created = replica.put(teaching())
        assert created
        matches = replica.lookup(query("go to the kitchen", "alice", "home", "", 3))
        assert [(m.entry.id, m.entry.used_count) for m in matches] == [(entry.id, 1)]
        again = replica.lookup(query("go to the kitchen", "alice", "home", "", 3))
        assert again[0].entry.used_count == 2
        assert replica.store.get(entry.id).used_count == 2  # type: ignore[union-attr]
        replica.end_watches()
        assert [c.entry.id for c in mine] == [entry.id]  # ends once the watches end
        assert list(theirs) == []  # another fleet's
        assert list(replica.subscribe("home")) == []  # after the end, closed at once
    finally:
        replica.close()


def test_ping_answers_while_the_backend_can_be_reached(open_store: OpenStore) -> None:
    store = open_store()
    store.ping()  # the service's health check; a stopped Redis: test_service_health.py
    if isinstance(store, SqliteStore):
        store.close()
        with pytest.raises(sqlite3.ProgrammingError):
            store.ping()
