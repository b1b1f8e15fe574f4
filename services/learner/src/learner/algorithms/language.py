"""LING with natural-language feedback (Alg. 7, sec. 5.4.3).

Evaluative feedback works as in ``votes``. An instruction ("go back to the fridge") comes
translated into its top q formulas (the caller asks the translator, which also says whether an
utterance is an instruction at all); those that are sub-formulas of the session's
candidate pool (the p + k formulas from translator and knowledge: the *sub-tree filter*) count.
A counted formula among the believed set has its reward raised by the discount theta (the seed's
(1 + theta) r, taken as r + theta |r| so that it is a raise for any sign of r); a counted formula
that is not a hypothesis yet joins with reward theta, as in the seed. One departure: a counted
hypothesis outside the believed set gains theta, where the seed sets its reward to theta. The
seed's reset revives a formula that feedback has rejected whenever a mistranslation names it:
in the demo, "go to the window without touching the oven" said again as an instruction kept
bringing back its mistranslation ``F oven U window``, which was then learned.

A second departure: each named formula's raise is weighted by its translation's probability
relative to the likeliest named one (1 for that one: the seed's raise), when the translator
gives probabilities. The seed raises all top q alike, and a leader's raise compounds: in the
demo's patrol round ("go between the window and the fridge") the third translation,
``G F (fridge & F window)`` at probability 0.004 against 0.56 for the right order, led early,
and 44 instructions multiplied its lead to 1e7, which feedback never overturned.
``bench/instructions.py`` replays the demo's rounds under both rules; docs/benchmarks.md
(Instructions in a teaching session) has the figures.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learner.algorithms.hypotheses import HypothesisSet
from learner.algorithms.votes import Votes
from ling.gltl.formula import Formula, is_temporal, subformulas
from ling.gltl.parser import parse


def subtree_filter(candidates: Sequence[Formula]) -> frozenset[Formula]:
    """The temporal sub-formulas of the candidate pool: what language feedback may name."""
    return frozenset(s for c in candidates for s in subformulas(c) if is_temporal(s))


@dataclass
class Language(Votes):
    candidates: list[Formula] = field(default_factory=list)
    discount: float = 0.5  # theta of Alg. 7
    filter: frozenset[Formula] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        self.filter = subtree_filter(self.candidates)

    def instruct(
        self, translations: Sequence[Formula], log_probabilities: Sequence[float] | None = None
    ) -> list[Formula]:
        """Take an instruction's top q translations, best first, and their log-probabilities
        if known (else all alike, as the seed); returns those that passed the filter."""
        self.answered = True  # an instruction is the trainer's answer too
        scores = [0.0] * len(translations) if log_probabilities is None else log_probabilities
        likeliest: dict[Formula, float] = {}
        for formula, score in zip(translations, scores, strict=True):
            if formula in self.filter:
                likeliest[formula] = max(score, likeliest.get(formula, -math.inf))
        named = list(likeliest)
        best = max(likeliest.values(), default=0.0)
        leaders = set(self.leaders().tolist())
        index = {f: i for i, f in enumerate(self.formulas)}
        new = [f for f in named if f not in index]
        if new:
            self._add(new)
            index = {f: i for i, f in enumerate(self.formulas)}
        for formula in named:
            i, raise_ = index[formula], self.discount * math.exp(likeliest[formula] - best)
            if i in leaders:
                self.reward[i] += raise_ * abs(self.reward[i])
            elif formula in new:
                self.reward[i] = raise_
            else:
                self.reward[i] += raise_
        return named

    def _add(self, formulas: list[Formula]) -> None:
        """Grow the hypothesis set; the newcomers replay the episode so far."""
        k = len(formulas)
        self.formulas = [*self.formulas, *formulas]
        self.hypotheses = HypothesisSet(self.formulas, self.env)
        self.hypotheses.replay(self.trajectory)
        self.reward = np.concatenate((self.reward, np.zeros(k)))
        self.finished_for = np.concatenate((self.finished_for, np.full(k, -1, dtype=np.int64)))
        self._masks = deque(
            (np.concatenate((m, np.zeros(k, bool))) for m in self._masks), maxlen=self._masks.maxlen
        )
        self._traces = deque(
            (
                (np.concatenate((r, np.zeros(k))), np.concatenate((w, np.zeros(k))))
                for r, w in self._traces
            ),
            maxlen=self._traces.maxlen,
        )

    def config(self) -> dict[str, Any]:
        return {
            **super().config(),
            "candidates": self.texts(self.candidates),
            "discount": self.discount,
        }

    @classmethod
    def from_config(cls, env: Any, config: dict[str, Any]) -> Language:
        config = {**config, "candidates": [parse(t) for t in config["candidates"]]}
        return super().from_config(env, config)
