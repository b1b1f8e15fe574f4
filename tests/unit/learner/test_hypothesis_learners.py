"""Strikes (Alg. 2), LING votes (Alg. 3-6) and LING language feedback (Alg. 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learner.algorithms.hypothesis_learner import HypothesisLearner
from learner.algorithms.language import Language, subtree_filter
from learner.algorithms.strikes import Strikes
from learner.algorithms.votes import Votes
from ling.env import GRID5, LIVING_ROOM, Action, Cell
from ling.gltl.formula import Formula
from ling.gltl.parser import parse
from ling.gltl.solve import solve
from ling.gltl.templates import basic_knowledge, hypotheses
from ling_tools.simulation import finish_lesson, run_episode
from ling_tools.trainers import SimulatedTrainer

H0 = hypotheses(basic_knowledge(GRID5.propositions))


def formulas(*texts: str) -> list[Formula]:
    return [parse(t) for t in texts]


def teach(
    learner: HypothesisLearner, task: str, start: Cell, episodes: int = 12, theta: float = 0.0
) -> tuple[Formula, ...]:
    """Episodes with a simulated trainer from ``start``, then the finish signal."""
    trainer = SimulatedTrainer(solve(parse(task), learner.env), theta=theta, seed=5)
    for _ in range(episodes):
        run_episode(learner, trainer, start, max_steps=25)
    result, _ = finish_lesson(learner, trainer, max_steps=25)
    assert result.done
    return result.learned


@pytest.mark.parametrize("kind", [Strikes, Votes])
@pytest.mark.parametrize(
    ("task", "start"), [("F table", (4, 0)), ("G !chair", (2, 2)), ("!table U charger", (0, 4))]
)
def test_learns_basic_tasks_from_an_ideal_trainer(
    kind: type[HypothesisLearner], task: str, start: Cell
) -> None:
    learner = kind(env=GRID5, formulas=H0, seed=1)
    learned = teach(learner, task, start)
    target = solve(parse(task), GRID5)
    # What is learned behaves as the task does from the start cell the trainer used.
    for formula in learned:
        got = solve(formula, GRID5)
        assert got.actions(start, got.start(start)) == target.actions(start, target.start(start))


def test_vote_split_picks_the_action_closest_to_half_the_mass() -> None:
    # At (2, 2): F charger wants RIGHT/DOWN, F fridge RIGHT/UP, F table LEFT/UP, G !chair most.
    learner = Strikes(env=GRID5, formulas=formulas("F charger", "F fridge", "F table"), seed=0)
    learner.begin_episode((2, 2))
    optimal = learner.hypotheses.optimal()
    share = optimal.mean(axis=1)
    chosen = learner.choose()
    assert abs(share[chosen] - 0.5) == pytest.approx(np.abs(share - 0.5).min())
    assert chosen in {Action.UP, Action.RIGHT, Action.DOWN, Action.LEFT}  # 1/3 or 2/3, not 0


def test_ties_are_broken_at_random_but_reproducibly() -> None:
    picks = set()
    for seed in range(20):
        learner = Strikes(env=GRID5, formulas=formulas("F charger", "F fridge"), seed=seed)
        learner.begin_episode((0, 2))
        picks.add(learner.choose())
    assert picks == {Action.UP, Action.DOWN}  # each splits the two; RIGHT pleases both
    again = [
        Strikes(env=GRID5, formulas=formulas("F charger", "F fridge"), seed=3) for _ in range(2)
    ]
    for learner in again:
        learner.begin_episode((0, 2))
    assert again[0].choose() == again[1].choose()


ROOM_H0 = hypotheses(basic_knowledge(LIVING_ROOM.propositions))


@pytest.mark.parametrize("training", [True, False])
def test_a_move_the_grid_blocks_is_never_taken(training: bool) -> None:
    for seed in range(20):  # from (0, 0), LEFT and DOWN only bump into the wall: a STAY
        learner = Votes(env=LIVING_ROOM, formulas=ROOM_H0, training=training, seed=seed)
        learner.begin_episode((0, 0))
        action = learner.choose()
        assert action is Action.STAY or LIVING_ROOM.move((0, 0), action) != (0, 0), seed


def test_given_no_feedback_it_makes_progress_on_the_reading_proposed_first() -> None:
    """Staying splits these readings best, and with no answer it would stay for good; after
    each unanswered split it steps on for the first of the equally weighted readings."""
    told = parse("F (window & F fridge)")
    learner = Votes(env=LIVING_ROOM, formulas=[told, *ROOM_H0], seed=0)
    learner.begin_episode((0, 0))
    for _ in range(40):  # there and back is 10 steps at best; a split before each: about 20
        action = learner.choose()
        learner.observe(action, LIVING_ROOM.move(learner.cell, action))
        if learner.hypotheses.achieved()[0]:
            break
    assert learner.hypotheses.achieved()[0], learner.trajectory
    assert len(set(learner.trajectory)) >= 8


def test_feedback_an_instruction_and_a_new_episode_each_answer_a_split() -> None:
    told = parse("F (window & F fridge)")
    learner = Language(env=LIVING_ROOM, formulas=[told, *ROOM_H0], candidates=[told], seed=0)
    for answer in (
        lambda: learner.feedback(1.0),
        lambda: learner.instruct([told]),
        lambda: learner.begin_episode((0, 0)),
    ):
        learner.begin_episode((0, 0))
        action = learner.choose()  # staying splits these readings best
        learner.observe(action, LIVING_ROOM.move(learner.cell, action))
        assert learner.asked and not learner.answered
        answer()
        assert not (learner.asked and not learner.answered)


def test_votes_traces_match_hand_computation() -> None:
    """lambda_T = 0.5, lambda_F = 0.8, three actions agreeing / disagreeing / agreeing."""
    learner = Votes(
        env=GRID5,
        formulas=formulas("F charger", "F fridge"),
        trace_right=0.5,
        trace_wrong=0.8,
        seed=0,
    )
    learner.begin_episode((0, 0))
    # RIGHT: both agree; UP: only fridge; RIGHT: both.
    for action, cell in [(Action.RIGHT, (1, 0)), (Action.UP, (1, 1)), (Action.RIGHT, (2, 1))]:
        learner.observe(action, cell)
    # charger: +1, -1, +1 -> T: ((1)*.5 - 1)*.5 + 1 = 0.75; F: ((1)*.8 - 1)*.8 + 1 = 0.84
    # fridge:  +1, +1, +1 -> T: (1*.5 + 1)*.5 + 1 = 1.75;  F: (1*.8 + 1)*.8 + 1 = 2.44
    learner.feedback(+1.0)
    assert learner.reward == pytest.approx([0.75, 1.75])
    learner.feedback(-2.0)
    assert learner.reward == pytest.approx([0.75 - 2 * 0.84, 1.75 - 2 * 2.44])
    assert learner.weights() == pytest.approx(np.exp(learner.reward) / np.exp(learner.reward).sum())


def test_delay_credits_the_action_d_steps_back() -> None:
    learner = Strikes(env=GRID5, formulas=formulas("F charger", "F fridge"), delay=1, seed=0)
    learner.begin_episode((0, 0))
    learner.observe(Action.UP, (0, 1))  # only the fridge agrees
    learner.feedback(-1.0)  # about nothing yet: ignored
    learner.observe(Action.RIGHT, (1, 1))  # both agree
    learner.feedback(-1.0)  # about UP: charger was right to disagree
    assert learner.strikes.tolist() == [0, 1]


def test_feedback_shared_out_over_steps_credits_each_by_its_share() -> None:
    """A late trainer's signal split between the last two actions (``learner.reaction``)."""

    def walked(kind: type[HypothesisLearner]) -> HypothesisLearner:
        learner = kind(env=GRID5, formulas=formulas("F charger", "F fridge"), window=1, seed=0)
        learner.begin_episode((0, 0))
        learner.observe(Action.UP, (0, 1))  # only the fridge agrees
        learner.observe(Action.RIGHT, (1, 1))  # both agree
        return learner

    votes = walked(Votes)
    assert isinstance(votes, Votes)
    votes.feedback(-1.0, {0: 0.25, 1: 0.75})
    assert votes.reward.tolist() == [0.75 * 1 - 0.25 * 1, -1.0]
    strikes = walked(Strikes)
    assert isinstance(strikes, Strikes)
    strikes.feedback(-1.0, {0: 0.25, 1: 0.75})  # a strike is whole: about UP, the likelier
    assert strikes.strikes.tolist() == [0, 1]
    with pytest.raises(ValueError, match="last 2 actions"):
        strikes.feedback(-1.0, {2: 1.0})


