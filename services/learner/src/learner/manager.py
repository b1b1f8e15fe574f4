"""Teaching sessions at work: each running session drives its robot in turns.

A session's turns (``learner.strands``: one at a time, in order, on a bounded pool of threads)
are the only code that touches it. A turn applies the trainer's requests that reached its inbox
(each answered once applied and checkpointed: an acknowledged feedback signal is never lost),
then, when the step is due, acts (choose, send, wait for the result, observe), checkpoints and
tells the watchers; the next step is due ``step_seconds`` later, and no thread waits for it. A
learner killed at any point leaves every active session in the store, to be taken up
(``take_up``), observing the action that was in flight if the robot executed it. A robot that
refuses a command (a forged one moved its count, it restarted, or it counts another session
now) is asked for its state, and the session numbers its commands on from there
(``TeachingSession.resync``): no number a robot gives or refuses ends a session.

A robot whose liveliness token goes (``learner.presence``) pauses its session at once, a command
waiting for its result included; the command stays pending and, once the robot is back, its
state says whether it was executed. A state the session did not expect (another boot id: the
robot restarted; a cell it cannot have reached), in a result or when the session takes up the
robot's state, ends the episode there and begins one where the robot is (``rejoin``). No command
is sent twice: a pending one is resolved from the robot's state, never sent again.

A session starts only for a robot that is on the bus (its liveliness token heard, else NOT_FOUND
at once) and within its trainer's share of the learner (``Teaching.trainer_sessions`` running at
once, else RESOURCE_EXHAUSTED). Its runner, and the robot's client with it, lives while the
session runs: once finished and checkpointed its strand ends and the runner is evicted, and the
session is read from the store like any other finished one.

A runner drives its session while this learner holds the robot's lease (``learner.store.Lease``:
taken at start, renewed every tick by the manager's "leases" thread, given up when the session
finishes or the learner stops), and every checkpoint is fenced by it: a runner whose lease
another learner took stops at its next turn, writing nothing more. The same thread takes up
the active sessions whose robots nobody holds (their learner died or stopped), from their
checkpoints.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
import threading
import time
import uuid
from collections import Counter, deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from contextlib import AbstractContextManager
from dataclasses import dataclass, replace
from typing import Any, TypeVar

from learner import metrics
from learner.algorithms.questions import Question, reply
from learner.config import Leasing, Teaching
from learner.outbox import Outbox, Pair
from learner.peers import (
    Kind,
    KnowledgeClient,
    Match,
    PeerRejected,
    PeerUnavailable,
    TranslatorClient,
    Understood,
)
from learner.presence import Presence
from learner.robots import Robots
from learner.session import (
    RECALL,
    LateFeedback,
    NotAsked,
    OutOfNumbers,
    SessionError,
    Status,
    StepRecord,
    Task,
    TeachingSession,
    WrongStep,
)
from learner.store import Lease, LeaseLost, Store, holder
from learner.strands import Pool
from ling import tracing
from ling.bus import alive_keys
from ling.env import Cell, Environment, EnvironmentSpecError
from ling.errors import (
    DeadlineExceeded,
    DomainError,
    InvalidArgument,
    NotFound,
    PermissionDenied,
    ResourceExhausted,
    Unavailable,
    quote,
)
from ling.gltl.formula import Formula, FormulaError, normal_form, propositions, size, to_infix
from ling.gltl.parser import parse
from ling.gltl.solve import solve
from ling.gltl.templates import basic_knowledge
from ling.limits import ROBOT_PRESENCE_SECONDS
from ling.logs import log_context
from ling.robot.v1 import robot_pb2
from ling.security.pki import ROBOT
from ling_client import RobotRefused, RobotUnreachable

log = logging.getLogger(__name__)
T = TypeVar("T")
Request = tuple[Callable[["TeachingSession"], Any], Future[Any]]  # a change, and its answer
RETRY_SECONDS = 5.0  # after a robot failed to act
STOP_SECONDS = 10.0  # for the last turns of every session, together, when the learner stops
DEFAULT_WORKERS = 4  # threads that run sessions' turns, unless given a pool (the service's)
# Candidates larger than this are not hypotheses: the seed's tasks have 2-12 nodes, and a
# model's long garbage would cost seconds of automaton building per formula.
MAX_CANDIDATE_NODES = 20


class UnknownSession(NotFound):
    pass


class UnknownRobot(NotFound):
    pass


@dataclass(frozen=True)
class Snapshot:
    """A session as it was after its last change, safe to read from any thread."""

    task: Task
    status: Status
    step: int
    episode: int
    feedback_count: int
    learned: tuple[str, ...]
    cell: Cell
    environment: str
    problem: str
    hypotheses: tuple[tuple[str, float, str], ...]  # the best, best first
    ambiguity: float = 0.0
    remark: str = ""
    question: Question | None = None

    @classmethod
    def of(cls, session: TeachingSession) -> Snapshot:
        return cls(
            session.task,
            session.shown_status,
            session.step,
            session.episode,
            session.feedback_count,
            tuple(session.learned),
            session.cell,
            session.env.name,
            session.paused or session.problem,
            tuple(session.ranked(32)),
            session.ambiguity,
            session.remark,
            session.question,
        )


class _Moved:
    """A watcher's event: the session is driven elsewhere from now on."""


