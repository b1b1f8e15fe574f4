"""Curricula (Alg. 2's outer loop, sec. 4.2): rounds of learning, each building on the last.

Round i learns from H_i = tau(K_i) plus any candidates the round is given (from translation and
knowledge, sec. 5.4.3); what it learned, L_i, joins the known formulas: K_{i+1} = K_i U L_i.
The curriculum is itself a learner and hands every step to the learner of its current round.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Self

from learner.algorithms.base import Finish, Learner
from learner.algorithms.hypothesis_learner import HypothesisLearner
from learner.algorithms.strikes import Strikes
from learner.algorithms.votes import Votes
from ling.env import Action, Cell, Environment
from ling.gltl.formula import Formula, to_infix
from ling.gltl.parser import parse
from ling.gltl.templates import basic_knowledge, hypotheses

KINDS: dict[str, type[HypothesisLearner]] = {"strikes": Strikes, "votes": Votes}


@dataclass
class Curriculum(Learner):
    kind: str = "votes"
    options: dict[str, Any] = field(default_factory=dict)  # the round learner's parameters
    known: list[Formula] = field(default_factory=list)  # K_i; the propositions when empty
    round: int = field(init=False, default=0)
    learned: list[list[Formula]] = field(init=False, default_factory=list)  # L_0, L_1, ...
    current: HypothesisLearner = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.kind not in KINDS:
            raise ValueError(f"unknown learner kind {self.kind!r}: one of {sorted(KINDS)}")
        if not self.known:
            self.known = basic_knowledge(self.env.propositions)
        self.current = self._round_learner(())

    def _round_learner(self, candidates: Sequence[Formula]) -> HypothesisLearner:
        formulas = list(dict.fromkeys([*candidates, *hypotheses(self.known)]))
        seed = self.seed * 1_000 + self.round
        return KINDS[self.kind](env=self.env, formulas=formulas, seed=seed, **self.options)

    def next_round(self, candidates: Sequence[Formula] = ()) -> None:
        """K_{i+1} = K_i U L_i; the next round's hypotheses are tau(K_{i+1}) and ``candidates``."""
        if self.learned and len(self.learned) == self.round + 1:
            self.known = list(dict.fromkeys([*self.known, *self.learned[-1]]))
        self.round += 1
        self.current = self._round_learner(candidates)

    def end_round(self) -> None:
        self.next_round()

    def begin_episode(self, cell: Cell) -> None:
        self.cell = cell
        self.current.begin_episode(cell)

    def choose(self) -> Action:
        return self.current.choose()

    def observe(self, action: Action, cell: Cell) -> None:
        self.cell = cell
        self.current.observe(action, cell)

    def feedback(self, value: float) -> None:
        self.current.feedback(value)

    def end_episode(self) -> None:
        self.current.end_episode()

    def finish(self) -> Finish:
        result = self.current.finish()
        if result.done:
            del self.learned[self.round :]
            self.learned.append(list(result.learned))
        return result

    def answer(self, yes: bool) -> None:
        self.current.answer(yes)

    def config(self) -> dict[str, Any]:
        return {
            **super().config(),
            "kind": self.kind,
            "options": self.options,
            "known": [to_infix(f) for f in self.known],
        }

    @classmethod
    def from_config(cls, env: Environment, config: dict[str, Any]) -> Self:
        config = {**config, "known": [parse(t) for t in config["known"]]}
        return cls(env=env, **config)

    def state(self) -> dict[str, Any]:
        return {
            **super().state(),
            "round": self.round,
            "learned": [[to_infix(f) for f in fs] for fs in self.learned],
            "current": json.loads(self.current.to_bytes()),
        }

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.round = state["round"]
        self.learned = [[parse(t) for t in fs] for fs in state["learned"]]
        self.current = KINDS[self.kind].from_bytes(json.dumps(state["current"]).encode())
