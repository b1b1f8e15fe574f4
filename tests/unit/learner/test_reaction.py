"""Which step late feedback is about: a trainer's reaction time, measured from each showing."""

from __future__ import annotations

import pytest

from learner.reaction import MAX_REMEMBERED_STEPS, Reaction

SEED = Reaction(0.2, 0.8)


def test_a_step_a_second_is_judged_alone() -> None:
    shown = [0.0, 1.0, 2.0]
    assert SEED.credits(shown, 2.5) == {0: 1.0}  # 0.5 s after step 3
    assert SEED.credits(shown, 1.7) == {1: 1.0}  # arrived before step 3 was shown


def test_two_steps_in_the_reaction_window_share_it_evenly() -> None:
    shown = [0.0, 0.5, 1.0]
    assert SEED.credits(shown, 1.25) == {0: 0.5, 1: 0.5}  # 0.25 s after one, 0.75 after the other


def test_outside_the_window_the_step_on_screen_just_before_takes_it() -> None:
    shown = [0.0, 2.0]
    assert SEED.credits(shown, 3.5) == {0: 1.0}  # slower than 0.8 s: still about the latest
    assert SEED.credits(shown, 2.05) == {1: 1.0}  # too quick to be about the step just shown
    assert SEED.credits([2.0], 2.05) == {}  # about a step before the episode: nothing


def test_a_reaction_of_no_time_credits_the_latest_step() -> None:
    assert Reaction(0.0, 0.0).credits([0.0, 0.5, 1.0], 1.01) == {0: 1.0}


def test_on_screen_within_the_slowest_reaction() -> None:
    shown = [0.0, 1.0, 2.0]
    assert SEED.on_screen_within(shown, 0, 100.0)  # the latest is on screen still
    assert SEED.on_screen_within(shown, 1, 2.8)  # step 2 left the screen 0.8 s ago
    assert not SEED.on_screen_within(shown, 1, 2.9)


def test_the_steps_remembered_follow_the_pause() -> None:
    assert SEED.remembered_steps(1.0) == 4  # shown within 0.8 + 2 s, and the one before them
    assert SEED.remembered_steps(0.25) == 13
    assert SEED.remembered_steps(0.1) == SEED.remembered_steps(0.0) == MAX_REMEMBERED_STEPS


def test_feedback_older_than_every_remembered_step() -> None:
    assert SEED.before([10.0, 11.0], 10.1)  # 0.2 s before it: about a step before 10 s
    assert not SEED.before([10.0, 11.0], 10.3)
    assert SEED.before([], 10.3)


@pytest.mark.parametrize(("low", "high"), [(-0.1, 0.8), (0.9, 0.8), (0.2, 10.5)])
def test_a_reaction_out_of_order_or_range_is_refused(low: float, high: float) -> None:
    with pytest.raises(ValueError, match="reaction"):
        Reaction(low, high)
