"""Simulated trainers (sec. 4.3.5, 4.3.9, 3.4): ideal, erring, sparse, delayed, and finishing.

A trainer knows its target task's solution and judges each action from the target's nominal
spec state: +1 if the action is optimal there, -1 otherwise. With probability ``theta`` the
judgement is flipped (0.327 was measured on people, sec. 4.3.9); with probability ``1 - rho`` it
says nothing, which is silence, not 0; with ``delay`` d it speaks about the action d steps back.
It asks to end an episode when the target task has ended, and signals *finish* after
``perfect_to_finish`` perfect episodes in a row (sec. 4.3.5: three). Asked a question about a
place (``learner.algorithms.questions``), it answers as its target would, wrong with
probability ``answer_error``.
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass, field

from learner.algorithms.questions import Question
from ling.env import Action, Cell
from ling.gltl.solve import Solution


@dataclass(frozen=True)
class Feedback:
    value: float  # +1 approve, -1 disapprove
    step: int  # index in the episode of the action it is about


@dataclass
class SimulatedTrainer:
    target: Solution
    theta: float = 0.0
    rho: float = 1.0
    delay: int = 0
    perfect_to_finish: int = 3
    seed: int = 0
    answer_error: float = 0.0
    _rng: random.Random = field(init=False, repr=False)
    # answers draw apart, so that a learner that asks meets the same feedback noise as one
    # that does not
    _answer_rng: random.Random = field(init=False, repr=False)
    _cell: Cell = field(init=False, default=(0, 0))
    _state: int = field(init=False, default=0)
    _step: int = field(init=False, default=0)
    _perfect: bool = field(init=False, default=True)
    _streak: int = field(init=False, default=0)
    _pending: deque[Feedback] = field(init=False, default_factory=deque)

    def __post_init__(self) -> None:
        for name in ("theta", "rho", "answer_error"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} {getattr(self, name)} must lie in [0, 1]")
        if self.delay < 0 or self.perfect_to_finish < 1:
            raise ValueError("delay must be >= 0 and perfect_to_finish >= 1")
        self._rng = random.Random(self.seed)
        self._answer_rng = random.Random(f"answers {self.seed}")

    def start_episode(self, cell: Cell) -> None:
        self._cell, self._state = cell, self.target.start(cell)
        self._step, self._perfect = 0, True
        self._pending.clear()

    def correct(self, action: Action) -> bool:
        """What an ideal trainer thinks of ``action`` now."""
        return action in self.target.actions(self._cell, self._state)

    def react(self, action: Action, new_cell: Cell) -> Feedback | None:
        """Watch the robot take ``action`` and arrive in ``new_cell``; maybe say something."""
        right = self.correct(action)
        self._perfect &= right
        if self._rng.random() < self.rho:
            said = right if self._rng.random() >= self.theta else not right
            self._pending.append(Feedback(1.0 if said else -1.0, self._step))
        self._step += 1
        self._cell, self._state = new_cell, self.target.progress(self._state, new_cell)
        if self._pending and self._pending[0].step <= self._step - 1 - self.delay:
            return self._pending.popleft()
        return None

    def answer(self, question: Question) -> bool:
        """Yes or no to a question about a place, as the target task says."""
        right = question.holds(self.target.formula)
        return right if self._answer_rng.random() >= self.answer_error else not right

    @property
    def episode_ended(self) -> bool:
        """The target task was accepted or rejected: the trainer would restart the robot."""
        return self.target.ended(self._state)

    def end_episode(self) -> None:
        self._streak = self._streak + 1 if self._perfect and self._step else 0

    @property
    def wants_finish(self) -> bool:
        return self._streak >= self.perfect_to_finish
