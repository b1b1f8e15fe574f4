"""Learning that lasts: saved versions (``shelf``) and the knowledge replay (``replay``)."""

from __future__ import annotations

import os
import stat
import threading
import time
from pathlib import Path
from typing import cast

import grpc
import pytest
import torch

from ling.errors import ResourceExhausted
from ling.gltl.parser import parse
from ling.knowledge.v1 import knowledge_pb2
from ling_client import KnowledgeClient
from translator.corpus import corpus
from translator.engine import Translator, learn
from translator.model import ModelConfig, Seq2Seq
from translator.replay import replay, unlearned
from translator.served import ServedModel, Taught
from translator.shelf import KEEP, STALE_PARTIAL_S, Shelf, digest, served_from
from translator.training import vocabularies

PAIRS = corpus()
SOURCE, TARGET = vocabularies(PAIRS)


def translator(version: int = 1, **meta: object) -> Translator:
    torch.manual_seed(version)
    model = Seq2Seq(ModelConfig(len(SOURCE), len(TARGET), embedding=8, hidden=16))
    return Translator([model.eval()], SOURCE, TARGET, {"version": version, **meta})


def test_a_learned_version_records_its_pairs_and_is_served_after_a_restart(
    tmp_path: Path,
) -> None:
    checkpoint = tmp_path / "model.pt"
    translator().save(checkpoint)
    first, shelf = served_from(checkpoint, tmp_path / "learned")
    assert first.meta == {"version": 1, "base": digest(checkpoint)} and first.learned == []
    text, props = "guard the fridge", ["fridge"]
    read, other = parse("G fridge"), parse("G F fridge")
    taught = [(text, read, props), ("patrol the fridge", other, props), (text + "!", read, props)]
    second = learn(first, taught, PAIRS[:50], max_rounds=1)
    assert second.learned == [(text, "G fridge"), ("patrol the fridge", "G F fridge")]
    assert second.knows("Guard the fridge.", read) and not second.knows(text, other)
    saved = shelf.save(second)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(saved.stat().st_mode) == 0o666 & ~umask  # an image's user reads it
    again, _ = served_from(checkpoint, tmp_path / "learned")
    assert again.meta == second.meta
    assert [c.text for c in again.translate(text, props)] == [
        c.text for c in second.translate(text, props)
    ]
    third = learn(again, [(text, read, props)], PAIRS[:50], max_rounds=1)
    assert third.meta["version"] == 3 and third.learned == second.learned  # not twice


def test_the_newest_readable_version_of_the_checkpoint_and_no_other(tmp_path: Path) -> None:
    folder = tmp_path / "learned"
    other = Shelf(folder, "0" * 16)
    other.save(translator(9, base="0" * 16))  # fine-tuned from another checkpoint
    shelf = Shelf(folder, "f" * 16)
    assert shelf.newest() is None
    for version in range(2, 3 + KEEP):
        shelf.save(translator(version, base=shelf.base))
    assert [p.name for p in shelf.versions()] == [f"{'f' * 16}-v{v:06d}.pt" for v in (5, 4, 3)]
    assert sorted(p.name for p in folder.iterdir()) == sorted(p.name for p in shelf.versions())
    shelf.versions()[0].write_bytes(b"torn")  # a disk can; a crash cannot (atomic writes)
    newest = shelf.newest()
    assert newest is not None and newest.meta["version"] == 4
    assert [p.name for p in shelf.versions()] == [f"{'f' * 16}-v{v:06d}.pt" for v in (4, 3)]
    torn, under_way = folder / "torn.pt.x1.partial", folder / "under-way.pt.x2.partial"
    torn.write_bytes(b"half")  # a crash mid-write, long ago
    os.utime(torn, (time.time() - STALE_PARTIAL_S - 1,) * 2)
    under_way.write_bytes(b"half")  # another replica's write, under way
    shelf.save(translator(2, base=shelf.base))  # served from an older version: kept all the same
    assert [p.name for p in shelf.versions()] == [f"{'f' * 16}-v{v:06d}.pt" for v in (4, 3, 2)]
    left = sorted(p.suffix for p in folder.iterdir())
    assert left == [".partial", ".pt", ".pt", ".pt", ".unreadable"] and under_way.exists()


