"""Q-learning (eq. 3.3): feedback is treated as the environment's reward.

Q(s, a) += alpha (f + gamma max_a' Q(s', a') - Q(s, a)) for the transition feedback is about,
with max Q = 0 beyond a terminal cell; actions epsilon-greedy, ties broken at random. Sec. 3.4.1
says greedy ("argmax, ties broken randomly"), but greedy from Q = 0 starves under improvement
feedback: staying put (STAY, or a move into a wall) first earns a sliver of advantage, the
greedy policy then stays for good, and the advantage of a deterministic policy's own action is
0, so no feedback ever moves it again. ``epsilon`` = 0 is the seed's wording.
Silence leaves Q unchanged; feedback 0 is a reward of 0 and does update.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from learner.algorithms.tabular import TabularLearner, epsilon_greedy


@dataclass
class QLearning(TabularLearner):
    alpha: float = 0.2
    gamma: float = 0.99
    epsilon: float = 0.1

    TABLES = ("q",)

    def policy_of(self, values: np.ndarray) -> np.ndarray:
        return epsilon_greedy(values, self.epsilon)

    def feedback(self, value: float) -> None:
        transition = self.transition()
        if transition is None:
            return
        state, action, nxt, cell = transition
        future = 0.0 if cell in self.env.terminals else float(self.row("q", nxt).max())
        q = self.row("q", state)
        q[action] += self.alpha * (value + self.gamma * future - q[action])

    def config(self) -> dict[str, Any]:
        return {
            **super().config(),
            "alpha": self.alpha,
            "gamma": self.gamma,
            "epsilon": self.epsilon,
        }
