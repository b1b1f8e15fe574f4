"""Which sequence numbers a robot takes: one session's count at a time, in order, in small steps."""

from __future__ import annotations

from ling.limits import MAX_SEQUENCE, MAX_SEQUENCE_GAP
from robot_adapter.bridge import Numbering


def take(numbering: Numbering, session_id: str, sequence: int) -> str | None:
    """The refusal, or None after accepting as the bridge does."""
    reason = numbering.refusal(session_id, sequence)
    if reason is None:
        numbering.accept(session_id, sequence)
    return reason


def test_duplicates_and_reordering_within_a_session_are_refused() -> None:
    numbering = Numbering()
    assert take(numbering, "s-1", 1) is None
    assert take(numbering, "s-1", 3) is None  # a lost command leaves a gap
    duplicate = take(numbering, "s-1", 3)
    assert duplicate is not None and "not above 3" in duplicate and "duplicate" in duplicate
    assert take(numbering, "s-1", 2) is not None
    assert take(numbering, "s-1", 0) is not None
    assert (numbering.session_id, numbering.last) == ("s-1", 3)


def test_a_jump_beyond_the_gap_is_refused_and_moves_nothing() -> None:
    numbering = Numbering()
    take(numbering, "s-1", 5)
    for forged in (5 + 1_000, MAX_SEQUENCE, 5 + MAX_SEQUENCE_GAP + 1):
        reason = take(numbering, "s-1", forged)
        assert reason is not None and f"jumps more than {MAX_SEQUENCE_GAP} past 5" in reason
    assert take(numbering, "s-1", 6) is None  # the session's own next command is taken
    assert take(numbering, "s-1", 6 + MAX_SEQUENCE_GAP) is None  # a jump within the gap too


def test_another_session_starts_its_own_count_and_cannot_wedge_the_first() -> None:
    numbering = Numbering()
    for sequence in range(1, 501):
        take(numbering, "learner-1", sequence)
    too_far = take(numbering, "mallory", MAX_SEQUENCE)  # a new count starts from 0
    assert too_far is not None and "'mallory', new here" in too_far
    assert take(numbering, "mallory", 1) is None
    # the learner comes back: its count starts anew (it resynchronises from the state) ...
    back = take(numbering, "learner-1", 501)
    assert back is not None and "jumps more than" in back
    assert take(numbering, "learner-1", 1) is None
    assert take(numbering, "learner-1", 2) is None
    # ... and the foreign session's numbers are no longer the count either
    assert (numbering.session_id, numbering.last) == ("learner-1", 2)


def test_a_restarted_robot_takes_any_session_from_1() -> None:
    assert take(Numbering(), "learner-1", 1) is None
    assert take(Numbering(), "learner-1", MAX_SEQUENCE_GAP) is None
    assert take(Numbering(), "learner-1", MAX_SEQUENCE_GAP + 1) is not None