def test_ambiguity_is_the_belief_on_readings_that_would_blame_the_best_somewhere() -> None:
    """``!chair U charger`` walks over the table on some way to the charger; the mission
    ``(!chair & !table) U charger`` blames that, and nothing blames the mission's own way."""
    learner = Votes(
        env=GRID5,
        formulas=formulas("!chair U charger", "(!chair & !table) U charger", "F charger"),
        seed=0,
    )
    otherwise = learner.hypotheses.acting_otherwise(0)
    assert otherwise.tolist() == [False, True, False]
    assert not learner.hypotheses.acting_otherwise(1).any()
    assert learner.ambiguity() == pytest.approx(1 / 3)  # all alike: the first leads
    learner.reward[:] = [2.0, 0.0, 0.0]
    assert learner.ambiguity() == pytest.approx(1 / (math.exp(2) + 2))
    learner.reward[:] = [0.0, 2.0, 0.0]  # the mission leads: its way is right for every reading
    assert learner.ambiguity() == 0.0


def test_stopping_early_acts_otherwise_and_an_impossible_reading_blames_nothing() -> None:
    """A robot that learned ``F charger`` stops at the charger: ``F (charger & F chair)``
    blames that; ``chair U charger`` is possible from no cell of grid5, so it judges nothing."""
    learner = Votes(
        env=GRID5,
        formulas=formulas("F charger", "F (charger & F chair)", "chair U charger", "F fridge"),
        seed=0,
    )
    assert learner.hypotheses.acting_otherwise(0).tolist() == [False, True, False, True]
    learner.reward[:] = [1.0, 0.0, 0.0, 0.0]
    weights = learner.weights()
    assert learner.ambiguity() == pytest.approx(weights[[1, 3]].sum())
    # of two learned readings, the less sure: F fridge's way is blamed by both charger readings
    assert learner.ambiguity([0, 3]) == pytest.approx(max(weights[[1, 3]].sum(), weights[:2].sum()))


