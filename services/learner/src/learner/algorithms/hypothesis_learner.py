"""What the hypothesis-eliminating learners (Alg. 2, 3, 7) share: acting on a set of formulas.

Training mode takes the action whose supporters hold closest to half the weight (Alg. 2 over
counts, Alg. 3 over vote mass: the errata in docs/design.md), unless no action divides the
vote (when all but a sliver agree, every action is as far from half); execution mode, and
training mode where nothing divides, follows the best hypothesis. Beyond the seed (issue 22):
a move the grid blocks is never taken (it is a STAY that looks broken), and after a split the
trainer left unanswered the next step makes progress on the leading reading (of the best
weighted, the one proposed first: knowledge's, then the translator's). Else a robot told "go
to the window then go to the fridge" and given no feedback stays in its corner for good:
staying splits its 115 readings best, and asks the same again. On the finish signal, if more
than ``finish_at`` leaders remain, the learner asks to restart where the best of them and its
strongest rival that a trajectory can tell apart disagree (sec. 4.3.7), splitting the vote
between those two until the next finish signal, at most ``max_restarts`` times; then it returns
at most two leaders (Alg. 2 draws them at random; we take the best-scored, then the simplest,
see ``pick``). Before any of that, beyond the seed, while two leaders or more answer a question
about a place differently (``questions``), the finish signal is answered with the question that
splits their vote most evenly (the most a yes or no can tell), at most ``max_questions`` per
round; a yes or no (``answer``) judges every reading at once, and a
finish signal or a new episode instead of one declines it.

Feedback is about the action ``delay`` steps back (real-time COACH's d, sec. 3.3.1), or, when the
caller knows better (``learner.reaction``: a person's late judgement), shared out over any of the
last ``window`` + 1 actions.
"""

from __future__ import annotations

import base64
from abc import abstractmethod
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from learner.algorithms.base import Finish, Learner, cell_of
from learner.algorithms.hypotheses import SPLIT_FLOOR, HypothesisSet
from learner.algorithms.questions import Question, questions
from ling.env import ACTIONS, Action, Cell, Environment
from ling.gltl.formula import Formula, size
from ling.gltl.parser import parse

TIE = 1e-12


