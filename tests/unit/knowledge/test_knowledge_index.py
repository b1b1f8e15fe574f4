"""The similarity index and lookup ranking, with entries in memory (no store)."""

from __future__ import annotations

import random
from dataclasses import replace

import pytest

from knowledge import index as index_module
from knowledge.entries import Change, ChangeKind, Confirmation, Entry, Scope, draft, query
from knowledge.index import OWN_BONUS, KnowledgeIndex
from knowledge.reference import LinearScan
from knowledge.store import taught


def entry(
    command: str,
    formula: str,
    trainer: str,
    scope: Scope = Scope.PRIVATE,
    fleet: str = "home",
    environment: str = "living_room",
) -> Entry:
    teaching = draft(command, formula, environment, trainer, "kuri-1", fleet, scope)
    return taught(None, teaching, 1)


def formulas(index: KnowledgeIndex, command: str, trainer: str, **kw: str | int) -> list[str]:
    asked = query(
        command,
        trainer,
        str(kw.get("fleet", "home")),
        str(kw.get("environment", "")),
        int(kw.get("k", 5)),
    )
    return [m.entry.formula for m in index.lookup(asked)]


KITCHEN = [
    entry("go to the kitchen", "F table", "alice"),
    entry("go to the kitchen", "F fridge", "bob", Scope.FLEET),
    entry("go to the kitchen", "F oven", "carol"),  # private: only carol sees it
    entry("go to the kitchen", "F charger", "dave", Scope.FLEET, fleet="elsewhere"),
]


def test_own_entries_first_then_the_fleets_never_others_private() -> None:
    index = KnowledgeIndex(KITCHEN)
    assert formulas(index, "Go to the kitchen!", "alice") == ["F table", "F fridge"]
    assert formulas(index, "go to the kitchen", "bob") == ["F fridge"]
    assert formulas(index, "go to the kitchen", "carol") == ["F oven", "F fridge"]
    assert formulas(index, "go to the kitchen", "erin") == ["F fridge"]
    assert formulas(index, "go to the kitchen", "erin", fleet="") == []
    assert formulas(index, "go to the kitchen", "erin", fleet="elsewhere") == ["F charger"]


def test_a_trainer_of_the_same_name_in_another_fleet_is_someone_else() -> None:
    home = entry("go to the kitchen", "F table", "alice")
    shared = entry("go to the kitchen", "F fridge", "alice", Scope.FLEET)
    lab = entry("go to the kitchen", "F oven", "alice", fleet="lab")
    insecure = entry("go to the kitchen", "F charger", "alice", fleet="")
    assert len({home.id, lab.id, insecure.id}) == 3
    index = KnowledgeIndex([home, shared, lab, insecure])
    assert formulas(index, "go to the kitchen", "alice", fleet="lab") == ["F oven"]
    assert formulas(index, "go to the kitchen", "alice", fleet="") == ["F charger"]
    assert formulas(index, "go to the kitchen", "alice") == ["F table", "F fridge"]
    # alice of home's shared entry, seen from lab by nobody; from home it is a colleague's
    assert formulas(index, "go to the kitchen", "bob") == ["F fridge"]
    asked = query("go to the kitchen", "alice", "lab", "", 5)
    assert [m.entry.id for m in LinearScan([home, shared, lab, insecure]).lookup(asked)] == [lab.id]


def test_the_own_bonus_outweighs_a_small_gap_in_similarity_not_a_large_one() -> None:
    mine = entry("go to the kitchen", "F table", "alice")
    theirs = entry("go to the kitchen now", "F fridge", "bob", Scope.FLEET)
    far = entry("kitchen", "F oven", "alice")
    index = KnowledgeIndex([mine, theirs, far, entry("visit the window", "F window", "carol")])
    asked = query("go to the kitchen now", "alice", "home", "", 5)
    scores = {m.entry.formula: m.score for m in index.lookup(asked)}
    assert scores["F fridge"] == pytest.approx(1.0)
    assert scores["F fridge"] - OWN_BONUS < scores["F table"] < scores["F fridge"]
    assert scores["F oven"] + OWN_BONUS < scores["F fridge"]
    assert formulas(index, "go to the kitchen now", "alice") == ["F table", "F fridge", "F oven"]
    assert formulas(index, "go to the kitchen now", "bob") == ["F fridge"]


def test_one_match_per_formula_the_best_and_k_of_them() -> None:
    index = KnowledgeIndex(
        [
            entry("visit the fridge", "F fridge", "alice"),
            entry("go and visit the fridge", "F fridge", "alice"),
            entry("visit the oven", "F oven", "alice"),
            entry("visit the window", "F window", "alice"),
        ]
    )
    matches = index.lookup(query("visit the fridge", "alice", "home", "", 5))
    assert [m.entry.command for m in matches][:1] == ["visit the fridge"]
    assert [m.entry.formula for m in matches][:1] == ["F fridge"]
    tied = matches[1:]  # oven and window: as similar, as often taught; by id then
    assert sorted(m.entry.formula for m in tied) == ["F oven", "F window"]
    assert [m.entry.id for m in tied] == sorted(m.entry.id for m in tied)
    assert matches[0].score == pytest.approx(1.0)
    assert all(0 < m.score <= 1 for m in matches)
    assert len(index.lookup(query("visit the fridge", "alice", "home", "", 2))) == 2
    assert index.lookup(query("dance", "alice", "home", "", 5)) == []  # nothing in common


