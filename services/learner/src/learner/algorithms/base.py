"""The one interface every learner offers, so that sessions and experiments drive them alike.

A step is: ``choose()`` an action, the robot executes it, ``observe(action, cell)``; feedback
may arrive between steps through ``feedback(value)``. Silence is simply no call: it is not 0,
which is a value (COACH and Q-learning give it a meaning). ``end_episode()`` when the robot is
picked up, ``finish()`` on the trainer's finish signal, ``end_round()`` when the curriculum moves
to its next task. ``to_bytes()`` / ``from_bytes()`` checkpoint the whole learner as JSON (never
pickle: checkpoints live in a shared store), so that a session resumes exactly.
"""

from __future__ import annotations

import json
import random
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Self

from learner.algorithms.questions import Question
from ling.env import Action, Cell, Environment, from_dict, to_dict
from ling.gltl.formula import Formula, to_infix


@dataclass(frozen=True)
class Finish:
    """What a finish signal led to."""

    done: bool  # the task is learned (or given up); ``learned`` holds the result
    learned: tuple[Formula, ...] = ()
    restart: Cell | None = None  # not done: start again here, where hypotheses disagree most
    question: Question | None = None  # not done: answer this (``answer``), then finish again


@dataclass
class Learner(ABC):
    env: Environment
    seed: int = 0
    rng: random.Random = field(init=False, repr=False)
    cell: Cell = field(init=False, default=(0, 0))
    # id of a formula sequence -> it and its texts (``texts``)
    _texts: dict[int, tuple[Sequence[Formula], list[str]]] = field(
        init=False, default_factory=dict, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)

    @abstractmethod
    def begin_episode(self, cell: Cell) -> None:
        """The robot is (put) in ``cell``: a new episode starts."""

    @abstractmethod
    def choose(self) -> Action:
        """The action to take now."""

    @abstractmethod
    def observe(self, action: Action, cell: Cell) -> None:
        """``action`` was executed and the robot arrived in ``cell``."""

    @abstractmethod
    def feedback(self, value: float) -> None:
        """The trainer's evaluation of the recent behaviour (+1 good, -1 bad, any number)."""

    def end_episode(self) -> None:
        """The episode is over (task ended or robot picked up)."""

    def finish(self) -> Finish:
        """The trainer's finish signal."""
        return Finish(done=True)

    def answer(self, yes: bool) -> None:
        """The trainer's yes or no to the question the last finish signal asked."""
        raise ValueError(f"{type(self).__name__} asks no questions")

    def end_round(self) -> None:
        """The next task of a curriculum begins."""

    # --- checkpoints ----------------------------------------------------------------------

    def config(self) -> dict[str, Any]:
        """Constructor arguments besides ``env``, JSON-able."""
        return {"seed": self.seed}

    def state(self) -> dict[str, Any]:
        """Everything that changes while learning, JSON-able."""
        version, internal, gauss = self.rng.getstate()
        return {"cell": list(self.cell), "rng": [version, list(internal), gauss]}

    def load_state(self, state: dict[str, Any]) -> None:
        self.cell = cell_of(state["cell"])
        version, internal, gauss = state["rng"]
        self.rng.setstate((version, tuple(internal), gauss))

    @classmethod
    def from_config(cls, env: Environment, config: dict[str, Any]) -> Self:
        return cls(env=env, **config)

    def texts(self, formulas: Sequence[Formula]) -> list[str]:
        """The infix text of each formula of ``formulas``, remembered for that sequence (a
        learner replaces its sequences, never changes one in place): every checkpoint writes
        them, and printing a hundred formulas is a fifth of a checkpoint's time."""
        remembered = self._texts.get(id(formulas))
        if remembered is None or remembered[0] is not formulas:
            if len(self._texts) > 8:  # sequences replaced since: forget them
                self._texts.clear()
            remembered = (formulas, [to_infix(f) for f in formulas])
            self._texts[id(formulas)] = remembered
        return remembered[1]

    def to_json(self) -> dict[str, Any]:
        """The whole learner, JSON-able (what ``to_bytes`` encodes)."""
        return {
            "kind": type(self).__name__,
            "env": to_dict(self.env),
            "config": self.config(),
            "state": self.state(),
        }

    def to_bytes(self) -> bytes:
        return json.dumps(self.to_json(), separators=(",", ":")).encode()

    @classmethod
    def from_bytes(cls, data: bytes) -> Self:
        """Rebuild a learner from ``to_bytes()``."""
        return cls.from_json(json.loads(data))

    @classmethod
    def from_json(cls, decoded: dict[str, Any]) -> Self:
        """Rebuild a learner from ``to_json()``."""
        if decoded.get("kind") != cls.__name__:
            raise ValueError(f"checkpoint of a {decoded.get('kind')!r}, not of a {cls.__name__}")
        learner = cls.from_config(from_dict(decoded["env"]), decoded["config"])
        learner.load_state(decoded["state"])
        return learner


def cell_of(value: Any) -> Cell:
    return (int(value[0]), int(value[1]))
