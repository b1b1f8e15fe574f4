"""Checkpoints resume exactly; curricula build missions round by round."""

from __future__ import annotations

import random
from collections.abc import Callable

import pytest

from learner.algorithms.base import Learner
from learner.algorithms.coach import Coach
from learner.algorithms.curriculum import Curriculum
from learner.algorithms.language import Language
from learner.algorithms.qlearning import QLearning
from learner.algorithms.strikes import Strikes
from learner.algorithms.tamer import Tamer
from learner.algorithms.votes import Votes
from ling.env import GRID5, LIVING_ROOM, Action
from ling.gltl.parser import parse
from ling.gltl.solve import solve
from ling.gltl.templates import basic_knowledge, hypotheses
from ling_tools.simulation import finish_lesson, run_episode
from ling_tools.trainers import SimulatedTrainer

H0 = hypotheses(basic_knowledge(GRID5.propositions))
CANDIDATES = [parse("F (window & F fridge)"), parse("!oven U window")]

MAKERS: dict[str, Callable[[], Learner]] = {
    "strikes": lambda: Strikes(env=GRID5, formulas=H0, delay=1, seed=4),
    "votes": lambda: Votes(env=GRID5, formulas=H0, trace_right=0.6, trace_wrong=0.3, seed=4),
    "language": lambda: Language(
        env=LIVING_ROOM,
        formulas=CANDIDATES,
        candidates=CANDIDATES,
        seed=4,
    ),
    "coach": lambda: Coach(env=GRID5, traces=(0.0, 0.9), delay=1, landmarks=True, seed=4),
    "tamer": lambda: Tamer(env=GRID5, seed=4),
    "q": lambda: QLearning(env=GRID5, seed=4),
    "curriculum": lambda: Curriculum(env=GRID5, kind="votes", seed=4),
}


def drive(learner: Learner, steps: int, rng: random.Random) -> list[Action]:
    actions = []
    for _ in range(steps):
        action = learner.choose()
        actions.append(action)
        learner.observe(action, learner.env.move(learner.cell, action))
        if rng.random() < 0.7:
            learner.feedback(rng.choice([1.0, -1.0]))
    return actions


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_checkpoint_mid_session_gives_identical_next_actions(name: str) -> None:
    learner = MAKERS[name]()
    learner.begin_episode((1, 1))
    drive(learner, 12, random.Random(1))
    if isinstance(learner, Language):
        learner.instruct([parse("F fridge")])
    data = learner.to_bytes()
    resumed = type(learner).from_bytes(data)
    assert resumed.to_bytes() == data
    assert drive(resumed, 15, random.Random(2)) == drive(learner, 15, random.Random(2))
    assert resumed.finish() == learner.finish()


def test_checkpoint_of_another_kind_is_refused() -> None:
    data = Tamer(env=GRID5).to_bytes()
    with pytest.raises(ValueError, match="not of a QLearning"):
        QLearning.from_bytes(data)


def test_curriculum_teaches_mission_2c() -> None:
    """Sec. 4.3.9: go to the table; go to the fridge; go to the table and then the fridge."""
    curriculum = Curriculum(env=GRID5, kind="votes", seed=0)
    rng = random.Random(0)
    for task in ("F table", "F fridge", "F (table & F fridge)"):
        trainer = SimulatedTrainer(solve(parse(task), GRID5), seed=1)
        for _ in range(6):
            run_episode(curriculum, trainer, rng.choice(GRID5.cells), max_steps=30)
        result, _ = finish_lesson(curriculum, trainer, max_steps=30)
        assert result.done
        curriculum.end_round()
    assert parse("F (table & F fridge)") in curriculum.learned[-1]
    assert curriculum.round == 3