@dataclass
class HypothesisLearner(Learner):
    formulas: list[Formula] = field(default_factory=list)
    training: bool = True
    delay: int = 0
    window: int = 0  # feedback may also be about any of the last window + 1 actions
    finish_at: int = 2
    max_restarts: int = 10
    max_questions: int = 3
    restarts: int = field(init=False, default=0)
    question: Question | None = field(init=False, default=None)  # asked, not answered yet
    questions_asked: list[Question] = field(init=False, default_factory=list)
    # After a restart, the vote is split among the leaders that asked for it only.
    focus: list[int] = field(init=False, default_factory=list)
    trajectory: list[Cell] = field(init=False, default_factory=list)
    answered: bool = field(init=False, default=True)  # feedback since the last action
    asked: bool = field(init=False, default=False)  # the last action was a split
    hypotheses: HypothesisSet = field(init=False, repr=False)
    _masks: deque[np.ndarray] = field(init=False, repr=False)
    # acting_otherwise of each anchor asked about, for the hypothesis set it was computed on
    _otherwise: tuple[HypothesisSet, dict[int, np.ndarray]] | None = field(
        init=False, default=None, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.delay < 0 or self.window < 0:
            raise ValueError(f"delay ({self.delay}) and window ({self.window}) must be >= 0")
        self.hypotheses = HypothesisSet(self.formulas, self.env)
        self._masks = deque(maxlen=self.memory)

    # --- subclass hooks ---------------------------------------------------------------------

    @abstractmethod
    def weights(self) -> np.ndarray:
        """Non-negative weight of each hypothesis in the vote."""

    @abstractmethod
    def leaders(self) -> np.ndarray:
        """Indices of the hypotheses still plausible."""

    @abstractmethod
    def score(self) -> np.ndarray:
        """How well each hypothesis explains the feedback so far (higher is better)."""

    @abstractmethod
    def credit(self, value: float, credits: Mapping[int, float]) -> None:
        """Feedback ``value`` shared out over past actions: steps ago (0: the latest, each
        remembered) -> share."""

    def after_step(self, mask: np.ndarray) -> None:
        """Called after every executed action with its agreement mask."""

    def before_finish(self) -> None:
        """Called on the finish signal before the leaders are read."""

    @abstractmethod
    def contradicted(self, readings: np.ndarray) -> None:
        """The trainer's answer to a question contradicts the ``readings`` (bool mask)."""

    # --- the interface ----------------------------------------------------------------------

    def begin_episode(self, cell: Cell) -> None:
        self.env.check_cell(cell)
        self.cell = cell
        self.trajectory = [cell]
        self.hypotheses.begin(cell)
        self._masks.clear()
        self.asked = False  # the restart or replacement is the trainer's answer
        self.question = None  # and so is it to an open question: teaching goes on

    def choose(self) -> Action:
        optimal = self.hypotheses.optimal()  # (actions, hypotheses)
        weights = self.vote()
        allowed = self._unblocked()
        leading = np.flatnonzero(weights >= weights.max() - TIE)
        if self.training and self.asked and not self.answered:
            best = int(leading[0])  # something to judge: progress on the leading reading
        else:
            splitting = self._splitting(optimal, weights, allowed) if self.training else allowed[:0]
            if len(splitting):
                return self._pick(splitting)
            # No action divides the vote here: nothing to learn from a split, so act well.
            best = self._pick_index(leading)
        helping = allowed[optimal[allowed, best]]
        return self._pick(helping if len(helping) else allowed)

    @property
    def memory(self) -> int:
        """How many of the latest actions feedback may be about."""
        return max(self.delay, self.window) + 1

    @property
    def steps_in_memory(self) -> int:
        """How many of this episode's latest actions feedback may be about now."""
        return len(self._masks)

    def mask(self, ago: int) -> np.ndarray:
        """Which hypotheses found optimal the action ``ago`` steps back."""
        return self._masks[-1 - ago]

    def best(self) -> int:
        """The leading hypothesis: of the best weighted, the one proposed first."""
        weights = self.weights()
        return int(np.flatnonzero(weights >= weights.max() - TIE)[0])

    def ambiguity(self, readings: Sequence[int] = ()) -> float:
        """The share of belief on readings under which the behaviour of ``readings`` (the best
        one when none) is wrong somewhere, the largest of them: how likely a round that ends
        with those learned a look-alike."""
        if self._otherwise is None or self._otherwise[0] is not self.hypotheses:
            self._otherwise = self.hypotheses, {}
        known = self._otherwise[1]
        weights = self.weights()
        shares = []
        for i in readings or [self.best()]:
            if i not in known:
                known[i] = self.hypotheses.acting_otherwise(i)
            shares.append(float(weights[known[i]].sum() / weights.sum()))
        return max(shares)

    def vote(self) -> np.ndarray:
        """Each hypothesis' say in the choice of an action."""
        if self.focus:  # plausible alike: an equal say each (as Alg. 2 counts over L)
            weights = np.zeros(len(self.formulas))
            weights[self.focus] = 1.0
            return weights
        return self.weights()

    def _unblocked(self) -> np.ndarray:
        """The actions the grid lets the robot take here: STAY, and every move that moves."""
        return np.array(
            [a for a in ACTIONS if a is Action.STAY or self.env.move(self.cell, a) != self.cell]
        )

    @staticmethod
    def _splitting(optimal: np.ndarray, weights: np.ndarray, allowed: np.ndarray) -> np.ndarray:
        """The ``allowed`` actions whose supporters hold closest to half the vote; none when no
        action leaves more than ``SPLIT_FLOOR`` on each side."""
        share = optimal[allowed] @ weights / weights.sum()
        distance = np.abs(share - 0.5)
        best: np.ndarray = allowed[distance <= distance.min() + TIE]
        return best if distance.min() < 0.5 - SPLIT_FLOOR else allowed[:0]

    def observe(self, action: Action, cell: Cell) -> None:
        optimal = self.hypotheses.optimal()
        mask = optimal[action].copy()
        # Whether it asked (the action splits the vote best), known from the state alone: a
        # session taken up from its checkpoint and the command in flight decides alike.
        taken = Action.STAY if self.env.move(self.cell, action) == self.cell else action
        self.asked = self.training and taken in self._splitting(
            optimal, self.vote(), self._unblocked()
        )
        self.answered = False
        self.hypotheses.move(action)
        if self.hypotheses.cell == cell:
            self.trajectory.append(cell)
        else:  # the robot did not end where the grid says (blocked, replaced): start from there
            self.hypotheses.begin(cell)
            self.trajectory = [cell]
        self.cell = cell
        self._masks.append(mask)
        self.after_step(mask)

    def feedback(self, value: float, credits: Mapping[int, float] | None = None) -> None:
        """Feedback about the action ``delay`` steps back, or shared out by ``credits``
        (steps ago -> share, within ``memory``)."""
        self.answered = True
        credits = {self.delay: 1.0} if credits is None else credits
        if any(not 0 <= ago < self.memory for ago in credits):
            raise ValueError(f"feedback can be about the last {self.memory} actions: {credits}")
        # about an action before this episode began: nothing to credit
        kept = {ago: share for ago, share in credits.items() if ago < len(self._masks)}
        if kept:
            self.credit(value, kept)

    def finish(self) -> Finish:
        self.before_finish()
        leaders = self.leaders()
        self.question = self._question(leaders)
        if self.question is not None:
            self.questions_asked.append(self.question)
            return Finish(done=False, question=self.question)
        if len(leaders) > self.finish_at and self.restarts < self.max_restarts:
            duel = self._duel(leaders)
            if duel is not None:
                self.restarts += 1
                self.focus, cell = duel
                return Finish(done=False, restart=cell)
        self.focus = []
        return Finish(done=True, learned=tuple(self.formulas[i] for i in self.pick(leaders)))

    def answer(self, yes: bool) -> None:
        if self.question is None:
            raise ValueError("no question is waiting for an answer")
        self.contradicted(self.hypotheses.answers(self.question) != yes)
        self.question = None

    def _question(self, leaders: np.ndarray) -> Question | None:
        """Of the questions not asked this round, the one whose yes and no split the leaders
        most evenly (counted alike: each is plausible, as Alg. 2 counts over L); None when the
        leaders answer every question alike."""
        if len(leaders) < 2 or len(self.questions_asked) >= self.max_questions:
            return None
        best: tuple[int, Question | None] = (0, None)
        for question in questions(self.env):
            if question not in self.questions_asked:
                yes = int(self.hypotheses.answers(question, leaders).sum())
                best = max(best, (min(yes, len(leaders) - yes), question), key=lambda b: b[0])
        return best[1]

    def _duel(self, leaders: np.ndarray) -> tuple[list[int], Cell] | None:
        """The best leader and its strongest rival that a trajectory can tell apart, and the
        cell to start that trajectory from; None when no rival can be told apart."""
        scores = self.score()
        ranked = sorted((int(i) for i in leaders), key=lambda i: -scores[i])
        best = ranked[0]
        for rival in ranked[1:]:
            cell, count = self.hypotheses.distinguishing_cell([best, rival], best)
            if count > 0:
                return [best, rival], cell
        return None

    def pick(self, leaders: np.ndarray) -> list[int]:
        """The best-scored leaders; among equals the simplest (fewest nodes); at most two.

        Equal scores mean the hypotheses agreed on every judged action: the simplest reading is
        the one a curriculum can build on (sec. 4.2's templates match shapes). Of more than
        two, two are drawn at random (Alg. 2).
        """
        scores = self.score()[leaders]
        best = [int(i) for i in leaders[scores >= scores.max() - TIE]]
        sizes = {i: size(self.formulas[i]) for i in best}
        simplest = [i for i, n in sizes.items() if n == min(sizes.values())]
        return sorted(simplest if len(simplest) <= 2 else self.rng.sample(simplest, 2))

    def _pick(self, actions: np.ndarray) -> Action:
        return ACTIONS[int(self.rng.choice(list(actions)))]

    def _pick_index(self, indices: np.ndarray) -> int:
        return int(self.rng.choice(list(indices)))

    # --- checkpoints ------------------------------------------------------------------------

    def config(self) -> dict[str, Any]:
        return {
            **super().config(),
            "formulas": self.texts(self.formulas),
            "training": self.training,
            "delay": self.delay,
            "window": self.window,
            "finish_at": self.finish_at,
            "max_restarts": self.max_restarts,
            "max_questions": self.max_questions,
        }

    @classmethod
    def from_config(cls, env: Environment, config: dict[str, Any]) -> Self:
        config = {**config, "formulas": [parse(t) for t in config["formulas"]]}
        if "max_questions" not in config and not config["training"]:
            config["max_questions"] = 0  # checkpoints of before questions: executing, none
        return cls(env=env, **config)

    def state(self) -> dict[str, Any]:
        return {
            **super().state(),
            "restarts": self.restarts,
            "answered": self.answered,
            "asked": self.asked,
            "focus": self.focus,
            "question": None if self.question is None else _question_to_json(self.question),
            "questions_asked": [_question_to_json(q) for q in self.questions_asked],
            "trajectory": [list(c) for c in self.trajectory],
            "states": self.hypotheses.states.tolist(),
            "hypothesis_cell": list(self.hypotheses.cell),
            # packed: a session's checkpoint holds up to 16 masks of every hypothesis
            "masks": [base64.b64encode(np.packbits(m).tobytes()).decode() for m in self._masks],
        }

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.restarts = state["restarts"]
        self.answered = state.get("answered", True)  # checkpoints written before them
        self.asked = state.get("asked", False)
        self.focus = list(state["focus"])
        question = state.get("question")  # none in checkpoints of before questions
        self.question = None if question is None else Question(*question)
        self.questions_asked = [Question(*q) for q in state.get("questions_asked", [])]
        self.trajectory = [cell_of(c) for c in state["trajectory"]]
        self.hypotheses.set_states(cell_of(state["hypothesis_cell"]), state["states"])
        self._masks.clear()
        self._masks.extend(self._unpacked(m) for m in state["masks"])

    def _unpacked(self, mask: str | list[bool]) -> np.ndarray:
        """A mask as ``state`` writes it (checkpoints before packing hold lists of bools)."""
        n = len(self.formulas)
        if isinstance(mask, list):
            bits = np.asarray(mask, dtype=bool)
            if len(bits) != n:
                raise ValueError(f"a mask of {len(bits)} hypotheses for {n}")
            return bits
        bits = np.unpackbits(np.frombuffer(base64.b64decode(mask), dtype=np.uint8))
        if not n <= len(bits) < n + 8 or bits[n:].any():
            raise ValueError(f"a packed mask of {len(bits)} bits for {n} hypotheses")
        return bits[:n].astype(bool)


def _question_to_json(question: Question) -> list[str]:
    return [question.kind, question.place, question.other]