MOVED = _Moved()
Event = Snapshot | StepRecord | _Moved | None  # None: the stream ends


class _Runner:
    def __init__(self, manager: SessionManager, session: TeachingSession, lease: Lease) -> None:
        self.manager = manager
        self.session = session
        self.lease = lease  # this learner's hold on the robot: fences every checkpoint
        self.lost = False  # another learner took the robot: this one no longer drives it
        self.inbox: deque[Request] = deque()  # under ``lock``
        self.watchers: list[queue.Queue[Event]] = []
        self.lock = threading.Lock()  # guards the inbox, snapshot and watchers
        self.snapshot = Snapshot.of(session)
        self.stopping = threading.Event()
        self.failing = False  # since the last checkpoint, a part of its turns failed
        self.closed = False  # it takes no more requests (under ``lock``)
        self.due: float | None = time.monotonic()  # when it steps next; None: on a request
        self.retrying = False  # it waits out RETRY_SECONDS after a problem
        self.looked = False  # whether its first turn has looked for the robot
        self.strand = manager.pool.strand(self._turn)

    def start(self) -> None:
        self.strand.wake()

    def call(self, change: Callable[[TeachingSession], T], timeout: float) -> T:
        """Apply ``change`` in the session's next turn, between two actions."""
        future: Future[T] = Future()
        self._ask(change, future)
        try:
            return future.result(timeout=timeout)
        except FutureTimeout:
            if not future.cancel():  # a turn took it meanwhile: its answer comes
                return future.result()
            raise DeadlineExceeded(
                f"session {self.session.task.session_id} took no request within {timeout:g} s;"
                " it was not applied"
            ) from None

    def presence_changed(self) -> None:
        """The robot came or went: the session looks in its next turn."""
        looked: Future[None] = Future()
        looked.add_done_callback(_logged_failure)  # nobody waits for it
        with contextlib.suppress(SessionError):  # finished meanwhile: nothing to look for
            self._ask(lambda _: self._look_for_robot(), looked)

    def _ask(self, change: Callable[[TeachingSession], Any], future: Future[Any]) -> None:
        with self.lock:  # never queued after the last turn's last look at its inbox
            if self.closed:
                raise self._gone()
            self.inbox.append((change, future))
        self.strand.wake()

    def _gone(self) -> DomainError:
        """What a request to a runner that stopped is told: the session finished, or it moves
        to another learner (ask again: it reaches the one that drives it)."""
        session_id = self.session.task.session_id
        if self.session.status == Status.FINISHED:
            return SessionError(f"session {session_id} is finished")
        return Unavailable(f"session {session_id} is moving to another learner: try again")

    def publish(self, event: StepRecord | None = None) -> None:
        """Checkpoint, refresh the snapshot and tell the watchers."""
        self.manager.checkpoint(self.session, self.lease)
        if self.session.status == Status.FINISHED:
            self.manager.give_up(self)  # its robot is free the moment its session ends
        self.failing = False
        self._tell(event)

    def _tell(self, event: StepRecord | None = None) -> None:
        """Refresh the snapshot and tell the watchers."""
        snapshot = Snapshot.of(self.session)
        with self.lock:
            self.snapshot = snapshot
            for watcher in self.watchers:
                if event is not None:
                    watcher.put(event)
                watcher.put(snapshot)
                if self.session.status == Status.FINISHED:
                    watcher.put(None)

    def _turn(self) -> float | None:
        """One turn (``learner.strands``): the requests that came, in order, then the step
        when it is due; returns when the next step is due."""
        with logged(self.session.task):
            if not self.looked:
                self.looked = True
                self._guarded(self._look_for_robot)  # it may be away already
            with self.lock:  # those that came before this turn: a flood never starves a step
                waiting = len(self.inbox)
            for _ in range(waiting):
                request = self._next_request()
                if self._over() or request is None:
                    break
                self._guarded(lambda: self._apply(*request))  # noqa: B023 (called at once)
                if self.due is None:  # the state may have changed: see what comes next
                    self.due = time.monotonic()
            if not self._over() and self.due is not None and time.monotonic() >= self.due:
                self._guarded(self._step)
            if not self._over():
                return self.due
            self._close()
            self.strand.end()
            self.manager.evict(self)  # finished and checkpointed, stopped, or taken over
            return None

    def _over(self) -> bool:
        return self.stopping.is_set() or self.session.status == Status.FINISHED

    def _next_request(self) -> Request | None:
        with self.lock:
            return self.inbox.popleft() if self.inbox else None

    def stop(self) -> None:
        """Stop driving the session, at its next turn."""
        self.stopping.set()
        self.strand.wake()

    def lose(self) -> None:
        """Another learner holds the robot now: stop driving it, checkpointing nothing more."""
        if not self.lost:
            self.lost = True
            log.warning("another learner drives robot %s now: this one stops", self.lease.robot_id)
        self.stop()

    def _close(self) -> None:
        """Take no more requests; those queued are answered that the session is over, or
        moves; watchers of a session that moves are told so (``MOVED``)."""
        with self.lock:
            self.closed = True
            waiting, self.inbox = list(self.inbox), deque()
            if self.session.status != Status.FINISHED:
                for watcher in self.watchers:
                    watcher.put(MOVED)
        for _, future in waiting:
            if future.set_running_or_notify_cancel():
                future.set_exception(self._gone())

    def _guarded(self, part: Callable[[], None]) -> None:
        """``part``, and when it fails (a checkpoint the store refused, a bug) the session says
        so and tries again ``RETRY_SECONDS`` later, as after a robot's failure: the session is
        never given up for it."""
        try:
            part()
        except LeaseLost:
            self.lose()
        except Exception as exc:
            if self.failing:  # the traceback once until a checkpoint succeeds again
                log.warning("the session still cannot go on: %s: %s", type(exc).__name__, exc)
            else:
                log.exception("the session cannot go on; it tries again in %g s", RETRY_SECONDS)
            self.failing = True
            self.session.problem = "the learner cannot go on (its log says why); retrying"
            self._tell()  # not checkpointed: that may be what failed

    def _step(self) -> None:
        """What the session does next: wait for the trainer, retry, recover, or act; sets
        when it steps again (``due``)."""
        session = self.session
        if not session.acting:
            self.due, self.retrying = None, False  # until the trainer's next request
            return
        if session.problem:  # the robot failed: try again a little later
            if not self.retrying:
                self.retrying, self.due = True, time.monotonic() + RETRY_SECONDS
                return
            session.problem = ""  # a request may have restored another (``_apply``)
        self.retrying = False
        if session.pending is not None:  # sent before a restart
            self._recover()
            self.due = time.monotonic()
            return
        self._act()
        self.due = time.monotonic() + session.task.step_seconds

    def _apply(self, change: Callable[[TeachingSession], Any], future: Future[Any]) -> None:
        """One request, all or nothing: applied and checkpointed before it is answered (the
        caller reads the snapshot next); one that fails, or whose checkpoint fails, leaves the
        session as it was, so that a caller who tries again is not counted twice."""
        if not future.set_running_or_notify_cancel():
            return  # its caller gave up waiting (``call``): not applied
        before = self.session.to_bytes()
        try:
            result = change(self.session)
        except Exception as exc:
            self._restore(before)
            future.set_exception(exc)
            return
        try:
            self.publish()
        except Exception as exc:
            self._restore(before)
            future.set_exception(
                Unavailable(f"the session store did not take the change, so it was not made: {exc}")
            )
            raise  # the turn says so, and tries again later (``_guarded``)
        future.set_result(result)

    def _restore(self, raw: bytes) -> None:
        """The session as checkpointed in ``raw``; whether its robot is away is the bus's."""
        paused = self.session.paused
        self.session = TeachingSession.from_bytes(raw)
        self.session.paused = paused

    def _act(self) -> None:
        """One step, as one trace: the decision, the action to the robot, its result."""
        started = time.perf_counter()
        with tracing.span("learner step"):
            if self._acted():
                metrics.STEPS.inc()
                metrics.STEP_SECONDS.observe(time.perf_counter() - started)

    def _acted(self) -> bool:
        """Send the next action and take its result; False when none was executed."""
        session = self.session
        departure = self.manager.presence.departure(session.task.robot_id)
        if departure.done():  # gone since the session last looked
            self._look_for_robot()
            return False
        try:
            pending = session.next_action()
        except OutOfNumbers as exc:
            self._failed(str(exc), resync=True)
            return False
        self.manager.note_pending(session, self.lease)  # the command is about to leave
        try:
            result = self.manager.robots.execute(
                session.task.robot_id,
                pending.action,
                pending.sequence,
                session.task.session_id,
                departure,
            )
        except RobotUnreachable as exc:  # it may yet have executed it: its state says (_recover)
            if departure.done():  # it left the bus: paused until it is back, not retried
                log.warning("%s", exc)
                session.pause(departure.result())
                self.publish()
                self._look_for_robot()  # back already (its client joined another router)?
                return False
            session.problem = str(exc)
            log.warning("%s", exc)
            self.publish()
            return False
        except RobotRefused as exc:  # perhaps of its number: take up the robot's count
            self._failed(str(exc), resync=True)
            return False
        self._arrive(result.state)
        return True

    def _arrive(self, state: robot_pb2.RobotState) -> None:
        """The pending action was executed and the robot is where ``state`` says."""
        session = self.session
        cell = self._cell(state)
        if cell is None:
            return
        if self._rejoined(state, cell):
            self.publish()
            return
        step = session.arrived(cell, self.manager.teaching.episode_steps)
        log.debug("step %d: %s", step.step, step.action)
        self.publish(step)

    def _failed(self, problem: str, resync: bool) -> None:
        """The pending action failed: the session says why, and tries again later."""
        self.session.abandon()
        self.session.problem = problem
        log.warning("%s", problem)
        if resync:
            self._resync()
        self.publish()

    def _cell(self, state: robot_pb2.RobotState) -> Cell | None:
        """The robot's cell; None, the problem said, when it is off the grid."""
        cell = (state.cell.x, state.cell.y)
        try:
            self.session.env.check_cell(cell)
        except EnvironmentSpecError as exc:
            problem = f"robot {self.session.task.robot_id} reported a cell off the grid: {exc}"
            self._failed(problem, resync=False)
            return None
        return cell

    def _look_for_robot(self) -> None:
        """Pause while the robot is away; once it is back, take up its state."""
        session = self.session
        if session.status == Status.FINISHED:
            return
        away = self.manager.presence.away(session.task.robot_id)
        if away and not session.paused:
            session.pause(away)
            log.warning("%s", away)
            self.publish()
        elif not away and session.paused:
            session.resume()
            log.info("robot %s is back", session.task.robot_id)
            # a command its absence failed waits no RETRY_SECONDS: a router's client moves to
            # another in milliseconds (docs/deploy.md, Routers are a mesh)
            self.retrying, self.due = False, time.monotonic()
            self._recover()

    def _recover(self) -> None:
        """After a restart of the learner, or the robot's return: the action in flight was
        executed if the robot counted it for this session; if not, the session numbers on from
        the robot's count, and from where the robot is."""
        session = self.session
        state = self._robot_state()
        if state is None:
            return
        if session.executed(state.last_session_id, state.last_sequence):
            self._arrive(state)
            return
        session.abandon()
        self._take_up(state)
        self.publish()

    def _resync(self) -> None:
        """Take up the robot's count of this session's commands."""
        state = self._robot_state()
        if state is not None:
            self._take_up(state)

    def _take_up(self, state: robot_pb2.RobotState) -> None:
        """Number on from the robot's count; a robot elsewhere than the session believed
        ends the episode there (``_rejoin``)."""
        session, before = self.session, self.session.sequence
        cell = self._cell(state)
        if cell is None or self._rejoined(state, cell):
            return
        session.resync(state.last_session_id, state.last_sequence)
        if session.sequence != before:
            log.info(
                "commands numbered on from %d, not %d: the robot last executed %d of session %r",
                session.sequence,
                before,
                state.last_sequence,
                state.last_session_id,
            )

    def _rejoined(self, state: robot_pb2.RobotState, cell: Cell) -> bool:
        """Whether ``state`` is one the session did not expect (``TeachingSession.surprise``),
        and so its episode ended and one begins where the robot is; if not, the robot's boot
        id is taken up."""
        session = self.session
        surprise = session.surprise(state.boot_id, cell)
        if not surprise:
            session.boot_id = state.boot_id
            return False
        session.rejoin(state.boot_id, cell, state.last_session_id, state.last_sequence)
        log.info(
            "%s: episode %d begins at %s, commands numbered on from %d",
            surprise,
            session.episode,
            cell,
            session.sequence,
        )
        return True

    def _robot_state(self) -> robot_pb2.RobotState | None:
        """The robot's state now; None, the problem said, when it does not give it."""
        try:
            return self.manager.robots.state(self.session.task.robot_id)
        except (RobotUnreachable, RobotRefused) as exc:
            self.session.problem = str(exc)
            log.warning("%s", exc)
            return None