def test_environment_filter() -> None:
    index = KnowledgeIndex(
        [
            entry("go to the table", "F table", "alice", environment="grid5"),
            entry("go to the table", "F (table & F fridge)", "alice"),
        ]
    )
    assert formulas(index, "go to the table", "alice", environment="grid5") == ["F table"]
    assert formulas(index, "go to the table", "alice", environment="cliff") == []
    assert len(formulas(index, "go to the table", "alice")) == 2


def test_changes_share_revoke_delete_and_count() -> None:
    index = KnowledgeIndex()
    mine = entry("patrol the window", "G F window", "alice")
    index.apply(Change(ChangeKind.PUT, mine, "1"))
    assert formulas(index, "patrol the window", "bob") == []
    index.apply(Change(ChangeKind.SCOPE, replace(mine, scope=Scope.FLEET), "2"))
    assert formulas(index, "patrol the window", "bob") == ["G F window"]
    index.apply(Change(ChangeKind.PUT, replace(mine, scope=Scope.FLEET, taught_count=3), "3"))
    assert index.get(mine.id) is not None and index.get(mine.id).taught_count == 3  # type: ignore[union-attr]
    index.apply(Change(ChangeKind.SCOPE, mine, "4"))
    assert formulas(index, "patrol the window", "bob") == []
    index.apply(Change(ChangeKind.DELETE, mine, "5"))
    assert formulas(index, "patrol the window", "alice") == [] and len(index) == 0
    index.apply(Change(ChangeKind.DELETE, mine, "6"))  # seen twice: still gone


def test_trusted_lists_every_fleets_shared_confirmed_entries_by_id_a_page_at_a_time() -> None:
    confirmed = (Confirmation("erin", 1),)
    shared = [replace(e, confirmations=confirmed) for e in KITCHEN if e.scope is Scope.FLEET]
    index = KnowledgeIndex(
        [*KITCHEN, *shared[:1], entry("patrol", "G F window", "bob", Scope.FLEET)]
    )
    index.apply(Change(ChangeKind.PUT, shared[1], "1"))
    ids = sorted(e.id for e in shared)
    assert [e.id for e in index.trusted("", 10, 1)] == ids  # both fleets', none unconfirmed
    assert [e.id for e in index.trusted("", 1, 1)] == ids[:1]
    assert [e.id for e in index.trusted(ids[0], 10, 1)] == ids[1:]
    assert len(index.trusted("", 10, 0)) == 3  # with no confirmation required, every shared one
    index.apply(Change(ChangeKind.DELETE, shared[0], "2"))
    assert [e.id for e in index.trusted("", 10, 1)] == [shared[1].id]


WORDS = ["go", "to", "the", "visit", "kitchen", "fridge", "oven", "window", "table", "charger"]
TRAINERS = ["alice", "bob", "carol", "dave", "erin", "frank", "grace", "heidi", "ivan"]
FORMULAS = ["F table", "F fridge", "G !oven", "F (window & F fridge)", "G F charger", "F oven"]


def random_entry(rng: random.Random, i: int) -> Entry:
    """A trainer's name may be taken in both fleets; an entry without a fleet is private."""
    command = " ".join(rng.choices(WORDS, k=rng.randint(1, 6))) + f" {i % 97}"
    fleet = rng.choice(["home", "lab", ""])
    return entry(
        command,
        rng.choice(FORMULAS),
        rng.choice(TRAINERS[:-1]),
        rng.choice([Scope.PRIVATE, Scope.FLEET]) if fleet else Scope.PRIVATE,
        fleet=fleet,
        environment=rng.choice(["living_room", "grid5"]),
    )


def test_the_index_ranks_as_the_plain_linear_scan_through_growth_and_deletes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Small rebuild thresholds, so that the bulk matrix, the recent rows and compactions all
    take part in a test of a few hundred entries; trainers see a small part of the entries
    (without a fleet) or a large one (with it), the two ways of scoring."""
    monkeypatch.setattr(index_module, "_MIN_REBUILD", 16)
    rng = random.Random(3)
    index = KnowledgeIndex()
    live: dict[str, Entry] = {}
    for step in range(1, 1_201):
        if live and rng.random() < 0.4:
            gone = live.pop(rng.choice(sorted(live)))
            index.apply(Change(ChangeKind.DELETE, gone, str(step)))
        else:
            new = random_entry(rng, step)
            live[new.id] = new
            index.apply(Change(ChangeKind.PUT, new, str(step)))
        if step % 100:
            continue
        reference = LinearScan(live.values())
        for _ in range(5):
            asked = query(
                " ".join(rng.choices(WORDS, k=rng.randint(1, 5))),
                rng.choice(TRAINERS),  # the last one taught nothing
                rng.choice(["home", "lab", ""]),
                rng.choice(["", "grid5"]),
                rng.randint(1, 8),
            )
            got, want = index.lookup(asked), reference.lookup(asked)
            assert [m.entry.id for m in got] == [m.entry.id for m in want]
            assert [m.score for m in got] == pytest.approx([m.score for m in want])
    assert len(index) == len(live)
