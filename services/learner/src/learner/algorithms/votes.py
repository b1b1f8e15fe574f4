"""LING with evaluative feedback (Alg. 3-6, sec. 5.4.3): traced rewards and softmax votes.

Every executed action moves two traces per hypothesis: +1 if the hypothesis found the action
optimal, -1 otherwise, decayed by lambda_T (the trace used for approval) and lambda_F (for
disapproval). Feedback f adds f times the trace of ``delay`` steps ago (or of the steps a late
trainer's feedback is shared out over, each times its share) to each hypothesis' cumulative
reward r (lambda_T for f > 0, lambda_F for f < 0); votes are softmax(alpha r) and the
believed set is the hypotheses of *maximum* r (errata). Hypotheses within ``margin`` of it stay
plausible: with an erring trainer a few signals' worth is noise, and the finish signal restarts
the robot where plausible hypotheses differ before the best is taken.
Finish bookkeeping (Alg. 4-6): a hypothesis whose goal was achieved (its task accepted, not
rejected) between d and d + fd steps before the finish signal earns +1; one whose goal was
achieved that recently when the trainer gives feedback instead loses 1. Beyond the seed, an
answer to a question (``questions``) costs every reading it contradicts ``answer_weight``."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learner.algorithms.hypothesis_learner import TIE, HypothesisLearner


def softmax(x: np.ndarray) -> np.ndarray:
    z = np.exp(x - x.max())
    result: np.ndarray = z / z.sum()
    return result


@dataclass
class Votes(HypothesisLearner):
    alpha: float = 1.0  # sharpening of the votes
    trace_right: float = 0.0  # lambda_T
    trace_wrong: float = 0.0  # lambda_F
    finish_delay: int = 2  # fd
    margin: float = 4.0  # hypotheses within this of the best reward count as leaders
    # What a contradicting answer costs a reading: less than the margin, so that one wrong
    # answer does not end a reading that feedback backs, but any rival that agrees with the
    # answer takes its lead (docs/experiments.md, Questions: 3.5 against 2 and 5).
    answer_weight: float = 3.5
    reward: np.ndarray = field(init=False, repr=False)
    finished_for: np.ndarray = field(init=False, repr=False)  # steps since the task ended, or -1
    _traces: deque[tuple[np.ndarray, np.ndarray]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("trace_right", "trace_wrong"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1]")
        self.reward = np.zeros(len(self.formulas))
        self.finished_for = np.full(len(self.formulas), -1, dtype=np.int64)
        self._traces = deque(maxlen=self.memory)

    def weights(self) -> np.ndarray:
        return softmax(self.alpha * self.reward)

    def score(self) -> np.ndarray:
        return self.reward

    def leaders(self) -> np.ndarray:
        return np.flatnonzero(self.reward >= self.reward.max() - max(self.margin, TIE))

    def begin_episode(self, cell: tuple[int, int]) -> None:
        super().begin_episode(cell)
        self._traces.clear()
        self.finished_for[:] = -1

    def after_step(self, mask: np.ndarray) -> None:
        sign = np.where(mask, 1.0, -1.0)
        right, wrong = self._traces[-1] if self._traces else (0.0 * sign, 0.0 * sign)
        self._traces.append((self.trace_right * right + sign, self.trace_wrong * wrong + sign))
        # Alg. 4 (with the errata: it counts and returns ``finish``)
        running = self.finished_for > -1
        self.finished_for[running] += 1
        self.finished_for[~running & self.hypotheses.achieved()] = 0

    def _recently_finished(self, ago: int, after: int) -> np.ndarray:
        """The hypotheses whose goal was achieved ``after`` to ``finish_delay`` steps before
        the action ``ago`` steps back."""
        since = self.finished_for
        return (ago + after <= since) & (since <= ago + self.finish_delay)

    def credit(self, value: float, credits: Mapping[int, float]) -> None:
        # Alg. 6: feedback instead of finish. Only feedback about an action taken after the goal
        # was achieved counts (the seed's window would also punish the feedback about the very
        # action that achieved it, which every successful episode ends with).
        penalty = np.zeros(len(self.formulas))
        finished = np.zeros(len(self.formulas), dtype=bool)
        for ago, share in credits.items():
            recent = self._recently_finished(ago, after=1)
            penalty[recent] += share
            finished |= recent
            right, wrong = self._traces[-1 - ago]
            if value > 0:
                self.reward += share * value * right
            elif value < 0:
                self.reward += share * value * wrong
        self.reward -= penalty
        self.finished_for[finished] = 1

    def contradicted(self, readings: np.ndarray) -> None:
        self.reward[readings] -= self.answer_weight

    def before_finish(self) -> None:
        recent = self._recently_finished(self.delay, after=0)  # Alg. 5
        self.reward[recent] += 1.0
        self.finished_for[recent] = -1

    def config(self) -> dict[str, Any]:
        return {
            **super().config(),
            "alpha": self.alpha,
            "trace_right": self.trace_right,
            "trace_wrong": self.trace_wrong,
            "finish_delay": self.finish_delay,
            "margin": self.margin,
            "answer_weight": self.answer_weight,
        }

    def state(self) -> dict[str, Any]:
        return {
            **super().state(),
            "reward": self.reward.tolist(),
            "finished_for": self.finished_for.tolist(),
            # one list where the two traces agree (always when lambda_T = lambda_F, as in a
            # session): a checkpoint holds up to 16 steps of them
            "traces": [
                [r.tolist()] if np.array_equal(r, w) else [r.tolist(), w.tolist()]
                for r, w in self._traces
            ],
        }

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.reward = np.asarray(state["reward"], dtype=float)
        self.finished_for = np.asarray(state["finished_for"], dtype=np.int64)
        self._traces.clear()
        for traces in state["traces"]:
            right = np.asarray(traces[0], dtype=float)
            self._traces.append((right, np.asarray(traces[-1], dtype=float)))