def test_zero_feedback_is_neutral_for_eliminating_learners() -> None:
    learner = Strikes(env=GRID5, formulas=formulas("F charger", "F fridge"), seed=0)
    learner.begin_episode((0, 0))
    learner.observe(Action.UP, (0, 1))
    learner.feedback(0.0)
    assert learner.strikes.tolist() == [0, 0]


def test_learned_set_is_the_maximum_reward_and_at_most_two() -> None:
    learner = Votes(
        env=GRID5,
        formulas=formulas("F charger", "F fridge", "F table", "F chair"),
        max_restarts=0,
        max_questions=0,
        seed=0,
    )
    learner.begin_episode((0, 0))
    result = learner.finish()
    assert result.done and len(result.learned) == 2  # four tied: two drawn at random
    learner.reward[:] = [0.0, 3.0, 1.0, 3.0]
    assert learner.finish().learned == tuple(formulas("F fridge", "F chair"))


def test_finish_restarts_where_the_leaders_disagree() -> None:
    learner = Strikes(
        env=GRID5,
        formulas=formulas("F table", "!fridge U table", "!chair U table"),
        finish_at=1,
        max_questions=0,
        seed=0,
    )
    learner.begin_episode((0, 0))
    result = learner.finish()
    assert not result.done and result.restart is not None
    # Only the fridge and the chair tell these apart: the restart is at or next to one of them.
    distance = min(
        abs(result.restart[0] - x) + abs(result.restart[1] - y) for x, y in [(4, 4), (2, 1)]
    )
    assert distance <= 1


def test_indistinguishable_leaders_finish_at_once() -> None:
    learner = Strikes(env=GRID5, formulas=formulas("F table", "F F table"), finish_at=1, seed=0)
    learner.begin_episode((0, 0))
    assert learner.finish().done


def test_finish_bookkeeping_rewards_tasks_that_just_ended() -> None:
    """Alg. 4-5: F table ended on arrival one step before the finish signal."""
    learner = Votes(
        env=GRID5,
        formulas=formulas("F table", "F fridge"),
        finish_delay=2,
        max_restarts=0,
        margin=0.0,
        seed=0,
    )
    learner.begin_episode((1, 2))
    learner.observe(Action.UP, (1, 3))  # F table accepted: its counter starts at 0
    learner.observe(Action.STAY, (1, 3))  # 1 step since
    result = learner.finish()
    assert learner.reward.tolist() == [1.0, 0.0]
    assert result.learned == (parse("F table"),)


def test_feedback_instead_of_finish_penalizes_tasks_that_just_ended() -> None:
    learner = Votes(env=GRID5, formulas=formulas("F table", "F fridge"), seed=0)
    learner.begin_episode((1, 2))
    learner.observe(Action.UP, (1, 3))  # F table achieved: both agreed with UP
    learner.feedback(+1.0)  # about the achieving action itself: no penalty
    assert learner.reward.tolist() == [1.0, 1.0]
    learner.observe(Action.RIGHT, (2, 3))  # both agree again
    learner.feedback(+1.0)  # the trainer goes on teaching after the table: not F table
    assert learner.reward.tolist() == [1.0, 2.0]


