"""Knowledge entries: normalization, ids, validation, the put, scope and confirmation rules of
every store, and when another trainer's entry is trusted."""

from __future__ import annotations

from dataclasses import replace

import pytest

from knowledge.entries import (
    Confirmation,
    Entry,
    Scope,
    draft,
    entry_id,
    legacy_id,
    normalize,
    owns,
    query,
    revision_order,
    trusted,
)
from knowledge.store import QuotaExceeded, admitted, confirmed, rescoped, taught
from ling.errors import (
    FailedPrecondition,
    InvalidArgument,
    NotFound,
    PermissionDenied,
    ResourceExhausted,
)
from ling.limits import MAX_CONFIRMATIONS, MAX_TEXT


def teach(
    command: str = "go to the kitchen",
    formula: str = "F table",
    trainer: str = "alice",
    fleet: str = "home",
    scope: Scope = Scope.PRIVATE,
    environment: str = "living_room",
) -> Entry:
    return taught(None, draft(command, formula, environment, trainer, "kuri-1", fleet, scope), 7)


def test_normalization_ignores_case_punctuation_and_spacing() -> None:
    assert normalize("  Go to the KITCHEN!!  then,   rest.") == "go to the kitchen then rest"
    assert normalize("Don’t touch the oven") == "don't touch the oven"
    assert normalize("visit_the_fridge") == "visit the fridge"
    assert normalize("?!") == ""


def test_the_id_is_the_teaching_normalized() -> None:
    one = draft(
        "Go to the kitchen!", "F(table)", "living_room", "alice", "r1", "home", Scope.PRIVATE
    )
    two = draft("go to the  kitchen", "F table", "living_room", "alice", "r2", "home", Scope.FLEET)
    assert entry_id(one) == entry_id(two) and len(entry_id(one)) == 32
    assert "/" not in entry_id(one) and entry_id(taught(None, one, 1)) == entry_id(one)
    assert one.formula == "F table"  # the canonical printing is stored
    # ... of the normal form: operand order does not make another teaching
    both = [
        draft("tidy up", f, "living_room", "alice", "", "", Scope.PRIVATE)
        for f in ("F window & G !oven", "G !oven & F window")
    ]
    assert both[0].formula == both[1].formula and entry_id(both[0]) == entry_id(both[1])
    for other in (
        draft("go to the kitchen", "F fridge", "living_room", "alice", "", "", Scope.PRIVATE),
        draft("go to the kitchen", "F table", "grid5", "alice", "", "", Scope.PRIVATE),
        draft("go to the kitchen", "F table", "living_room", "bob", "", "", Scope.PRIVATE),
        draft("go to the fridge", "F table", "living_room", "alice", "", "", Scope.PRIVATE),
        # the same name in another fleet, or none, is another trainer
        draft("go to the kitchen", "F table", "living_room", "alice", "", "lab", Scope.PRIVATE),
        draft("go to the kitchen", "F table", "living_room", "alice", "", "", Scope.PRIVATE),
    ):
        assert entry_id(other) != entry_id(one)


def test_no_names_pass_for_others_in_the_id() -> None:
    def key(trainer: str, fleet: str) -> str:
        return entry_id(draft("go", "F table", "", trainer, "", fleet, Scope.PRIVATE))

    assert key("alice\x1fb", "c") != key("alice", "b\x1fc") != key("alice", "b")
    assert key('a", "b', "") != key("a", "b")


def test_the_legacy_id_leaves_the_fleet_out_and_is_never_a_new_id() -> None:
    home, lab, none = (
        draft("Go to the kitchen", "F table", "living_room", "alice", "", fleet, Scope.PRIVATE)
        for fleet in ("home", "lab", "")
    )
    assert legacy_id(home) == legacy_id(lab) == legacy_id(none)
    assert len(legacy_id(home)) == 32 and legacy_id(home) not in {
        entry_id(home),
        entry_id(lab),
        entry_id(none),
    }


@pytest.mark.parametrize(
    ("command", "formula", "trainer", "fleet", "scope", "field", "reason"),
    [
        ("", "F table", "alice", "", Scope.PRIVATE, "command", "empty"),
        ("   ", "F table", "alice", "", Scope.PRIVATE, "command", "empty"),
        ("x" * (MAX_TEXT + 1), "F table", "alice", "", Scope.PRIVATE, "command", "at most 1,000"),
        ("...", "F table", "alice", "", Scope.PRIVATE, "command", "no words"),
        ("go", "F (", "alice", "", Scope.PRIVATE, "formula", "does not parse"),
        ("go", "F table", "", "", Scope.PRIVATE, "trainer", "empty"),
        ("go", "F table", "alice", "", Scope.FLEET, "fleet", "shared with the fleet"),
    ],
)
def test_bad_teachings_are_refused_naming_the_field_and_the_reason(
    command: str, formula: str, trainer: str, fleet: str, scope: Scope, field: str, reason: str
) -> None:
    with pytest.raises(InvalidArgument, match=reason) as refused:
        draft(command, formula, "living_room", trainer, "kuri-1", fleet, scope)
    assert refused.value.field == field


@pytest.mark.parametrize("robot", ["kuri/1", "kuri-*", "x" * 201])
def test_a_robot_that_could_not_be_a_zenoh_key_part_is_refused(robot: str) -> None:
    with pytest.raises(InvalidArgument) as refused:
        draft("go to the kitchen", "F table", "living_room", "alice", robot, "", Scope.PRIVATE)
    assert refused.value.field == "robot"


