"""The learner's checkpoint store: one suite for SQLite and the real Redis."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import cast

import pytest
import redis

from learner.store import RENEW_BATCH, Lease, LeaseLost, RedisStore, SqliteStore, Store, holder
from ling.errors import Unavailable
from ling.settings import RedisTarget
from ling.storage import delete_tagged
from ling.waiting import wait_until
from ling_tools.launcher import free_port

from .test_redis_auth import LEARNER_PASSWORD, redis_server

REDIS = "redis://127.0.0.1:6379/0"


@pytest.fixture(params=["sqlite", "redis", "cluster"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    if request.param == "sqlite":
        opened: Store = SqliteStore(tmp_path / "sessions.db")
        yield opened
        opened.close()
        return
    target = (
        RedisTarget(REDIS) if request.param == "redis" else request.getfixturevalue("redis_cluster")
    )
    prefix = f"test:learner:{uuid.uuid4().hex[:8]}"
    opened = RedisStore(target, prefix)
    yield opened
    opened.close()
    delete_tagged(target, prefix)


def test_records_round_trip_and_only_active_ones_are_listed(store: Store) -> None:
    assert store.get("session", "a") is None
    store.put("session", "a", b"first", active=True)
    store.put("session", "b", b"\x00binary\xff", active=True)
    store.put("robot", "kuri-1", b"known")
    assert store.get("session", "b") == b"\x00binary\xff"
    assert store.active("session") == [b"first", b"\x00binary\xff"]
    store.put("session", "a", b"finished", active=False)  # the last checkpoint of a session
    assert store.get("session", "a") == b"finished"
    assert store.active("session") == [b"\x00binary\xff"]
    assert store.active("robot") == []
    assert store.get("robot", "kuri-1") == b"known"


def test_a_second_process_sees_what_the_first_wrote(tmp_path: Path) -> None:
    first = SqliteStore(tmp_path / "sessions.db")
    first.put("session", "a", b"state", active=True)
    first.close()  # as a killed learner leaves it
    again = SqliteStore(tmp_path / "sessions.db")
    assert again.active("session") == [b"state"]
    again.close()


def test_the_service_refuses_bad_settings_and_an_unreachable_store(tmp_path: Path) -> None:
    def run(**environ: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "learner"],
            env={"PATH": "/usr/bin:/bin", **environ},
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )

    bad = run(LING_LEARNER_STEP_SECONDS="soon")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert "bad configuration: LING_LEARNER_STEP_SECONDS='soon'" in bad.stderr
    assert "allowed: a number, 0 to 60" in bad.stderr
    down = run(LING_REDIS_URL="redis://127.0.0.1:1/0", LING_PKI_DIR=os.environ["LING_PKI_DIR"])
    assert down.returncode == 1 and "cannot open the session store" in down.stderr
    assert "Traceback" not in down.stderr
    helped = subprocess.run(
        [sys.executable, "-m", "learner", "--help"], capture_output=True, text=True, check=True
    )
    assert "LING_LEARNER_TOP_P" in helped.stdout


def test_ping_answers_while_the_store_can_be_reached(tmp_path: Path) -> None:
    sqlite = SqliteStore(tmp_path / "sessions.db")
    sqlite.ping()
    sqlite.close()
    with pytest.raises(sqlite3.ProgrammingError):
        sqlite.ping()
    port = free_port()
    with redis_server(tmp_path / "redis", ["--port", str(port)]):
        target = RedisTarget(f"redis://learner:{LEARNER_PASSWORD}@127.0.0.1:{port}/0")
        store = RedisStore(target)
        store.ping()
    with pytest.raises(Unavailable, match="session store's Redis cannot be reached"):
        store.ping()  # the learner's health check fails: NOT_SERVING
    store.close()


def test_a_robot_has_one_lease_at_a_time_and_a_stale_one_cannot_checkpoint(store: Store) -> None:
    first = store.acquire("kuri-1", "kuri-1-a", "learner-a", "127.0.0.1:1", seconds=0.3)
    assert first is not None and holder(store, "kuri-1") == first
    assert store.acquire("kuri-1", "kuri-1-a", "learner-b", "127.0.0.1:2", 30) is None
    store.put("session", "kuri-1-a", b"step 1", active=True, fence=first)
    assert store.renew([first], 0.3) == [True]
    assert wait_until(lambda: holder(store, "kuri-1") is None, 5)  # not renewed: it ran out
    second = store.acquire("kuri-1", "kuri-1-a", "learner-b", "127.0.0.1:2", 30)
    assert second is not None and second.token == first.token + 1
    with pytest.raises(LeaseLost, match="driven by another learner"):
        store.put("session", "kuri-1-a", b"step 2 of a stalled learner", True, fence=first)
    assert store.renew([first], 30) == [False]  # it learns that it lost the robot
    store.release(first)  # a stale release gives nothing up
    assert holder(store, "kuri-1") == second
    store.put("session", "kuri-1-a", b"step 2", active=True, fence=second)
    assert store.get("session", "kuri-1-a") == b"step 2"
    assert store.active_keys("session") == ["kuri-1-a"]
    store.put("session", "kuri-1-a", b"finished", active=False, fence=second)
    store.release(second)
    assert holder(store, "kuri-1") is None and store.active_keys("session") == []
    assert store.acquire("kuri-2", "kuri-2-b", "learner-a", "127.0.0.1:1", 30) is not None


def test_a_released_lease_is_spent(store: Store) -> None:
    """A renewal that raced the release (the keeper's tick as the session finished) must not
    hold the robot again, nor a late write land."""
    lease = store.acquire("kuri-1", "kuri-1-a", "learner-a", "127.0.0.1:1", 30)
    assert lease is not None
    store.release(lease)
    assert holder(store, "kuri-1") is None
    assert store.renew([lease], 30) == [False] and holder(store, "kuri-1") is None
    with pytest.raises(LeaseLost):
        store.put("session", "kuri-1-a", b"late", active=True, fence=lease)
    store.release(lease)  # twice is once
    again = store.acquire("kuri-1", "kuri-1-b", "learner-b", "127.0.0.1:2", 30)
    assert again is not None and again.token > lease.token


def test_a_lease_that_ran_out_untaken_is_held_again_by_renewing(store: Store) -> None:
    lease = store.acquire("kuri-1", "kuri-1-a", "learner-a", "127.0.0.1:1", seconds=0.2)
    assert lease is not None
    assert wait_until(lambda: holder(store, "kuri-1") is None, 5)
    assert store.renew([lease], 30) == [True]  # a pause of its learner, and nobody took the robot
    assert holder(store, "kuri-1") == lease


def test_a_learners_leases_are_renewed_together_each_told_apart(store: Store) -> None:
    """One tick's renewal of more leases than one round trip takes: each is held on, but the
    one another learner took since is reported lost, in its place."""
    robots = [f"kuri-{n}" for n in range(RENEW_BATCH + 3)]
    leases = [store.acquire(r, f"{r}-a", "learner-a", "127.0.0.1:1", 30) for r in robots]
    assert all(lease is not None for lease in leases)
    store.release(cast(Lease, leases[RENEW_BATCH + 1]))  # given up: taken by learner-b
    assert store.acquire(robots[RENEW_BATCH + 1], "s", "learner-b", "127.0.0.1:2", 30)
    renewed = store.renew(cast(list[Lease], leases), 30)
    assert renewed == [n != RENEW_BATCH + 1 for n in range(len(robots))]
    assert store.renew([], 30) == []
    held = store.holders(robots)
    assert sorted(held) == sorted(robots) and held[robots[-1]] == leases[-1]
    assert held[robots[RENEW_BATCH + 1]].owner == "learner-b"
    assert store.holders(["kuri-nobody"]) == {}


def test_two_learners_on_one_sqlite_file_never_both_take_a_robot(tmp_path: Path) -> None:
    """Processes race for one robot's lease on one file: exactly one wins each round."""
    script = (
        "import sys, time; from pathlib import Path; from learner.store import SqliteStore\n"
        "store = SqliteStore(Path(sys.argv[1]))\n"
        "print('ready', flush=True)\n"
        "while not Path(sys.argv[3]).exists(): time.sleep(0.001)\n"
        "won = [r for r in range(40) if store.acquire(f'kuri-{r}', 's', sys.argv[2], 'a', 60)]\n"
        "print(' '.join(map(str, won)))\n"
    )
    go = tmp_path / "go"  # every racer waits for it, ready, so that they race
    path = str(tmp_path / "sessions.db")
    SqliteStore(Path(path)).close()  # the tables exist before the race
    racers = [
        subprocess.Popen(
            [sys.executable, "-c", script, path, f"learner-{n}", str(go)],
            stdout=subprocess.PIPE,
            text=True,
        )
        for n in range(3)
    ]
    for racer in racers:
        assert racer.stdout is not None and racer.stdout.readline() == "ready\n"
    go.touch()
    won = [set(map(int, racer.communicate(timeout=60)[0].split())) for racer in racers]
    assert all(racer.returncode == 0 for racer in racers)
    assert sorted(r for w in won for r in w) == list(range(40))  # each robot exactly once


def test_keys_of_the_layout_before_the_hash_tag_are_moved_under_it() -> None:
    """A Redis a learner of the earlier release wrote: its session, active set and lease are
    where the new learner reads them, and nothing is left in the old layout."""
    prefix = f"test:learner:{uuid.uuid4().hex[:8]}"
    client = redis.Redis.from_url(REDIS)
    client.set(f"{prefix}:session:kuri-1-aa", b"state")
    client.sadd(f"{prefix}:active:session", "kuri-1-aa")
    client.set(f"{prefix}:fence:{{kuri-1}}", 3)
    client.set(f"{prefix}:lease:{{kuri-1}}", "3 kuri-1-aa learner-a 127.0.0.1:1", px=60_000)
    client.set(f"{prefix}:lab:session:kuri-9-zz", b"another prefix's")  # ling:learner:lab
    store = RedisStore(RedisTarget(REDIS), prefix)
    try:
        assert store.get("session", "kuri-1-aa") == b"state"
        assert store.active("session") == [b"state"]
        assert holder(store, "kuri-1") == Lease(
            "kuri-1", "kuri-1-aa", "learner-a", "127.0.0.1:1", 3
        )
        assert cast(int, client.pttl(f"{{{prefix}}}:lease:kuri-1")) > 50_000  # its time kept
        assert [bytes(k) for k in client.scan_iter(f"{prefix}:*")] == [
            f"{prefix}:lab:session:kuri-9-zz".encode()  # not one of the learner's kinds
        ]
        assert client.get(f"{{{prefix}}}:schema") == b"2"  # once: not looked for again
        client.set(f"{prefix}:session:kuri-2-bb", b"written by an old learner since")
        RedisStore(RedisTarget(REDIS), prefix).close()
        assert store.get("session", "kuri-2-bb") is None
    finally:
        store.close()
        delete_tagged(RedisTarget(REDIS), prefix)
        for key in client.scan_iter(f"{prefix}:*"):
            client.delete(key)
        client.close()
