"""One teaching session (docs/design.md, A teaching session; sec. 5.4.3) as plain state and steps.

The hypotheses are the command's top p translations, the formulas of the top k similar known
commands (both also the candidate pool of the sub-tree filter, Alg. 7) and the templates over
what the robot knows, tau(K_i) (Fig. 4.1). LING (``algorithms.language``) learns from numeric
feedback, praise and blame, and translated instructions.

One departure from the seed, which starts every hypothesis at reward 0: a formula that
knowledge proposes for a command at least ``RECALL`` similar to the new one (the same command,
up to a word) starts at ``KNOWLEDGE_PRIOR`` times that similarity, so that a robot told a
command the fleet already taught it executes the known task without feedback (the point of
sharing, sec. 5.4.3), while feedback still overturns a wrong match within a few signals. Less
similar commands ("go to the fridge" is 0.7 like "go to the window": the words are the same but
one) only add their formulas as hypotheses. So does a match that knowledge does not trust
(another trainer's shared entry that the fleet's other trainers have not confirmed enough,
``LookupMatch.trusted``): it starts at 0 like any guess, and only feedback can make it lead, so
one trainer's shared entry alone never moves another trainer's robot unsupervised.

Commands to the robot are numbered per session from 1 (``ActionCommand.sequence``): a new
session never takes up another's count, and after a refusal or a restart the session numbers on
from what the robot says it last executed of this session (``resync``), never trusting a number
that would end its range.

The robot's state says where it is and which run of its adapter it is (``boot_id``). A state
the session did not expect, another boot id (the robot restarted, at its start cell) or a cell
it cannot have reached, ends the episode there and begins one where the robot is (``rejoin``),
as a Replace would. While the robot is off the bus the session is paused (``pause``): it sends
nothing, takes feedback, and shows PAUSED over its own status, which it keeps.

Feedback comes late: a person judges an action hundreds of milliseconds after seeing it, by
when the robot may show the next (``learner.reaction``). The session remembers when it showed
each of the episode's latest steps (``shown``, as many as the trainer's slowest reaction and a
client's own time can reach back at its pause) and credits feedback that names its step to
that step, and feedback that does not to the steps the trainer's reaction time points at.

The finish signal may be answered with a question about a place (ASKING, ``answer``): the
trainer's yes or no judges every reading at once, then the finish goes on as if signalled anew.

No I/O here: ``manager`` drives the robot and the peers and calls these methods from one thread
per session. Everything round-trips through ``to_bytes`` so that a session survives a restart.
"""

from __future__ import annotations

import enum
import json
import time
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from learner.algorithms.base import Finish, cell_of
from learner.algorithms.language import Language
from learner.algorithms.questions import Question
from learner.peers import Match
from learner.reaction import Reaction
from ling.env import Action, Cell, Environment
from ling.errors import FailedPrecondition
from ling.gltl.formula import Formula, normal_form, to_infix
from ling.gltl.parser import parse
from ling.gltl.templates import hypotheses
from ling.limits import MAX_SEQUENCE

NOT_SURE = 0.25  # ambiguity a robot owns up to when it learned anyway (reported, not acted on)
KNOWLEDGE_PRIOR = 5.0  # one more than the leaders' margin: an exact match leads alone
RECALL = 0.9  # a match this similar is the command itself: a head start (and its places known)


class Status(enum.Enum):
    RUNNING = "running"
    RESTARTING = "restarting"  # acting in an episode the learner asked for (sec. 4.3.7)
    WAITING = "waiting"  # every plausible task ended, or the episode hit its step limit
    ASKING = "asking"  # the finish signal was answered with a question: waits for yes or no
    FINISHED = "finished"
    PAUSED = "paused"  # only shown (``shown_status``): the robot is away, the session keeps its own


class SessionError(FailedPrecondition):
    """A request this session cannot take in its state."""


class LateFeedback(SessionError):
    """Feedback about a step that left the screen longer ago than the trainer's slowest
    reaction: it is not credited to another."""


class WrongStep(SessionError):
    """Feedback about a step that the trainer cannot have judged then: one not taken yet, or
    not shown yet when the trainer acted."""


class NotAsked(SessionError):
    """An answer while the robot asks no question."""


class OutOfNumbers(SessionError):
    """The session's count of commands reached the end of the sequence numbers' range."""