class SessionManager:
    def __init__(
        self,
        store: Store,
        robots: Robots,
        translator: TranslatorClient,
        knowledge: KnowledgeClient,
        teaching: Teaching,
        presence: Presence | None = None,
        leasing: Leasing | None = None,
        pool: Pool | None = None,
    ) -> None:
        self.store = store
        self.robots = robots
        self.translator = translator
        self.knowledge = knowledge
        self.outbox = Outbox(store, knowledge)
        self.teaching = teaching
        self._runners: dict[str, _Runner] = {}
        self._by_robot: dict[str, str] = {}
        self._starting: dict[str, Task] = {}  # by session id: admitted, not running yet
        self._lock = threading.Lock()
        self.presence = presence or Presence()  # none: every robot counts as present
        self.presence.listen(self._robot_changed)
        self.leasing = leasing or Leasing()
        self.pool = pool or Pool(DEFAULT_WORKERS)
        self._stopping = threading.Event()  # no more sessions taken up
        self._kept = threading.Event()  # no more leases renewed
        self._starting_leases: dict[str, Lease] = {}  # by session id, while StartTask works
        self._keeper = threading.Thread(target=self._keep, name="leases", daemon=True)

    # --- lifecycle -------------------------------------------------------------------------

    def resume(self) -> int:
        """Drive every active session that no learner drives, and from now on renew this
        learner's leases and take up the sessions of learners that stop renewing theirs; the
        outbox's retries start too. Returns how many sessions were taken up now."""
        self.outbox.start()
        taken = self.take_up()
        self._keeper.start()
        return taken

    def stop(self, timeout: float = STOP_SECONDS) -> None:
        """Stop driving: no more sessions are taken up, and every session's lease is given up
        (kept renewed until its last turn), for another learner to take."""
        self._stopping.set()
        self.outbox.stop()
        with self._lock:
            runners = list(self._runners.values())
        for runner in runners:
            runner.stop()
        deadline = time.monotonic() + timeout
        for runner in runners:
            runner.strand.ended.wait(timeout=max(0.0, deadline - time.monotonic()))
        self._kept.set()
        if self._keeper.is_alive():
            self._keeper.join(timeout=10)
        self.pool.stop()

    def take_up(self) -> int:
        """Drive the active sessions whose robots nobody holds; how many."""
        active = self.store.active_keys("session")
        with self._lock:
            others = [session_id for session_id in active if session_id not in self._runners]
        held = self.store.holders([robot_of(session_id) for session_id in others])
        return sum(self._take(s) for s in others if robot_of(s) not in held)

    def _take(self, session_id: str) -> bool:
        """Drive ``session_id`` if it is active and nobody holds its robot: whether it is
        driven here now (from its checkpoint, the command in flight pending)."""
        with self._lock:
            if self._stopping.is_set() or session_id in self._runners:
                return False
        robot_id = robot_of(session_id)
        if holder(self.store, robot_id) is not None:
            return False  # driven by a learner (perhaps one that died: until its lease ends)
        lease = self._lease(robot_id, session_id)
        if lease is None:
            return False  # another learner was quicker
        raw = self.store.get("session", session_id)  # read under the lease: the latest
        session = None if raw is None else TeachingSession.from_bytes(raw)
        if session is None or session.status == Status.FINISHED:
            self.store.release(lease)  # it finished meanwhile
            return False
        session.take_pending(self.store.get("pending", session_id))
        session.problem = ""
        self._run(session, lease)
        with logged(session.task):
            log.info("session taken up at step %d", session.step)
        return True

    def _lease(self, robot_id: str, session_id: str) -> Lease | None:
        leasing = self.leasing
        return self.store.acquire(
            robot_id, session_id, leasing.owner, leasing.address, leasing.seconds
        )

    def _keep(self) -> None:
        """Renew this learner's leases and take up abandoned sessions, every tick (until
        ``stop`` has seen its sessions' last turns)."""
        while not self._kept.wait(self.leasing.tick):
            try:
                self._renew()
                self.take_up()
            except Exception as exc:  # the store out of reach, say: the next tick tries again
                log.warning("leases not kept this time: %s: %s", type(exc).__name__, exc)

    def _renew(self) -> None:
        with self._lock:
            runners = list(self._runners.values())
            starting = list(self._starting_leases.values())
        runners = [runner for runner in runners if not (runner.lost or runner.closed)]
        leases = [runner.lease for runner in runners]
        # and the leases of StartTasks that wait for their robot or the translator
        renewed = self.store.renew([*leases, *starting], self.leasing.seconds)
        for runner, kept in zip(runners, renewed[: len(runners)], strict=True):
            if not kept:
                runner.lose()

    def owner(self, session_id: str) -> Lease | None:
        """The lease of another learner that drives ``session_id``; None when this learner
        answers for it: it drives it (taking it up first if nobody did: its learner stopped),
        or nobody does (finished, or unknown)."""
        with self._lock:
            if session_id in self._runners:
                return None
        raw = self.store.get("session", session_id)
        if raw is None or TeachingSession.status_of(raw) == Status.FINISHED:
            return None
        lease = holder(self.store, robot_of(session_id))
        if lease is None and self._take(session_id):
            return None
        if lease is None:  # another learner took it up just now, or this one is stopping
            lease = holder(self.store, robot_of(session_id))
        if lease is None or lease.session_id != session_id or lease.owner == self.leasing.owner:
            return None
        return lease

    def _run(self, session: TeachingSession, lease: Lease) -> _Runner:
        runner = _Runner(self, session, lease)
        task = session.task
        self.robots.hold(task.robot_id)  # released by ``evict``
        with self._lock:
            self._runners[task.session_id] = runner
            self._by_robot[task.robot_id] = task.session_id
            self._starting.pop(task.session_id, None)
        runner.start()
        return runner

    def _robot_changed(self, robot_id: str) -> None:
        """The robot came or went (on the presence's thread): its running session looks."""
        with self._lock:
            runner = self._runners.get(self._by_robot.get(robot_id, ""))
        if runner is not None:
            runner.presence_changed()

    def evict(self, runner: _Runner) -> None:
        """Forget a runner that no longer drives its session (the store has its last state):
        release its robot, and its lease unless another learner has taken it."""
        task = runner.session.task
        with self._lock:
            if self._runners.get(task.session_id) is not runner:
                return
            del self._runners[task.session_id]
            if self._by_robot.get(task.robot_id) == task.session_id:
                del self._by_robot[task.robot_id]  # ``latest`` reads the store from now on
            if task.robot_id not in self._by_robot:  # under the lock: no new session's look
                self.presence.forget(task.robot_id)
        self.robots.release(task.robot_id)
        if not runner.lost:
            self.give_up(runner)

    def give_up(self, runner: _Runner) -> None:
        """Release the runner's lease (again: a no-op), for another learner to take."""
        try:
            self.store.release(runner.lease)
        except Unavailable as exc:  # it runs out by itself
            log.warning("the lease of robot %s was not given up: %s", runner.lease.robot_id, exc)

    def note_pending(self, session: TeachingSession, lease: Lease) -> None:
        """The command about to leave, in its small record (``TeachingSession.take_pending``),
        fenced as a checkpoint is."""
        self.store.put("pending", session.task.session_id, session.pending_record(), fence=lease)

    def checkpoint(self, session: TeachingSession, lease: Lease) -> None:
        """The session's state, written while ``lease`` is its robot's latest (LeaseLost)."""
        active = session.status != Status.FINISHED
        with metrics.CHECKPOINT_SECONDS.time():
            self.store.put(
                "session", session.task.session_id, session.to_bytes(), active=active, fence=lease
            )

    def statuses(self) -> Counter[Status]:
        """How many sessions this learner drives, by the status a trainer sees."""
        with self._lock:
            runners = list(self._runners.values())
        return Counter(runner.snapshot.status for runner in runners)

    # --- requests ------------------------------------------------------------------------

    def start(self, task: Task) -> Snapshot:
        with logged(task):
            return self._start(task)

    def _start(self, task: Task) -> Snapshot:
        self._admit(task)
        try:
            if not self.presence.here(task.robot_id, ROBOT_PRESENCE_SECONDS):
                raise UnknownRobot(
                    f"robot {quote(task.robot_id)} is not on the bus: no liveliness token of it "
                    f"({alive_keys(ROBOT)}) within {ROBOT_PRESENCE_SECONDS:g} s"
                )
            self._no_session_left(task.robot_id)
            lease = self._lease(task.robot_id, task.session_id)
            if lease is None:
                raise SessionError(self._busy_elsewhere(task.robot_id))
            with self._lock:
                self._starting_leases[task.session_id] = lease  # renewed while it starts
            try:
                with self.robots.held(task.robot_id):
                    return self._begin(task, lease)
            except BaseException:
                with contextlib.suppress(Exception):  # it runs out by itself
                    self.store.release(lease)
                raise
        finally:
            with self._lock:
                self._starting.pop(task.session_id, None)
                self._starting_leases.pop(task.session_id, None)

    def _no_session_left(self, robot_id: str) -> None:
        """SessionError when the robot's latest session is still active: its learner stopped
        and nobody took it up yet, so this learner does (it goes on, and the robot is busy)."""
        latest = self.store.get("latest", robot_id)
        if latest is None:
            return
        session_id = latest.decode()
        raw = self.store.get("session", session_id)
        if raw is None or TeachingSession.status_of(raw) == Status.FINISHED:
            return
        if self._take(session_id):
            raise SessionError(
                f"robot {quote(robot_id)} is busy with session {session_id}, taken up here now "
                "that its learner stopped: finish it first"
            )

    def _admit(self, task: Task) -> None:
        """Count ``task`` as one of its robot's and its trainer's while it starts: SessionError
        when the robot is busy, ResourceExhausted when the trainer runs as many sessions here
        as one may."""
        limit = self.teaching.trainer_sessions
        with self._lock:
            active = [
                runner.session.task
                for runner in self._runners.values()
                if runner.snapshot.status != Status.FINISHED
            ]
            active += self._starting.values()
            busy = next((t.session_id for t in active if t.robot_id == task.robot_id), None)
            if busy is not None:
                raise SessionError(
                    f"robot {quote(task.robot_id)} is busy with session {busy}: finish it first"
                )
            if sum(t.trainer == task.trainer for t in active) >= limit:
                raise ResourceExhausted(
                    f"trainer {quote(task.trainer)} runs {limit} sessions on this learner, as "
                    "many as one trainer may (LING_LEARNER_TRAINER_SESSIONS): finish one first"
                )
            self._starting[task.session_id] = task

    def _busy_elsewhere(self, robot_id: str) -> str:
        lease = holder(self.store, robot_id)
        which = "another session"
        if lease is not None:
            which = f"session {lease.session_id} on the learner at {lease.address or '(none)'}"
        return (
            f"robot {quote(robot_id)} is busy with {which}: "
            f"finish it first (a learner that stopped frees its robots within "
            f"{self.leasing.seconds:g} s)"
        )

    def _begin(self, task: Task, lease: Lease) -> Snapshot:
        """The session of ``task``, asked of the robot and the peers, checkpointed, running."""
        try:
            env = self.robots.environment(task.robot_id)
        except RobotUnreachable as exc:
            raise UnknownRobot(str(exc)) from None
        state = self.robots.state(task.robot_id)
        if state.fleet != task.fleet:
            raise PermissionDenied(
                f"robot {task.robot_id} belongs to fleet {state.fleet or '(none)'}, not to "
                f"{task.fleet}: this learner does not teach it"
            )
        names = sorted(env.propositions)
        understood: Understood | None = None
        if self.teaching.top_p:
            try:
                understood = self.translator.translate(task.command, names, self.teaching.top_p)
            except PeerUnavailable as exc:
                log.warning("teaching without translations: %s", exc)
        matches: list[Match] = []
        if self.teaching.top_k:
            try:
                matches = self.knowledge.lookup(
                    task.command, task.trainer, task.fleet, env.name, self.teaching.top_k
                )
            except PeerUnavailable as exc:
                log.warning("teaching without knowledge: %s", exc)
        known, rounds = self.curriculum(task.robot_id, env.propositions)
        translated = usable(understood.formulas, env) if understood else []
        matches = [m for m in matches if usable([m.formula], env)]
        if understood is not None and not any(m.score >= RECALL for m in matches):
            understood.check_places("command", task.robot_id, env)  # unless taught it, nearly
        session = TeachingSession.create(
            replace(task, round=rounds),
            env,
            (state.cell.x, state.cell.y),
            known,
            translated,
            matches,
            boot_id=state.boot_id,
        )
        log.info(
            "the robot learns %r from %d hypotheses (%d translated, %d known, %d of them "
            "unconfirmed: hypotheses only)",
            task.command,
            len(session.learner.formulas),
            len(translated),
            len(matches),
            sum(not m.trusted for m in matches),
        )
        # the robot's latest first: a session active in the store is always a robot's latest
        self.store.put("latest", task.robot_id, task.session_id.encode())
        self.checkpoint(session, lease)
        metrics.HYPOTHESES.observe(len(session.learner.formulas))
        return self._run(session, lease).snapshot

    def curriculum(self, robot_id: str, propositions: Any) -> tuple[list[Formula], int]:
        """K_i of the robot's curriculum (the propositions, then what it learned, sec. 4.2),
        and i: how many tasks it learned."""
        raw = self.store.get("robot", robot_id)
        if raw is None:
            return basic_knowledge(propositions), 0
        record = json.loads(raw)
        # normal form: what it learned before formulas were normalized compares as it does now
        return [normal_form(parse(t)) for t in record["known"]], int(record["rounds"])

    def _runner(self, session_id: str) -> _Runner:
        with self._lock:
            runner = self._runners.get(session_id)
        if runner is None:
            if self.get(session_id).status == Status.FINISHED:  # evicted: the store has it
                raise SessionError(f"session {quote(session_id)} is finished")
            raise UnknownSession(f"no session {quote(session_id)} on this learner")
        return runner

    def latest(self, robot_id: str) -> str:
        """The id of the robot's latest session."""
        with self._lock:
            session_id = self._by_robot.get(robot_id)
        if session_id is None:
            raw = self.store.get("latest", robot_id)
            if raw is None:
                raise UnknownSession(f"robot {quote(robot_id)} has had no session")
            session_id = raw.decode()
        return session_id

    def get(self, session_id: str) -> Snapshot:
        with self._lock:
            runner = self._runners.get(session_id)
        if runner is not None:
            return runner.snapshot
        raw = self.store.get("session", session_id)
        if raw is None:
            raise UnknownSession(f"no session {quote(session_id)}")
        return Snapshot.of(TeachingSession.from_bytes(raw))

    def feedback(
        self,
        session_id: str,
        value: float | None,
        text: str | None,
        step: int,
        judged: float | None = None,
    ) -> Snapshot:
        """Feedback about ``step`` (0: the one the trainer's reaction points at), given at
        ``judged`` (time.time(); now when None, before any wait for translation or a turn)."""
        judged = time.time() if judged is None else judged
        runner = self._runner(session_id)
        said = None if text is None else reply(text)
        if said is not None and runner.call(
            lambda s: self._answer_if_asked(s, said), self.teaching.robot_timeout * 2
        ):
            metrics.FEEDBACK.labels("answer").inc()
            return runner.snapshot
        if text is not None:
            task = runner.session.task
            names = sorted(runner.session.env.propositions)
            understood = self.translator.translate(
                text, names, self.teaching.top_q, task.praise, task.blame
            )
            if understood.kind == Kind.PRAISE:
                value = 1.0
            elif understood.kind == Kind.BLAME:
                value = -1.0
            else:
                understood.check_places("text", task.robot_id, runner.session.env)
                _credited(
                    "instruction",
                    lambda: runner.call(
                        lambda s: s.instruct(
                            understood.formulas, step, understood.log_probabilities, judged
                        ),
                        self.teaching.robot_timeout,
                    ),
                )
                return runner.snapshot
        assert value is not None
        signal = value
        _credited(
            metrics.feedback_kind(signal),
            lambda: runner.call(
                lambda s: s.feedback(signal, step, judged), self.teaching.robot_timeout
            ),
        )
        return runner.snapshot

    def finish(self, session_id: str) -> Snapshot:
        runner = self._runner(session_id)
        runner.call(self._finish, self.teaching.robot_timeout * 2)
        return runner.snapshot

    def _finish(self, session: TeachingSession) -> None:
        self._conclude(session, session.finish())

    def answer(self, session_id: str, yes: bool) -> Snapshot:
        runner = self._runner(session_id)
        _credited(
            "answer",
            lambda: runner.call(
                lambda s: self._conclude(s, s.answer(yes)), self.teaching.robot_timeout * 2
            ),
        )
        return runner.snapshot

    def _answer_if_asked(self, session: TeachingSession, yes: bool) -> bool:
        """A yes or no said: the answer to the robot's question if it asks one (decided in
        the session's turn, so a Finish meanwhile is seen), else False: words to translate."""
        if session.status != Status.ASKING:
            return False
        self._conclude(session, session.answer(yes))
        return True

    def _conclude(self, session: TeachingSession, restart: Cell | None) -> None:
        """After a finish signal or an answer: restart where the session asks, remember what it
        learned, or (asking) wait for the answer."""
        if restart is not None:
            self._place(session, restart)
        elif session.status == Status.FINISHED:
            self._remember(session)

    def replace(self, session_id: str, cell: Cell) -> Snapshot:
        runner = self._runner(session_id)
        try:
            runner.session.env.check_cell(cell)
        except EnvironmentSpecError as exc:
            raise InvalidArgument("cell", str(exc)) from None
        runner.call(lambda s: self._place(s, cell), self.teaching.robot_timeout * 2)
        return runner.snapshot

    def _place(self, session: TeachingSession, cell: Cell) -> None:
        if session.paused:  # at once, rather than after the robot timeout
            raise RobotUnreachable(session.paused)
        try:
            arrived = self.robots.place(session.task.robot_id, cell)
        except (RobotUnreachable, RobotRefused) as exc:
            session.problem = str(exc)
            raise
        session.problem = ""
        session.begin_episode(arrived)

    def _remember(self, session: TeachingSession) -> None:
        """The learned pair goes to knowledge (now, or from the outbox once knowledge is back),
        and joins the robot's curriculum (K_{i+1})."""
        task = session.task
        known, rounds = self.curriculum(task.robot_id, session.env.propositions)
        for i, text in enumerate(session.learned):
            formula = parse(text)
            if formula not in known:
                known.append(formula)
            pair = Pair(
                task.command,
                to_infix(formula),
                session.env.name,
                task.trainer,
                task.robot_id,
                task.fleet,
                task.share,
            )
            try:
                if not self.outbox.send(f"{task.session_id}/{i}", pair):
                    session.problem = "knowledge is out of reach: the learned pair is stored later"
            except PeerRejected as exc:
                session.problem = f"the learned pair was not stored: {exc}"
                log.error("%s", session.problem)
        record = {"known": [to_infix(f) for f in known], "rounds": rounds + 1}
        self.store.put("robot", task.robot_id, json.dumps(record).encode())
        metrics.TASKS_LEARNED.inc()
        metrics.FEEDBACK_PER_LEARNED_TASK.observe(session.feedback_count)
        log.info(
            "the robot learned %r -> %s",
            task.command,
            " | ".join(session.learned),
        )

    def watch(self, session_id: str, cancelled: threading.Event) -> Iterator[Snapshot | StepRecord]:
        """The session now, then every step and change until it finishes or ``cancelled``."""
        with self._lock:
            runner = self._runners.get(session_id)
        if runner is None:
            yield self.get(session_id)
            return
        events: queue.Queue[Event] = queue.Queue()
        with runner.lock:
            runner.watchers.append(events)
            first = runner.snapshot
        try:
            yield first
            if first.status == Status.FINISHED:
                return
            while not cancelled.is_set():
                try:
                    event = events.get(timeout=0.5)
                except queue.Empty:
                    continue
                if event is None:
                    return
                if isinstance(event, _Moved):
                    raise Unavailable(f"session {session_id} moved to another learner: watch again")
                yield event
        finally:
            with runner.lock:
                runner.watchers.remove(events)