def test_the_best_scored_leader_is_learned_and_the_simplest_among_equals() -> None:
    texts = ("!chair U table", "F table", "!fridge U table")
    learner = Votes(
        env=GRID5, formulas=formulas(*texts), max_restarts=0, max_questions=0, finish_at=1, seed=0
    )
    learner.reward[:] = [3.0, 3.0, 3.0]  # agreed on everything judged: take the simplest
    assert learner.finish().learned == (parse("F table"),)
    learner.reward[:] = [3.5, 3.0, 3.2]  # within the margin, but one explains more
    assert learner.finish().learned == (parse("!chair U table"),)


def test_execution_mode_follows_the_best_hypothesis() -> None:
    learner = Votes(env=GRID5, formulas=formulas("F charger", "F fridge"), training=False, seed=0)
    learner.reward[:] = [0.0, 5.0]
    learner.begin_episode((4, 2))
    assert learner.choose() == Action.UP


def test_language_feedback_through_the_subtree_filter() -> None:
    candidates = formulas("F (window & F fridge)", "G F (window & F fridge)")
    assert parse("F fridge") in subtree_filter(candidates)
    assert parse("F window") not in subtree_filter(candidates)
    said = {"go to the fridge": formulas("F fridge", "F oven"), "the window": formulas("F window")}
    learner = Language(
        env=LIVING_ROOM,
        formulas=candidates,
        candidates=candidates,
        discount=0.5,
        seed=0,
    )
    learner.begin_episode((3, 4))
    learner.observe(Action.LEFT, (2, 4))
    assert learner.instruct(said["the window"]) == []  # not a sub-formula of any candidate
    assert learner.instruct(said["go to the fridge"]) == formulas("F fridge")
    assert learner.formulas[-1] == parse("F fridge")  # joined the hypotheses with reward theta
    assert learner.reward[-1] == 0.5
    # It joined mid-episode: its spec state replays the episode (window visited, fridge not).
    assert not learner.hypotheses.ended()[-1]
    before = learner.reward[-1]
    learner.instruct(said["go to the fridge"])  # now a leader: raised by theta |r|
    assert learner.reward[-1] == pytest.approx(before * 1.5)


def test_an_instruction_raises_each_reading_by_its_likelihood() -> None:
    # Two orders of one patrol, both leading: the translator finds the second 140 times less
    # likely, so it gains 1/140 of the first's raise (the seed raises both alike, and a
    # leader's raise compounds with every instruction).
    candidates = formulas("G F (window & F fridge)", "G F (fridge & F window)")
    learner = Language(env=LIVING_ROOM, formulas=candidates, candidates=candidates, seed=0)
    learner.reward[:] = [2.0, 2.0]
    named = learner.instruct(candidates, [math.log(0.56), math.log(0.004)])
    assert named == candidates
    assert learner.reward[0] == pytest.approx(2.0 + 0.5 * 2.0)
    assert learner.reward[1] == pytest.approx(2.0 + 0.5 * 2.0 / 140)
    learner.instruct(candidates)  # no probabilities: alike, as the seed
    assert learner.reward.tolist() == pytest.approx([4.5, 1.5 * (2.0 + 1.0 / 140)])


def test_an_unlikely_new_reading_joins_with_its_share_of_the_raise() -> None:
    candidates = formulas("F (window & F fridge)", "F oven")
    learner = Language(env=LIVING_ROOM, formulas=candidates, candidates=candidates, seed=0)
    learner.reward[:] = [3.0, -6.0]  # feedback has all but rejected F oven
    learner.begin_episode((3, 4))
    said = formulas("F (window & F fridge)", "F fridge", "F oven", "F window")  # F window: filtered
    named = learner.instruct(said, [math.log(0.8), math.log(0.08), math.log(0.008), 0.0])
    assert named == said[:3] and learner.formulas[-1] == parse("F fridge")
    assert learner.reward.tolist() == pytest.approx([3.0 * 1.5, -6.0 + 0.005, 0.05])


def test_an_instruction_does_not_revive_a_rejected_hypothesis() -> None:
    candidates = formulas("F (window & F fridge)", "F fridge")
    learner = Language(env=LIVING_ROOM, formulas=candidates, candidates=candidates, seed=0)
    learner.reward[:] = [2.0, -6.0]  # feedback has rejected F fridge
    learner.instruct(formulas("F fridge"))  # a mistranslation names it
    assert learner.reward[1] == -6.0 + learner.discount
    assert 1 not in learner.leaders()
