"""One owner of a file at a time (ling.ownership): the learner's store and `ling up`'s var
directory rely on it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from learner.store import SqliteStore
from ling.ownership import InUse, Ownership


def test_a_second_claimant_is_refused_naming_the_holder_until_released(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "fleet.lock"
    first = Ownership(path, "ling up")
    with pytest.raises(InUse, match=rf"held by ling up \(pid {os.getpid()}\)") as refused:
        Ownership(path, "another")
    assert refused.value.holder == f"ling up (pid {os.getpid()})"
    first.release()
    first.release()  # twice is once
    Ownership(path, "another").release()  # a file left behind blocks nobody


def test_a_learner_store_file_has_one_owner(tmp_path: Path) -> None:
    store = SqliteStore(tmp_path / "sessions.db")
    with pytest.raises(InUse, match=r"sessions\.db\.lock is held by a learner"):
        SqliteStore(tmp_path / "sessions.db")
    store.close()
    SqliteStore(tmp_path / "sessions.db").close()