def _credited(kind: str, apply: Callable[[], object]) -> None:
    """Apply one feedback signal of ``kind``, counted as credited or as refused and why."""
    try:
        apply()
    except LateFeedback:
        metrics.FEEDBACK_REFUSED.labels("late").inc()
        raise
    except WrongStep:
        metrics.FEEDBACK_REFUSED.labels("wrong_step").inc()
        raise
    except NotAsked:
        metrics.FEEDBACK_REFUSED.labels("not_asked").inc()
        raise
    except SessionError:
        metrics.FEEDBACK_REFUSED.labels("not_running").inc()
        raise
    metrics.FEEDBACK.labels(kind).inc()


def _logged_failure(future: Future[None]) -> None:
    exc = future.exception()
    if exc is not None:
        log.error("while looking for the robot", exc_info=exc)


def usable(formulas: Sequence[Formula], env: Environment) -> list[Formula]:
    """The candidates that make hypotheses: small enough, over the environment's propositions,
    with a specification automaton within its limits (solving here also fills the cache)."""
    kept = []
    for formula in formulas:
        if size(formula) > MAX_CANDIDATE_NODES or not propositions(formula) <= set(
            env.propositions
        ):
            log.info("candidate %s left out: too large or about unknown things", to_infix(formula))
            continue
        try:
            solve(formula, env)
        except FormulaError as exc:
            log.info("candidate %s left out: %s", to_infix(formula), exc)
            continue
        kept.append(formula)
    return kept


def logged(task: Task) -> AbstractContextManager[None]:
    """The log context of a session: its robot, id and trainer on every line inside."""
    return log_context(robot_id=task.robot_id, session_id=task.session_id, trainer=task.trainer)


def new_session_id(robot_id: str) -> str:
    return f"{robot_id}-{uuid.uuid4().hex[:8]}"


def robot_of(session_id: str) -> str:
    """The robot of a session id that ``new_session_id`` made."""
    return session_id.rpartition("-")[0]
