"""Teaching with a simulated trainer: the episode loop that tests and experiments share.

An episode: the robot starts in a cell, the learner chooses, the grid moves it, the trainer
watches and maybe speaks, until the trainer's task ends or ``max_steps``. A lesson repeats
episodes until the learner's finish signal is final, starting each restart where the learner
asks (sec. 4.3.7).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from learner.algorithms.base import Finish, Learner
from ling.env import Cell
from ling_tools.trainers import SimulatedTrainer


@dataclass(frozen=True)
class Episode:
    perfect: bool  # every action was what an ideal trainer of the task wanted
    feedback: int  # signals the trainer gave
    steps: int


def run_episode(
    learner: Learner,
    trainer: SimulatedTrainer,
    start: Cell,
    max_steps: int,
    after_blame: Callable[[], None] | None = None,
) -> Episode:
    """One episode; ``after_blame`` is called after each blame the learner hears (a trainer
    who may then say the task again, Alg. 7)."""
    learner.begin_episode(start)
    trainer.start_episode(start)
    perfect, feedback, steps = True, 0, 0
    while steps < max_steps and not trainer.episode_ended:
        action = learner.choose()
        perfect &= trainer.correct(action)
        cell = learner.env.move(learner.cell, action)
        learner.observe(action, cell)
        said = trainer.react(action, cell)
        if said is not None:
            learner.feedback(said.value)
            feedback += 1
            if said.value < 0 and after_blame is not None:
                after_blame()
        steps += 1
    learner.end_episode()
    return Episode(perfect, feedback, steps)


def finish_lesson(
    learner: Learner,
    trainer: SimulatedTrainer,
    max_steps: int,
    max_episodes: int = 20,
    after_blame: Callable[[], None] | None = None,
) -> tuple[Finish, int]:
    """The finish signal, then the restarts the learner asks for; (result, feedback given)."""
    feedback = 0
    result = learner.finish()
    for _ in range(max_episodes):
        if result.done or result.restart is None:
            break
        feedback += run_episode(learner, trainer, result.restart, max_steps, after_blame).feedback
        result = learner.finish()
    return result, feedback
