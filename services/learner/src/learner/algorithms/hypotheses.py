"""A set of hypothesis formulas tracked together along the robot's trajectory.

All hypotheses' optimal-action masks are stacked into one array over a global state axis (each
hypothesis owns a block of spec states, plus one shared "accepted" and one shared "rejected"
column), so the masks of every hypothesis at the current cell, and their progression into the
next cell, are single numpy gathers: a decision costs microseconds even with 1,000 hypotheses.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from learner.algorithms.questions import Question
from ling.env import ACTIONS, Action, Cell, Environment
from ling.gltl.formula import Formula
from ling.gltl.solve import Solution, solve

#: In training mode, an action must leave at least this share of the vote on each side of the
#: split to be worth taking for its information; otherwise the best hypothesis acts.
SPLIT_FLOOR = 0.05


class HypothesisSet:
    """Formulas solved in one environment, with each one's nominal spec state."""

    def __init__(self, formulas: Sequence[Formula], env: Environment) -> None:
        if not formulas:
            raise ValueError("a hypothesis set needs at least one formula")
        self.env = env
        self.formulas: tuple[Formula, ...] = tuple(formulas)
        self.solutions: tuple[Solution, ...] = tuple(solve(f, env) for f in formulas)
        sizes = [s.automaton.n_states for s in self.solutions]
        self.offsets = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.intp)
        total = int(sum(sizes))
        self.accepted, self.rejected = total, total + 1
        cells = len(env.cells)
        optimal = np.zeros((len(ACTIONS), cells, total + 2), dtype=bool)
        optimal[:, :, self.accepted] = True  # once accepted every action is fine
        nominal = np.empty((len(env.labels), total + 2), dtype=np.intp)
        nominal[:, self.accepted], nominal[:, self.rejected] = self.accepted, self.rejected
        starts = np.empty((len(env.labels), len(sizes)), dtype=np.intp)
        for h, (solution, offset) in enumerate(zip(self.solutions, self.offsets, strict=True)):
            automaton, n = solution.automaton, solution.automaton.n_states
            optimal[:, :, offset : offset + n] = solution.optimal
            local = automaton.nominal  # (labels, n), indices into n states + accept + reject
            nominal[:, offset : offset + n] = self._globalize(local, offset, n)
            starts[:, h] = self._globalize(local[:, :1], offset, n)[:, 0]
        self._optimal = optimal
        self._nominal = nominal
        self._starts = starts
        self.states = np.full(len(sizes), self.rejected, dtype=np.intp)
        self.cell: Cell = (0, 0)
        self._answers: dict[Question, np.ndarray] = {}  # -1: not read yet, else 0 or 1

    def _globalize(self, local: np.ndarray, offset: int, n: int) -> np.ndarray:
        out = local + offset
        out[local == n] = self.accepted
        out[local == n + 1] = self.rejected
        return out

    def __len__(self) -> int:
        return len(self.formulas)

    def begin(self, cell: Cell) -> None:
        """A new episode from ``cell`` (every hypothesis reads the cell's label)."""
        self.cell = cell
        self.states = self._starts[self.env.label_index[self.env.index(cell)]].copy()

    def optimal(self) -> np.ndarray:
        """``(actions, hypotheses)`` bool: which actions each hypothesis finds optimal now."""
        return self._optimal[:, self.env.index(self.cell), self.states]

    def move(self, action: Action) -> None:
        """The robot took ``action``; every hypothesis progresses into the cell it reached."""
        self.enter(self.env.move(self.cell, action))

    def enter(self, cell: Cell) -> None:
        """Every hypothesis progresses into ``cell`` (read its label)."""
        self.cell = cell
        self.states = self._nominal[self.env.label_index[self.env.index(cell)], self.states]

    def replay(self, trajectory: Sequence[Cell]) -> None:
        """Begin at the trajectory's first cell and enter the others in turn."""
        self.begin(trajectory[0])
        for cell in trajectory[1:]:
            self.enter(cell)

    def ended(self) -> np.ndarray:
        """``(hypotheses,)`` bool: whose task has been accepted or rejected."""
        return self.states >= self.accepted

    def achieved(self) -> np.ndarray:
        """``(hypotheses,)`` bool: whose task has been accepted (its goal achieved)."""
        achieved: np.ndarray = self.states == self.accepted
        return achieved

    def set_states(self, cell: Cell, states: Sequence[int]) -> None:
        """Restore a checkpointed position."""
        self.cell = cell
        self.states = np.asarray(states, dtype=np.intp)

    def answers(self, question: Question, among: np.ndarray | None = None) -> np.ndarray:
        """``(hypotheses,)`` bool, or of those ``among`` only: which answer ``question`` with
        yes. Read from the formulas once each, when first asked (a finish over 250 readings
        asks 30 questions of its leaders only)."""
        known = self._answers.setdefault(question, np.full(len(self), -1, dtype=np.int8))
        among = np.arange(len(self)) if among is None else among
        for i in among[known[among] < 0]:
            known[i] = question.holds(self.formulas[i])
        yes: np.ndarray = known[among] == 1
        return yes

    def acting_otherwise(self, anchor: int, horizon: int | None = None) -> np.ndarray:
        """``(hypotheses,)`` bool: those under which the ``anchor``'s behaviour is wrong
        somewhere. From every start cell the anchor acts (its first optimal action) for
        ``horizon`` steps or until its task ends, where it stops; a hypothesis whose task is
        still open and possible, and that finds one of the anchor's optimal actions on the
        way, or stopping where the anchor's task ended, suboptimal acts otherwise (a trainer of
        it would blame that). The anchor's own trajectories, because those are what a robot
        that learned it would do (sec. 4.3.7 scores similarity on them too). A (cell, states)
        met before, from this start or another, goes on as it went then: its rollout stops.
        """
        horizon = horizon or 2 * (self.env.width + self.env.height)
        otherwise = np.zeros(len(self), dtype=bool)
        seen: set[tuple[int, bytes]] = set()
        for cell in self.env.cells:
            c = self.env.index(cell)
            states = self._starts[self.env.label_index[c]]
            for _ in range(horizon):
                if (c, states.tobytes()) in seen:
                    break
                seen.add((c, states.tobytes()))
                optimal = self._optimal[:, c, states]  # (actions, hypotheses)
                judging = (states < self.accepted) & optimal.any(axis=0)  # open and possible
                if states[anchor] == self.accepted:  # done: the robot stays
                    otherwise |= judging & ~optimal[ACTIONS.index(Action.STAY)]
                    break
                mine = optimal[:, anchor]
                if states[anchor] == self.rejected or not mine.any():
                    break
                otherwise |= judging & ~optimal[mine].all(axis=0)
                c = int(self.env.successor[int(np.flatnonzero(mine)[0]), c])
                states = self._nominal[self.env.label_index[c], states]
        return otherwise

    def distinguishing_cell(
        self, members: Sequence[int] | np.ndarray, anchor: int, horizon: int | None = None
    ) -> tuple[Cell, int]:
        """The start cell from which the given hypotheses are told apart best (sec. 4.3.7).

        From each cell, rolls out the vote-splitting policy over ``members`` (equal weights,
        first action on ties) for ``horizon`` steps and counts the steps whose action some but not
        all members find optimal: feedback there separates them. The rollout ends when the
        ``anchor`` hypothesis (the best so far) finishes its task, since a trainer of it would
        end the episode there too. Cells where some member's task is decided on arrival are
        tried last: a trainer whose task is decided there gives no feedback at all. Returns the
        best cell and its count; a count of 0 everywhere means no trajectory can tell them
        apart.
        """
        members_idx = np.asarray(members, dtype=np.intp)
        position = int(np.flatnonzero(members_idx == anchor)[0])
        horizon = horizon or 2 * (self.env.width + self.env.height)
        best, best_score = self.env.cells[0], (-1, -1)
        for cell in self.env.cells:
            c = self.env.index(cell)
            states = self._starts[self.env.label_index[c], members_idx]
            open_on_arrival = int(not (states >= self.accepted).any())
            score = 0
            for _ in range(horizon):
                if states[position] >= self.accepted:
                    break
                optimal = self._optimal[:, c, states]  # (actions, members)
                share = optimal.mean(axis=1)
                a = int(np.argmin(np.abs(share - 0.5)))
                if abs(share[a] - 0.5) < 0.5 - SPLIT_FLOOR:
                    score += 1
                elif optimal[:, position].any():  # nothing divides: the anchor acts, as learners do
                    a = int(np.flatnonzero(optimal[:, position])[0])
                c = int(self.env.successor[a, c])
                states = self._nominal[self.env.label_index[c], states]
            if (open_on_arrival, score) > best_score:
                best, best_score = cell, (open_on_arrival, score)
        if best_score[0] == 0:  # every start decides some member: fall back to any cell
            best_score = (0, best_score[1])
        return best, best_score[1]