def test_query_validation() -> None:
    assert query("go home", "alice", "", "", 50).k == 50
    for k in (0, 51):
        with pytest.raises(InvalidArgument, match=r"k: must lie in \[1, 50\]"):
            query("go home", "alice", "", "", k)
    with pytest.raises(InvalidArgument, match="trainer"):
        query("go home", " ", "", "", 5)


def test_a_put_again_counts_keeps_created_and_only_widens_the_scope() -> None:
    first = teach()
    again = draft(
        "Go to the kitchen", "F table", "living_room", "alice", "kuri-2", "home", Scope.FLEET
    )
    shared = taught(first, again, 9)
    assert (shared.id, shared.taught_count, shared.created, shared.updated) == (first.id, 2, 7, 9)
    assert shared.scope is Scope.FLEET and shared.fleet == "home"
    assert shared.robot == "kuri-1" and shared.command == "go to the kitchen"
    private = replace(again, robot="", scope=Scope.PRIVATE)
    assert taught(shared, private, 8).scope is Scope.FLEET  # a private put never revokes
    assert taught(shared, private, 8).updated == 9  # and time does not run backwards


def test_only_the_trainer_changes_the_scope_and_only_with_a_fleet() -> None:
    entry = teach()
    assert rescoped(entry, entry.id, "alice", Scope.PRIVATE) is None  # nothing to change
    shared = rescoped(entry, entry.id, "alice", Scope.FLEET)
    assert shared is not None and shared.scope is Scope.FLEET
    with pytest.raises(PermissionDenied):
        rescoped(entry, entry.id, "bob", Scope.FLEET)
    with pytest.raises(NotFound):
        rescoped(None, entry.id, "alice", Scope.FLEET)
    with pytest.raises(FailedPrecondition):
        rescoped(teach(fleet=""), entry.id, "alice", Scope.FLEET)


def test_a_second_trainer_of_the_fleet_confirms_a_shared_entry_once() -> None:
    entry = teach(scope=Scope.FLEET)
    once = confirmed(entry, entry.id, "bob", "home", 9)
    assert once is not None and once.confirmations == (Confirmation("bob", 9),)
    assert once.updated == 9 and once.taught_count == entry.taught_count
    assert confirmed(once, entry.id, "bob", "home", 10) is None  # twice counts once
    twice = confirmed(once, entry.id, "carol", "home", 8)
    assert twice is not None and [c.trainer for c in twice.confirmations] == ["bob", "carol"]
    assert twice.updated == 9  # time does not run backwards
    with pytest.raises(FailedPrecondition, match="own"):
        confirmed(entry, entry.id, "alice", "home", 9)
    with pytest.raises(FailedPrecondition, match="private"):
        confirmed(teach(), entry.id, "bob", "home", 9)
    with pytest.raises(PermissionDenied, match="lab"):
        confirmed(entry, entry.id, "bob", "lab", 9)
    with pytest.raises(PermissionDenied, match="lab"):  # another alice: not hers, not her fleet
        confirmed(entry, entry.id, "alice", "lab", 9)
    with pytest.raises(NotFound):
        confirmed(None, entry.id, "bob", "home", 9)
    full = replace(
        entry, confirmations=tuple(Confirmation(f"t{i}", i) for i in range(MAX_CONFIRMATIONS))
    )
    with pytest.raises(FailedPrecondition, match="as many as it can keep"):
        confirmed(full, entry.id, "bob", "home", 9)
    assert confirmed(full, entry.id, "t3", "home", 9) is None  # already there: no error


def test_another_trainers_entry_is_trusted_only_with_enough_confirmations() -> None:
    entry = teach(scope=Scope.FLEET)
    assert trusted(entry, "alice", "home", 5)  # one's own, always
    assert not trusted(entry, "bob", "home", 1) and trusted(entry, "bob", "home", 0)
    once = confirmed(entry, entry.id, "carol", "home", 9)
    assert once is not None and trusted(once, "bob", "home", 1)
    assert not trusted(once, "bob", "home", 2)


def test_an_entry_is_its_trainers_of_its_fleet_only() -> None:
    entry = teach()
    assert owns(entry, "alice", "home")
    assert not owns(entry, "alice", "lab") and not owns(entry, "alice", "")
    assert not owns(entry, "bob", "home")
    assert owns(teach(fleet=""), "alice", "")  # a private entry of an insecure fleet
    assert not trusted(entry, "alice", "lab", 5)  # alice of lab is someone else


def test_fields_round_trip_and_revisions_compare_as_numbers() -> None:
    entry = teach(scope=Scope.FLEET)
    assert Entry.from_fields({k: str(v) for k, v in entry.fields().items()}) == entry
    vouched = replace(entry, confirmations=(Confirmation("bob", 9), Confirmation("carol", 11)))
    assert Entry.from_fields({k: str(v) for k, v in vouched.fields().items()}) == vouched
    before = {k: v for k, v in entry.fields().items() if k != "confirmations"}
    assert Entry.from_fields(before) == entry  # stored before confirmations existed
    assert revision_order("10") > revision_order("9")
    assert revision_order("1734-10") > revision_order("1734-9") > revision_order("999-0")


def test_a_new_entry_is_admitted_below_its_trainers_quota_only() -> None:
    entry = teach(trainer="m" * 150)
    admitted(entry, 2, 3)
    with pytest.raises(QuotaExceeded) as refused:
        admitted(entry, 3, 3)
    assert isinstance(refused.value, ResourceExhausted)  # RESOURCE_EXHAUSTED
    message = str(refused.value)
    assert "holds 3 entries" in message and "LING_KNOWLEDGE_TRAINER_ENTRIES = 3" in message
    assert "(150 characters)" in message and len(message) < 300  # the name quoted, cut
