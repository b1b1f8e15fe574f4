"""Teaching with a simulated trainer: the episode loop that tests and experiments share.

An episode: the robot starts in a cell, the learner chooses, the grid moves it, the trainer
watches and maybe speaks, until the trainer's task ends or ``max_steps``. A lesson repeats
episodes until the learner's finish signal is final, starting each restart where the learner
asks (sec. 4.3.7), and answering the questions it asks (``conclude``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from learner.algorithms.base import Finish, Learner
from learner.session import Status, TeachingSession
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
    """The finish signal, then the restarts and questions the learner asks for; (result,
    feedback given)."""
    feedback = 0

    def restart(cell: Cell) -> None:
        nonlocal feedback
        feedback += run_episode(learner, trainer, cell, max_steps, after_blame).feedback

    result, _ = conclude(learner, trainer, restart, max_episodes)
    return result, feedback


def conclude(
    learner: Learner, trainer: SimulatedTrainer, restart: Callable[[Cell], None], max_episodes: int
) -> tuple[Finish, int]:
    """The finish signal, answered until final: each question the trainer answers, each
    restart (at most ``max_episodes``) runs ``restart``; (result, questions asked)."""
    result, asked, restarts = learner.finish(), 0, 0
    while not result.done:
        if result.question is not None:
            learner.answer(trainer.answer(result.question))
            asked += 1
        elif result.restart is not None and restarts < max_episodes:
            restart(result.restart)
            restarts += 1
        else:
            break
        result = learner.finish()
    return result, asked


def settle(
    session: TeachingSession, trainer: SimulatedTrainer, restart: Callable[[Cell], None]
) -> None:
    """The finish signal to a teaching session, answered until it finished: each question by
    the trainer, each restart by ``restart`` (an episode from that cell)."""
    cell = session.finish()
    while session.status != Status.FINISHED:
        if session.question is not None:
            cell = session.answer(trainer.answer(session.question))
        else:
            assert cell is not None, f"session {session.task.session_id} is {session.status}"
            restart(cell)
            cell = session.finish()
