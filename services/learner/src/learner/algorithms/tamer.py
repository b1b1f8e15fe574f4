"""TAMER as in sec. 3.4.1: feedback is an exemplar of the trainer's reward for the last action.

R_H(s, a) += alpha f for the transition feedback is about; actions epsilon-greedy on R_H.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from learner.algorithms.tabular import TabularLearner, epsilon_greedy


@dataclass
class Tamer(TabularLearner):
    alpha: float = 0.2
    epsilon: float = 0.2

    TABLES = ("reward",)

    def policy_of(self, values: np.ndarray) -> np.ndarray:
        return epsilon_greedy(values, self.epsilon)

    def feedback(self, value: float) -> None:
        transition = self.transition()
        if transition is not None:
            state, action, _, _ = transition
            self.row("reward", state)[action] += self.alpha * value

    def config(self) -> dict[str, Any]:
        return {**super().config(), "alpha": self.alpha, "epsilon": self.epsilon}
