"""The GLTL algorithm's LEARNTASK (Alg. 2, sec. 4.2): hypotheses collect strikes.

Each feedback signal gives a strike to every hypothesis that disagrees with it: approval of an
action the hypothesis finds suboptimal, or disapproval of one it finds optimal. Neutral feedback
(0) gives none. The believed set L is the hypotheses with the fewest strikes; training mode acts
to split L in half by count.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learner.algorithms.hypothesis_learner import HypothesisLearner


@dataclass
class Strikes(HypothesisLearner):
    strikes: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        self.strikes = np.zeros(len(self.formulas), dtype=np.int64)

    def weights(self) -> np.ndarray:
        weights: np.ndarray = (self.strikes == self.strikes.min()).astype(float)
        return weights

    def score(self) -> np.ndarray:
        return -self.strikes.astype(float)

    def leaders(self) -> np.ndarray:
        return np.flatnonzero(self.strikes == self.strikes.min())

    def credit(self, value: float, credits: Mapping[int, float]) -> None:
        # a strike is whole: it goes to the likeliest action judged (of equals, one at random)
        likeliest = max(credits.values())
        mask = self.mask(self.rng.choice(sorted(a for a, s in credits.items() if s == likeliest)))
        if value > 0:
            self.strikes += ~mask
        elif value < 0:
            self.strikes += mask

    def contradicted(self, readings: np.ndarray) -> None:
        self.strikes += readings

    def state(self) -> dict[str, Any]:
        return {**super().state(), "strikes": self.strikes.tolist()}

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.strikes = np.asarray(state["strikes"], dtype=np.int64)
