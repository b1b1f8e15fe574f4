"""What the tabular reward learners (COACH, TAMER, Q-learning) share: states and tables.

The state is the cell, or for the temporal tasks of ch. 4 the cell plus the order in which the
landmarks (the environment's propositions) were first visited in this episode (sec. 4.3.5:
"1: charger, 2: table"). Tables map a state to one value per action and grow as states are met.
Feedback is about the transition ``delay`` steps back (real-time COACH's d).
"""

from __future__ import annotations

from abc import abstractmethod
from collections import deque
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from learner.algorithms.base import Learner, cell_of
from ling.env import ACTIONS, Action, Cell

State = tuple[Cell, tuple[str, ...]]


@dataclass
class TabularLearner(Learner):
    landmarks: bool = False  # augment the state with the order of visited landmarks
    delay: int = 0
    visited: list[str] = field(init=False, default_factory=list)
    tables: dict[str, dict[State, np.ndarray]] = field(init=False, repr=False)
    # transitions (state, action, next state, next cell), the newest last
    _history: deque[tuple[State, int, State, Cell]] = field(init=False, repr=False)

    TABLES: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.delay < 0:
            raise ValueError(f"delay must be >= 0, not {self.delay}")
        self.tables = {name: {} for name in self.TABLES}
        self._history = deque(maxlen=self.delay + 1)

    @property
    def state_key(self) -> State:
        return (self.cell, tuple(self.visited) if self.landmarks else ())

    def row(self, table: str, state: State | None = None) -> np.ndarray:
        rows = self.tables[table]
        key = self.state_key if state is None else state
        if key not in rows:
            rows[key] = np.zeros(len(ACTIONS))
        return rows[key]

    def begin_episode(self, cell: Cell) -> None:
        self.env.check_cell(cell)
        self.cell, self.visited = cell, []
        self._visit(cell)
        self._history.clear()

    def _visit(self, cell: Cell) -> None:
        for p in sorted(self.env.label(cell)):
            if p not in self.visited:
                self.visited.append(p)

    def observe(self, action: Action, cell: Cell) -> None:
        before = self.state_key
        self.cell = cell
        self._visit(cell)
        self._history.append((before, int(action), self.state_key, cell))
        self.after_step()

    def after_step(self) -> None:
        """Called after every observed transition."""

    def transition(self) -> tuple[State, int, State, Cell] | None:
        """The transition feedback is about now, if any."""
        return self._history[-1 - self.delay] if len(self._history) > self.delay else None

    def end_round(self) -> None:
        self.tables = {name: {} for name in self.TABLES}

    @abstractmethod
    def policy_of(self, values: np.ndarray) -> np.ndarray:
        """Action probabilities from rows of the first table, ``(..., actions)`` either way."""

    def policy(self, state: State | None = None) -> np.ndarray:
        """The probability of each action in ``state`` (default: the current state)."""
        return self.policy_of(self.row(self.TABLES[0], state))

    def policy_matrix(self, states: list[State]) -> np.ndarray:
        """``(states, actions)``: the policy in many states at once (for simulated trainers)."""
        rows, zero = self.tables[self.TABLES[0]], np.zeros(len(ACTIONS))
        return self.policy_of(np.stack([rows.get(s, zero) for s in states]))

    def choose(self) -> Action:
        weights = self.policy().tolist()
        return ACTIONS[self.rng.choices(range(len(ACTIONS)), weights=weights)[0]]

    # --- checkpoints --------------------------------------------------------------------------

    def config(self) -> dict[str, Any]:
        return {**super().config(), "landmarks": self.landmarks, "delay": self.delay}

    def state(self) -> dict[str, Any]:
        return {
            **super().state(),
            "visited": self.visited,
            "tables": {
                name: [[key_out(k), v.tolist()] for k, v in rows.items()]
                for name, rows in self.tables.items()
            },
            "history": [[key_out(s), a, key_out(n), list(c)] for s, a, n, c in self._history],
        }

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.visited = list(state["visited"])
        self.tables = {
            name: {key_in(k): np.asarray(v) for k, v in rows}
            for name, rows in state["tables"].items()
        }
        self._history.clear()
        self._history.extend(
            (key_in(s), a, key_in(n), cell_of(c)) for s, a, n, c in state["history"]
        )


def key_out(key: State) -> list[Any]:
    return [list(key[0]), list(key[1])]


def key_in(value: list[Any]) -> State:
    return (cell_of(value[0]), tuple(value[1]))


def epsilon_greedy(values: np.ndarray, epsilon: float) -> np.ndarray:
    """Greedy with probability 1 - epsilon, else any action alike, as a distribution."""
    result: np.ndarray = epsilon / values.shape[-1] + (1.0 - epsilon) * uniform_over_best(values)
    return result


def uniform_over_best(values: np.ndarray) -> np.ndarray:
    """Greedy with ties broken at random, as a distribution (over the last axis)."""
    best = values >= values.max(axis=-1, keepdims=True) - 1e-12
    result: np.ndarray = best / best.sum(axis=-1, keepdims=True)
    return result
