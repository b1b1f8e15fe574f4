"""Questions about a place: what each reading answers, which the learner asks, and the answer."""

from __future__ import annotations

import json
from typing import Any, TypeVar

import numpy as np
import pytest

from learner.algorithms.curriculum import Curriculum
from learner.algorithms.hypothesis_learner import HypothesisLearner
from learner.algorithms.questions import Kind, Question, questions, reply
from learner.algorithms.strikes import Strikes
from learner.algorithms.votes import Votes
from ling.env import GRID5, LIVING_ROOM
from ling.gltl.parser import parse

A: Kind = "avoid"
V: Kind = "visit"


B: Kind = "before"


@pytest.mark.parametrize(
    ("formula", "yes"),
    [
        ("F charger", {(V, "charger", "")}),
        ("G !chair", {(A, "chair", "")}),
        ("!chair U charger", {(A, "chair", ""), (V, "charger", "")}),
        ("G !chair & F charger", {(A, "chair", ""), (V, "charger", "")}),
        (
            "!(chair | table) U charger",
            {(A, "chair", ""), (A, "table", ""), (V, "charger", "")},
        ),
        ("!table U G !chair", set()),  # a run that never meets the chair may touch the table
        (
            "F (table & F G charger)",
            {(V, "table", ""), (V, "charger", ""), (B, "table", "charger")},
        ),
        (
            "!table U (charger & F chair)",
            {(A, "table", ""), (V, "charger", ""), (V, "chair", ""), (B, "charger", "chair")},
        ),
        (  # a patrol visits both (untimed: G's deadline is no way out), and neither is first
            "G F (table & F fridge)",
            {(V, "table", ""), (V, "fridge", "")},
        ),
        ("F (table & F fridge)", {(V, "table", ""), (V, "fridge", ""), (B, "table", "fridge")}),
        ("F table & F fridge", {(V, "table", ""), (V, "fridge", "")}),  # any order
        ("F table | F chair", set()),  # either will do: neither is needed
        ("G fridge", {(V, "fridge", ""), (A, "chair", ""), (A, "charger", ""), (A, "table", "")}),
    ],
)
def test_each_reading_answers_as_its_formula_says(
    formula: str, yes: set[tuple[str, str, str]]
) -> None:
    answered = {(q.kind, q.place, q.other) for q in questions(GRID5) if q.holds(parse(formula))}
    assert answered == yes


def test_questions_are_in_words_and_of_every_place() -> None:
    asked = questions(LIVING_ROOM)
    n = len(LIVING_ROOM.propositions)
    assert len(asked) == 2 * n + n * (n - 1)
    assert Question(A, "oven").text == "Should I stay away from the oven on the way?"
    assert Question(V, "window").text == "Do I have to go to the window?"
    assert Question(B, "window", "fridge").text == (
        "Do I have to go to the window before the fridge?"
    )


@pytest.mark.parametrize(
    ("said", "yes"),
    [("yes", True), ("Yes, stay away!", True), ("yeah", True), ("nope.", False), ("No", False)],
)
def test_a_said_answer_is_read_by_its_first_word(said: str, yes: bool) -> None:
    assert reply(said) is yes


@pytest.mark.parametrize(
    "said", ["go to the fridge", "", "   ", "maybe", "never touch the fridge", "right, then left"]
)
def test_what_starts_with_neither_is_no_answer(said: str) -> None:
    assert reply(said) is None


L = TypeVar("L", bound=HypothesisLearner)


def learner(kind: type[L], **options: Any) -> L:
    texts = ("F table", "!fridge U table", "!chair U table", "G !chair & F table")
    made = kind(env=GRID5, formulas=[parse(t) for t in texts], seed=0, **options)
    made.begin_episode((0, 0))
    return made


def test_the_finish_asks_what_splits_the_leaders_most_evenly() -> None:
    votes = learner(Votes)
    first = votes.finish()
    # avoid chair: 2 of 4 say yes (the others split 1 to 3); visit table: all say yes
    assert not first.done and first.question == Question(A, "chair")
    assert votes.question == first.question


def test_an_answer_costs_the_readings_it_contradicts() -> None:
    votes = learner(Votes)
    votes.finish()
    votes.answer(True)  # yes: stay away from the chair
    assert votes.reward.tolist() == [-3.5, -3.5, 0.0, 0.0]
    assert votes.question is None
    with pytest.raises(ValueError, match="no question"):
        votes.answer(True)
    strikes = learner(Strikes)
    strikes.finish()
    strikes.answer(False)
    assert strikes.strikes.tolist() == [0, 0, 1, 1]


def test_a_finish_declines_the_question_and_asks_at_most_max_questions() -> None:
    votes = learner(Votes, max_questions=2)
    asked = [votes.finish().question for _ in range(2)]
    assert asked[0] != asked[1] and None not in asked
    last = votes.finish()
    assert last.question is None and votes.reward.tolist() == [0.0] * 4  # nothing judged
    assert votes.questions_asked == asked


def test_agreeing_leaders_are_asked_nothing() -> None:
    votes = learner(Votes, finish_at=1)
    votes.reward[:] = [0.0, 0.0, 9.0, 0.0]  # one leader: nothing to ask
    result = votes.finish()
    assert result.done and result.question is None


def test_an_open_question_survives_a_checkpoint() -> None:
    votes = learner(Votes)
    question = votes.finish().question
    resumed = Votes.from_bytes(votes.to_bytes())
    assert resumed.question == question and resumed.questions_asked == [question]
    resumed.answer(True)
    assert np.array_equal(resumed.reward, [-3.5, -3.5, 0.0, 0.0])


def test_a_curriculum_passes_the_answer_to_its_round() -> None:
    curriculum = Curriculum(env=GRID5, kind="votes", seed=0)
    curriculum.begin_episode((0, 0))
    result = curriculum.finish()  # round 0 over the propositions: its leaders disagree
    assert result.question is not None
    curriculum.answer(True)
    assert curriculum.current.question is None


def test_an_executing_robot_of_before_questions_asks_none() -> None:
    votes = learner(Votes, training=False)
    raw = json.loads(votes.to_bytes())
    del raw["config"]["max_questions"]  # as checkpoints written before questions
    resumed = Votes.from_bytes(json.dumps(raw).encode())
    assert resumed.max_questions == 0 and resumed.finish().question is None


def test_a_new_episode_declines_the_open_question() -> None:
    votes = learner(Votes)
    assert votes.finish().question is not None
    votes.begin_episode((0, 0))
    assert votes.question is None
    with pytest.raises(ValueError, match="no question"):
        votes.answer(True)