@dataclass(frozen=True)
class Task:
    """What StartTask asked for."""

    session_id: str
    robot_id: str
    command: str
    trainer: str
    fleet: str
    share: bool
    training: bool
    step_seconds: float
    praise: tuple[str, ...] = ()
    blame: tuple[str, ...] = ()
    round: int = 0  # of the robot's curriculum: tasks it learned before this one
    started: float = field(default_factory=time.time)
    reaction: Reaction = field(default_factory=Reaction)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Task:
        return cls(
            **{
                **data,
                "praise": tuple(data["praise"]),
                "blame": tuple(data["blame"]),
                "reaction": Reaction(**data.get("reaction", {})),  # none in older checkpoints
            }
        )


@dataclass(frozen=True)
class StepRecord:
    step: int
    cell: Cell
    action: Action
    vote_share: float
    arrived: Cell
    episode: int


@dataclass(frozen=True)
class Pending:
    """An action sent to the robot and not yet observed: resolved on resume after a crash."""

    sequence: int
    action: Action
    cell: Cell
    vote_share: float


@dataclass
class TeachingSession:
    task: Task
    learner: Language
    sources: dict[str, str]  # canonical formula -> where it came from
    status: Status = Status.RUNNING
    step: int = 0
    episode: int = 1
    episode_steps: int = 0
    feedback_count: int = 0
    learned: list[str] = field(default_factory=list)
    sequence: int = 0  # of the last command sent, of this session's count
    pending: Pending | None = None
    problem: str = ""
    boot_id: str = ""  # of the robot's adapter, from the last state the session took up
    # Why the session is paused (its robot is off the bus), empty when not: a fact of the bus,
    # not of the session, so never checkpointed (a resumed session learns it anew).
    paused: str = ""
    # When each of the episode's latest steps was shown (time.time(), oldest first): as many as
    # the learner remembers, those late feedback may be about.
    shown: list[float] = field(default_factory=list)
    remark: str = ""  # what the robot said at the last finish signal

    @property
    def question(self) -> Question | None:
        """The question the robot waits to have answered."""
        return self.learner.question if self.status == Status.ASKING else None

    @property
    def ambiguity(self) -> float:
        """The share of belief on readings that would have the robot act otherwise than its best
        one somewhere (``HypothesisLearner.ambiguity``)."""
        return self.learner.ambiguity()

    @classmethod
    def create(
        cls,
        task: Task,
        env: Environment,
        start: Cell,
        known: Sequence[Formula],
        translated: Sequence[Formula],
        matches: Sequence[Match],
        boot_id: str = "",
    ) -> TeachingSession:
        # one operand order for every source: templates write both, and two orders of one
        # formula would split its votes (the manager's peers already read formulas in normal
        # form, peers.readable; other callers need not)
        translated = [normal_form(f) for f in translated]
        matches = [replace(m, formula=normal_form(m.formula)) for m in matches]
        sources: dict[str, str] = {}
        for formulas, source in (
            ([m.formula for m in matches], "knowledge"),
            (translated, "translator"),
            ([normal_form(f) for f in hypotheses(known)], "template"),
        ):
            for formula in formulas:
                sources.setdefault(to_infix(formula), source)
        formulas = [parse(text) for text in sources]
        candidates = list(dict.fromkeys([*(m.formula for m in matches), *translated]))
        learner = Language(
            env=env,
            formulas=formulas,
            candidates=candidates,
            training=task.training,
            seed=zlib.crc32(task.session_id.encode()),
            window=task.reaction.remembered_steps(task.step_seconds) - 1,
            # executing, it asks for nothing
            **({} if task.training else {"max_restarts": 0, "max_questions": 0}),
        )
        index = {f: i for i, f in enumerate(formulas)}
        for match in matches:
            if match.score < RECALL or not match.trusted:
                continue
            i = index[match.formula]
            learner.reward[i] = max(learner.reward[i], KNOWLEDGE_PRIOR * match.score)
        learner.begin_episode(start)
        return cls(task, learner, sources, boot_id=boot_id)

    @property
    def env(self) -> Environment:
        return self.learner.env

    @property
    def cell(self) -> Cell:
        return self.learner.cell

    @property
    def acting(self) -> bool:
        return self.status in (Status.RUNNING, Status.RESTARTING) and not self.paused

    @property
    def shown_status(self) -> Status:
        """The status a trainer sees: PAUSED over the session's own while the robot is away."""
        return Status.PAUSED if self.paused and self.status != Status.FINISHED else self.status

    # --- steps -------------------------------------------------------------------------

    def next_action(self) -> Pending:
        """Choose the next action and remember it as sent (the caller sends it)."""
        if not self.acting or self.pending is not None:
            raise SessionError(f"session {self.task.session_id} is not ready to act")
        if self.sequence >= MAX_SEQUENCE:
            raise OutOfNumbers(
                f"session {self.task.session_id} numbered {self.sequence:,} commands: no sequence "
                "number is left until the robot's count is taken up again"
            )
        action = self.learner.choose()
        self.sequence += 1
        self.pending = Pending(self.sequence, action, self.cell, self._vote_share(action))
        return self.pending

    def arrived(self, cell: Cell, episode_steps: int, at: float | None = None) -> StepRecord:
        """The pending action was executed and the robot is in ``cell``, shown to the trainer
        ``at`` (time.time(), now when None)."""
        if self.pending is None:
            raise SessionError("no action is pending")
        sent, self.pending = self.pending, None
        self.learner.observe(sent.action, cell)
        self.shown = [*self.shown, time.time() if at is None else at][-self.learner.memory :]
        self.step += 1
        self.episode_steps += 1
        if self._all_ended() or self.episode_steps >= episode_steps:
            self.status = Status.WAITING
        return StepRecord(self.step, sent.cell, sent.action, sent.vote_share, cell, self.episode)

    def abandon(self) -> None:
        """The pending action never reached the robot."""
        self.pending = None

    def executed(self, robot_session: str, robot_sequence: int) -> bool:
        """Whether the robot executed the pending action, by the command it says it executed
        last (its session and sequence number): one of this session numbered as high."""
        return (
            self.pending is not None
            and robot_session == self.task.session_id
            and robot_sequence >= self.pending.sequence
        )

    def resync(self, robot_session: str, robot_sequence: int) -> None:
        """Number on from the robot's count: after the last command it executed if that one is
        of this session (it refuses numbers up to it), else from 0 (it counts another session,
        and starts ours anew). A number at the end of the range is no count to take up."""
        if robot_session != self.task.session_id:
            self.sequence = 0
        elif robot_sequence < MAX_SEQUENCE:
            self.sequence = robot_sequence

    def surprise(self, boot_id: str, cell: Cell) -> str:
        """Why the robot's state (its boot id and cell) is not what the session expects, empty
        when it is: right after an action (one pending) the robot is at most one move from
        where it was, else where the session saw it last."""
        if self.boot_id and boot_id != self.boot_id:
            return f"the robot restarted (boot {boot_id or '(none)'}, not {self.boot_id})"
        if self.pending is not None:
            start = self.pending.cell
            if abs(cell[0] - start[0]) + abs(cell[1] - start[1]) > 1:
                return f"the robot is in {cell}, more than one move from {start}"
        elif cell != self.cell:
            return f"the robot is in {cell}, not in {self.cell}"
        return ""

    def rejoin(self, boot_id: str, cell: Cell, robot_session: str, robot_sequence: int) -> None:
        """The robot is not where the session believed (it restarted, or was moved): the
        pending action is dropped, the episode ends and one begins at ``cell`` (as after a
        Replace; feedback already taken stays credited), and commands are numbered on from the
        robot's count."""
        self.abandon()
        self.begin_episode(cell)
        self.boot_id = boot_id
        self.resync(robot_session, robot_sequence)

    def pause(self, reason: str) -> None:
        """The robot left the bus: no action until ``resume``. A command in flight stays
        pending: the robot's state says, once it is back, whether it was executed."""
        self.paused = reason

    def resume(self) -> None:
        """The robot is back; the problems of its absence are over."""
        self.paused = ""
        self.problem = ""

    def _vote_share(self, action: Action) -> float:
        weights = self.learner.vote()
        optimal = self.learner.hypotheses.optimal()[action]
        return float(weights[optimal].sum() / weights.sum())

    def _all_ended(self) -> bool:
        plausible = self.learner.focus or self.learner.leaders().tolist()
        return bool(self.learner.hypotheses.ended()[plausible].all())

    # --- the trainer ---------------------------------------------------------------------

    def _credits(self, about_step: int, at: float | None) -> dict[int, float]:
        """Steps ago -> share of feedback given ``at`` (time.time(), now when None) about step
        ``about_step`` (0: the trainer did not say which)."""
        if self.status == Status.FINISHED:
            raise SessionError(f"session {self.task.session_id} is finished")
        at = time.time() if at is None else at
        reaction, first = self.task.reaction, self.step - self.episode_steps + 1
        oldest = self.step - len(self.shown) + 1  # the oldest step remembered
        if not about_step:
            if oldest > first and reaction.before(self.shown, at):
                raise LateFeedback(
                    f"feedback given {time.time() - at:.1f} s ago is about a step before step "
                    f"{oldest}, the oldest the session remembers: it is not credited to another"
                )
            return reaction.credits(self.shown, at)  # none when about an earlier episode
        if about_step > self.step:
            raise WrongStep(f"step {about_step} has not been taken (the latest is {self.step})")
        if about_step < first:
            raise LateFeedback(
                f"step {about_step} is of an earlier episode (this one began at step {first}): "
                "feedback about it is not credited to another action"
            )
        ago = self.step - about_step
        if about_step < oldest:
            raise LateFeedback(
                f"feedback about step {about_step} came at step {self.step}, and the session "
                f"remembers only steps {oldest} to {self.step}: it is not credited to another "
                "action"
            )
        if at < self.shown[-1 - ago]:
            raise WrongStep(
                f"feedback about step {about_step} was given "
                f"{self.shown[-1 - ago] - at:.1f} s before that step was shown"
            )
        if not reaction.on_screen_within(self.shown, ago, at):
            raise LateFeedback(
                f"feedback about step {about_step} was given "
                f"{at - self.shown[len(self.shown) - ago]:.1f} s after step {about_step + 1} "
                f"replaced it, later than the trainer's slowest reaction "
                f"({reaction.max_seconds:g} s): it is not credited to another action"
            )
        return {ago: 1.0}

    def feedback(self, value: float, about_step: int = 0, at: float | None = None) -> None:
        """The trainer's judgement ``value`` of step ``about_step`` (0: whichever the trainer's
        reaction time points at), given ``at`` (time.time(), now when None)."""
        self.learner.feedback(value, self._credits(about_step, at))
        self.feedback_count += 1

    def instruct(
        self,
        translations: Sequence[Formula],
        about_step: int = 0,
        log_probabilities: Sequence[float] | None = None,
        at: float | None = None,
    ) -> list[Formula]:
        """An instruction's translations, best first, and their log-probabilities if known;
        those that passed the sub-tree filter are returned. It names formulas, not an action:
        ``about_step`` and ``at`` only check that it is not late."""
        self._credits(about_step, at)
        # in normal form, as in create
        named = self.learner.instruct([normal_form(f) for f in translations], log_probabilities)
        for formula in named:
            self.sources.setdefault(to_infix(formula), "instruction")
        self.feedback_count += 1
        return named

    def finish(self) -> Cell | None:
        """The finish signal: None when learned or when the robot asks a question (ASKING),
        else the cell to restart from; the robot says how sure it is (``remark``). Asking, a
        finish signal declines the question."""
        if self.status == Status.FINISHED:
            raise SessionError(f"session {self.task.session_id} is finished")
        self.learner.end_episode()
        return self._settle(self.learner.finish())

    def answer(self, yes: bool) -> Cell | None:
        """The trainer's yes or no to the robot's question; then as ``finish``."""
        if self.status != Status.ASKING:
            raise NotAsked(f"session {self.task.session_id} asked no question")
        self.learner.answer(yes)
        self.feedback_count += 1
        return self._settle(self.learner.finish())

    def _settle(self, result: Finish) -> Cell | None:
        if result.question is not None:
            self.status = Status.ASKING
            self.remark = result.question.text
            return None
        if result.done or result.restart is None:
            self.status = Status.FINISHED
            self.learned = [to_infix(f) for f in result.learned]
            learned = [self.learner.formulas.index(f) for f in result.learned]
            doubt = self.learner.ambiguity(learned)
            self.remark = (
                f"I learned {' or '.join(self.learned)}, but {doubt:.0%} of what I believe "
                "would have me act otherwise somewhere: teach me again if I get it wrong"
                if doubt >= NOT_SURE
                else ""
            )
            return None
        self.status = Status.RESTARTING
        best, rival = (to_infix(self.learner.formulas[i]) for i in self.learner.focus[:2])
        self.remark = (
            f"I am not sure yet: {len(self.learner.leaders())} readings still fit your feedback, "
            f"and {best} and {rival} differ. I start again from {result.restart}: judge me there"
        )
        return result.restart

    def begin_episode(self, cell: Cell) -> None:
        """The robot was put in ``cell`` (Replace, or the restart a finish asked for)."""
        if self.status == Status.FINISHED:
            raise SessionError(f"session {self.task.session_id} is finished")
        if self.episode_steps:
            self.learner.end_episode()
        self.learner.begin_episode(cell)
        self.episode += 1
        self.episode_steps = 0
        self.shown = []
        if self.status == Status.ASKING:  # the trainer shows instead of answering
            self.remark = ""
        if self.status in (Status.WAITING, Status.ASKING):
            self.status = Status.RUNNING

    def ranked(self, limit: int) -> list[tuple[str, float, str]]:
        """(formula, vote weight, source) of the ``limit`` best hypotheses, best first."""
        weights = self.learner.weights()
        order = np.argsort(-weights, kind="stable")[:limit]
        texts = [to_infix(self.learner.formulas[i]) for i in order]
        return [
            (t, float(weights[i]), self.sources.get(t, "template"))
            for t, i in zip(texts, order, strict=True)
        ]

    # --- checkpoints -----------------------------------------------------------------------

    def to_bytes(self) -> bytes:
        data: dict[str, Any] = {
            "task": asdict(self.task),
            "learner": self.learner.to_json(),
            "sources": self.sources,
            "status": self.status.value,
            "step": self.step,
            "episode": self.episode,
            "episode_steps": self.episode_steps,
            "feedback_count": self.feedback_count,
            "learned": self.learned,
            "sequence": self.sequence,
            "pending": None if self.pending is None else _pending_to_json(self.pending),
            "problem": self.problem,
            "boot_id": self.boot_id,
            "shown": self.shown,
            "remark": self.remark,
        }
        return json.dumps(data, separators=(",", ":")).encode()

    def pending_record(self) -> bytes:
        """The command about to leave, alone: written before it leaves instead of the whole
        session (the whole is written once it arrived), with the step it was chosen at."""
        if self.pending is None:
            raise SessionError("no action is pending")
        return json.dumps([self.step, *_pending_to_json(self.pending)]).encode()

    def take_pending(self, raw: bytes | None) -> None:
        """Taken up from its last checkpoint: the command its pending record says left after
        that checkpoint (chosen at its step, numbered next), pending again to be resolved from
        the robot's state. A stale record that still matches costs only that resolution."""
        if raw is None or self.pending is not None:
            return
        step, *rest = json.loads(raw)
        pending = _pending_of(rest)
        if step == self.step and pending.sequence == self.sequence + 1:
            self.sequence, self.pending = pending.sequence, pending

    @staticmethod
    def status_of(raw: bytes) -> Status:
        """The status a checkpoint holds, without rebuilding its learner (milliseconds)."""
        return Status(json.loads(raw)["status"])

    @classmethod
    def from_bytes(cls, raw: bytes) -> TeachingSession:
        data = json.loads(raw)
        pending = data["pending"]
        learner = Language.from_json(data["learner"])
        return cls(
            task=Task.from_json(data["task"]),
            learner=learner,
            sources=data["sources"],
            status=Status(data["status"]),
            step=data["step"],
            episode=data["episode"],
            episode_steps=data["episode_steps"],
            feedback_count=data["feedback_count"],
            learned=data["learned"],
            sequence=data["sequence"],
            pending=None if pending is None else _pending_of(pending),
            problem=data["problem"],
            boot_id=data.get("boot_id", ""),  # checkpoints of before boot ids have none
            # nor of before reaction times: their latest step as if shown long ago
            shown=data["shown"] if "shown" in data else [0.0] * learner.steps_in_memory,
            remark=data.get("remark", ""),
        )


def _pending_to_json(pending: Pending) -> list[Any]:
    return [pending.sequence, pending.action.value, list(pending.cell), pending.vote_share]


def _pending_of(data: list[Any]) -> Pending:
    return Pending(data[0], Action(data[1]), cell_of(data[2]), data[3])