def test_replicas_sharing_a_folder_save_the_same_version_at_once(tmp_path: Path) -> None:
    """Compose's scaled translators share one volume, and learn a shared entry together."""
    folder, failures = tmp_path / "learned", []
    shelves = [Shelf(folder, "f" * 16) for _ in range(2)]
    start = threading.Barrier(len(shelves))

    def save(shelf: Shelf) -> None:
        start.wait()
        try:
            for version in range(2, 62):
                shelf.save(translator(version, base=shelf.base))
        except Exception as exc:
            failures.append(exc)

    threads = [threading.Thread(target=save, args=(shelf,)) for shelf in shelves]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert failures == []
    newest = shelves[0].newest()
    assert newest is not None and newest.meta["version"] == 61
    assert not list(folder.glob("*.partial")) and not list(folder.glob("*.unreadable"))


def entry(entry_id: str, command: str, formula: str) -> knowledge_pb2.KnowledgeEntry:
    return knowledge_pb2.KnowledgeEntry(id=entry_id, command=command, formula=formula)


ENTRIES = [
    entry("a", "patrol the window", "G F window"),
    entry("b", "go to the", "F ("),  # the store checks formulas: a bad one is passed over
    entry("c", "guard the fridge", "G fridge"),  # learned already
    entry("d", "go to the table", "F oven"),  # teaches nothing: the oven is never said
    entry("e", "patrol the window", "G F window"),  # twice in the store, once learned
]


def test_replay_learns_only_what_the_model_lacks_and_can_learn(
    caplog: pytest.LogCaptureFixture,
) -> None:
    model = translator(learned=[["guard the fridge", "G fridge"]])
    pairs = unlearned(ENTRIES, model)
    assert [(text, str(formula)) for text, formula, _ in pairs] == [
        ("patrol the window", str(parse("G F window")))
    ]
    assert "knowledge entry b has a bad formula" in caplog.text
    assert "knowledge entry d not learned" in caplog.text


class Knowledge:
    """Unreachable ``down`` times, then the entries."""

    def __init__(self, down: int, entries: list[knowledge_pb2.KnowledgeEntry]) -> None:
        self.down, self.entries, self.calls = down, entries, 0

    def trusted_entries(self, page_size: int = 0) -> list[knowledge_pb2.KnowledgeEntry]:
        self.calls += 1
        if self.calls <= self.down:
            raise Unreachable()
        return self.entries


class Unreachable(grpc.RpcError):
    def code(self) -> grpc.StatusCode:
        return grpc.StatusCode.UNAVAILABLE

    def details(self) -> str:
        return "connection refused"


class Served:
    """Busy with 600 pairs at first, then refuses once, then takes what it is given."""

    def __init__(self) -> None:
        self.current, self.batches, self.full = translator(), list[list[Taught]](), True
        self.busy = 600

    @property
    def pending(self) -> int:
        self.busy = max(0, self.busy - 300)  # learned meanwhile
        return self.busy

    def learn(self, taught: list[Taught]) -> tuple[int, int]:
        if self.full:
            self.full = False
            raise ResourceExhausted("full")
        self.batches.append(taught)
        return 2, len(taught)


def test_replay_asks_again_until_knowledge_answers_and_waits_for_room(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("translator.replay.RETRY_S", 0.01)
    monkeypatch.setattr("translator.replay.MAX_PAIRS", 2)
    many = [entry(str(i), f"patrol the window {i} times", "G F window") for i in range(5)]
    knowledge, served = Knowledge(2, many), Served()
    replay(cast(KnowledgeClient, knowledge), cast(ServedModel, served), threading.Event())
    assert knowledge.calls == 3
    assert [len(batch) for batch in served.batches] == [2, 2, 1]


def test_replay_stops_when_told_even_while_knowledge_is_down() -> None:
    stopped = threading.Event()
    stopped.set()
    knowledge, served = Knowledge(10, ENTRIES), Served()
    replay(cast(KnowledgeClient, knowledge), cast(ServedModel, served), stopped)
    assert knowledge.calls == 1 and served.batches == []


def test_a_pair_learned_already_is_not_queued_again() -> None:
    """The bus hears an entry again at each confirmation beyond the first: learned once."""
    served = ServedModel(translator(4, learned=[["guard the fridge", "G fridge"]]), lambda: [])
    try:
        again = [("Guard the fridge!", parse("G fridge"), ["fridge"])]
        assert served.learn(again) == (4, 0) and not served.learning
    finally:
        served.stop()
