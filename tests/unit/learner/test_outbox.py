"""The learner's outbox: a learned pair knowledge cannot take now waits in the learner's store
and is put once knowledge is back, also by a learner started again; a pair knowledge refuses
leaves the box with an error in the log."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pytest

from learner.outbox import Outbox, Pair
from learner.peers import PeerRejected, PeerUnavailable
from learner.store import SqliteStore

PAIR = Pair("go to the table", "F table", "living_room", "ann", "kuri-1", "home", False)


class Knowledge:
    """Takes puts while ``up``; refuses every put of ``refused``."""

    def __init__(self) -> None:
        self.up = True
        self.refused: set[str] = set()
        self.stored: list[tuple[Any, ...]] = []

    def put(self, command: str, *rest: Any) -> str:
        if not self.up:
            raise PeerUnavailable("knowledge: UNAVAILABLE: connection refused")
        if command in self.refused:  # a quota: RESOURCE_EXHAUSTED, which asking again keeps
            raise PeerUnavailable("knowledge failed (RESOURCE_EXHAUSTED): quota", retryable=False)
        self.stored.append((command, *rest))
        return "e1"


def test_a_pair_waits_while_knowledge_is_down_and_is_stored_once_it_is_back(
    tmp_path: Path,
) -> None:
    knowledge = Knowledge()
    store = SqliteStore(tmp_path / "sessions.db")
    outbox = Outbox(store, knowledge)  # type: ignore[arg-type]
    assert outbox.send("s-1/0", PAIR) and len(knowledge.stored) == 1 and outbox.waiting() == 0
    knowledge.up = False
    assert not outbox.send("s-2/0", PAIR)
    outbox.retry()
    assert outbox.waiting() == 1 and len(knowledge.stored) == 1
    store.close()
    store = SqliteStore(tmp_path / "sessions.db")  # the learner restarted
    again = Outbox(store, knowledge)  # type: ignore[arg-type]
    knowledge.up = True
    again.retry()
    assert again.waiting() == 0 and len(knowledge.stored) == 2
    assert str(knowledge.stored[1][1]) == "F table"
    store.close()


def test_a_pair_knowledge_refuses_leaves_the_box(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    knowledge = Knowledge()
    store = SqliteStore(tmp_path / "sessions.db")
    outbox = Outbox(store, knowledge)  # type: ignore[arg-type]
    knowledge.up = False
    outbox.send("s-1/0", PAIR)
    knowledge.up, knowledge.refused = True, {PAIR.command}
    with caplog.at_level(logging.ERROR, logger="learner.outbox"):
        outbox.retry()
    assert outbox.waiting() == 0 and not knowledge.stored
    assert "was refused, not stored" in caplog.text
    with pytest.raises(PeerRejected):
        outbox.send("s-1/0", PAIR)
    store.close()


def test_a_finish_tried_again_keeps_its_pair_once(tmp_path: Path) -> None:
    knowledge = Knowledge()
    knowledge.up = False
    store = SqliteStore(tmp_path / "sessions.db")
    outbox = Outbox(store, knowledge)  # type: ignore[arg-type]
    assert not outbox.send("s-1/0", PAIR) and not outbox.send("s-1/0", PAIR)
    assert outbox.waiting() == 1
    store.close()
