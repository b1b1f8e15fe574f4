"""The robot on the bus: one body bridged to Zenoh (docs/design.md, Messages).

* subscribes to ``ling/v1/robot/<id>/action`` (ActionCommand) and executes the commands in the
  order they arrive; commands that arrive while the robot moves wait in a bounded queue;
* publishes an ActionResult on ``.../result`` for every command, refused ones included, and a
  RobotState on ``.../state`` after every action and every ``state_period`` seconds;
* answers ``.../env`` with the Environment, ``.../state`` with the RobotState now, and
  ``.../camera`` with a PNG of the head camera;
* ``.../place`` takes a Cell: the robot is picked up and put there (a trainer's hands in the
  simulation, sec. 4.3.7's restarts), answered with the RobotState after it, in order with the
  queued commands;
* is alive on the bus as ``ling/v1/alive/robot-adapter/<id>`` (the token of ``ling.service``);
* says in every RobotState a ``boot_id`` drawn when the bridge is made, once per process: a
  learner that sees another one knows the robot restarted (at its start cell, counting anew).

Refused with a reason (status REFUSED, nothing moves): a payload that is not an ActionCommand,
another robot's id, a session id longer than ``MAX_SESSION_ID``, an unknown action, a sequence
number out of order or out of range (``Numbering``), and a command beyond the queue limit; what
the refusal says quotes the command's ids (``ling.errors.quote``), never whole. Zenoh callbacks
never run here: every declaration uses a FIFO channel read by this bridge's own threads, and
only the worker thread touches the body.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh
from google.protobuf.message import DecodeError
from google.protobuf.timestamp_pb2 import Timestamp
from opentelemetry import context
from opentelemetry.trace import SpanKind

from ling import tracing
from ling.bus import (
    PROTOBUF,
    RELIABLE,
    action_from_proto,
    cell_to_proto,
    environment_to_proto,
    publish,
    reply,
    robot_key,
    serve_channel,
)
from ling.env import Action, Cell
from ling.errors import InvalidArgument, quote
from ling.limits import MAX_SEQUENCE_GAP, MAX_SESSION_ID, check_name
from ling.robot.v1 import robot_pb2
from robot_adapter import metrics
from robot_adapter.body import Body, NoCamera, Outcome, Status

log = logging.getLogger(__name__)

_STATUS = {
    Status.DONE: robot_pb2.ACTION_STATUS_DONE,
    Status.BLOCKED: robot_pb2.ACTION_STATUS_BLOCKED,
    Status.TIMED_OUT: robot_pb2.ACTION_STATUS_TIMED_OUT,
}


class Numbering:
    """Which sequence numbers the robot takes: it counts one session's commands at a time.

    A command of the session counted must lie above the last one accepted of it, by at most
    ``MAX_SEQUENCE_GAP``: duplicates and reordering are refused, and so is a jump, so that no
    forged number can put the count out of a learner's reach. A command of another session
    starts that session's count from 0: a foreign command cannot wedge the session that comes
    back after it (its learner resynchronises from the RobotState, docs/robot-adapter.md).
    """

    def __init__(self) -> None:
        self.session_id = ""
        self.last = 0  # the last sequence number accepted of ``session_id``

    def refusal(self, session_id: str, sequence: int) -> str | None:
        """Why the robot refuses the number, or None when it takes it."""
        if session_id == self.session_id:
            last, where = self.last, f"the last accepted of session {quote(session_id)}"
        else:
            last, where = 0, f"where the count of session {quote(session_id)}, new here, starts"
        if sequence <= last:
            return f"sequence {sequence} is not above {last}, {where} (duplicate or out of order)"
        if sequence - last > MAX_SEQUENCE_GAP:
            return f"sequence {sequence} jumps more than {MAX_SEQUENCE_GAP} past {last}, {where}"
        return None

    def accept(self, session_id: str, sequence: int) -> None:
        self.session_id, self.last = session_id, sequence


@dataclass(frozen=True)
class _Work:
    command: robot_pb2.ActionCommand | None = None
    action: Action | None = None
    camera: zenoh.Query | None = None
    place: tuple[zenoh.Query, Cell] | None = None
    #: The trace the work belongs to (its message's: it is made on the thread that handles the
    #: message), for the worker thread to continue.
    trace: context.Context = field(default_factory=context.get_current)


class RobotBridge:
    """Runs until ``stop()``; ``start()`` returns once everything is declared."""

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        body: Body,
        state_period: float = 1.0,
        queue_limit: int = 16,
        fleet: str = "home",
    ) -> None:
        self.session = session
        self.robot_id = robot_id
        self.body = body
        self.state_period = state_period
        self.queue_limit = queue_limit
        self._work: queue.Queue[_Work | None] = queue.Queue()
        self._stopping = threading.Event()
        self._lock = threading.Lock()  # guards the fields below
        self._numbering = Numbering()
        self._executed = ("", 0)  # session and sequence number of the last command executed
        self._steps = 0
        self.fleet = fleet
        self.boot_id = uuid.uuid4().hex
        self._state = robot_pb2.RobotState()
        self._threads: list[threading.Thread] = []

    def key(self, topic: str) -> str:
        return robot_key(self.robot_id, topic)

    def start(self) -> None:
        s = self.session
        self._state_pub = s.declare_publisher(self.key("state"), encoding=PROTOBUF)
        self._result_pub = s.declare_publisher(
            self.key("result"), encoding=PROTOBUF, congestion_control=RELIABLE
        )  # a state may be dropped (a newer one comes), a result may not
        self._refresh_state()
        actions = s.declare_subscriber(self.key("action"))
        env_queries = s.declare_queryable(self.key("env"))
        camera_queries = s.declare_queryable(self.key("camera"))
        state_queries = s.declare_queryable(self.key("state"))
        place_queries = s.declare_queryable(self.key("place"))
        self._undeclare: list[Callable[[], None]] = [
            actions.undeclare,
            env_queries.undeclare,
            camera_queries.undeclare,
            state_queries.undeclare,
            place_queries.undeclare,
        ]
        self._threads = [
            serve_channel(actions.handler, self._on_command, self.key("action"), log),
            serve_channel(env_queries.handler, self._on_env_query, self.key("env"), log),
            serve_channel(camera_queries.handler, self._on_camera_query, self.key("camera"), log),
            serve_channel(state_queries.handler, self._on_state_query, self.key("state"), log),
            serve_channel(place_queries.handler, self._on_place_query, self.key("place"), log),
        ]
        for name, target in (("worker", self._worker), ("heartbeat", self._heartbeat)):
            thread = threading.Thread(target=target, name=f"robot-adapter-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        self._publish_state()
        log.info(
            "robot %s ready in %s at cell %s, boot %s",
            self.robot_id,
            self.body.env.name,
            self.body.cell(),
            self.boot_id,
        )

    def stop(self) -> None:
        self._stopping.set()
        self._work.put(None)
        for undeclare in self._undeclare:
            undeclare()
        for thread in self._threads:
            thread.join(timeout=5)

    # --- reading channels ---------------------------------------------------------------

    def _on_command(self, sample: zenoh.Sample) -> None:
        try:
            command = robot_pb2.ActionCommand.FromString(sample.payload.to_bytes())
        except DecodeError as exc:
            self._refuse(
                robot_pb2.ActionCommand(robot_id=self.robot_id),
                f"payload is not an ActionCommand: {exc}",
            )
            return
        action = action_from_proto(command.action)
        with self._lock:
            reason = self._check(command, action)
            if reason is None:
                self._numbering.accept(command.session_id, command.sequence)
        if reason is not None:
            self._refuse(command, reason)
            return
        self._work.put(_Work(command=command, action=action))

    def _check(self, command: robot_pb2.ActionCommand, action: Action | None) -> str | None:
        if command.robot_id != self.robot_id:
            return f"command for robot {quote(command.robot_id)} reached robot {self.robot_id!r}"
        try:  # no learner makes a longer one
            check_name("session_id", command.session_id, required=False, limit=MAX_SESSION_ID)
        except InvalidArgument as exc:
            return str(exc)
        if action is None:
            return f"unknown action {command.action}"
        reason = self._numbering.refusal(command.session_id, command.sequence)
        if reason is not None:
            return reason
        if self._work.qsize() >= self.queue_limit:
            return f"{self._work.qsize()} commands already wait; the limit is {self.queue_limit}"
        return None

    def _on_env_query(self, query: zenoh.Query) -> None:
        with query:
            reply(query, self.key("env"), environment_to_proto(self.body.env).SerializeToString())

    def _on_camera_query(self, query: zenoh.Query) -> None:
        self._work.put(_Work(camera=query))  # the worker owns the body

    def _on_state_query(self, query: zenoh.Query) -> None:
        with query, self._lock:
            reply(query, self.key("state"), self._state.SerializeToString())

    def _on_place_query(self, query: zenoh.Query) -> None:
        try:
            message = robot_pb2.Cell.FromString(
                query.payload.to_bytes() if query.payload is not None else b""
            )
            cell = (message.x, message.y)
            self.body.env.check_cell(cell)
        except (DecodeError, ValueError) as exc:
            with query:
                query.reply_err(f"cannot place the robot: {exc}")
            return
        self._work.put(_Work(place=(query, cell)))

    # --- the worker: the only thread that touches the body -------------------------------

    def _worker(self) -> None:
        while (work := self._work.get()) is not None:
            with tracing.continued(work.trace):
                if work.camera is not None:
                    self._answer_camera(work.camera)
                elif work.place is not None:
                    self._place(*work.place)
                elif work.command is not None and work.action is not None:
                    with tracing.span("robot execute", SpanKind.CONSUMER):
                        self._execute(work.command, work.action)

    def _execute(self, command: robot_pb2.ActionCommand, action: Action) -> None:
        before = self.body.cell()
        started = time.perf_counter()
        outcome = self.body.execute(action)
        took = time.perf_counter() - started
        metrics.ACTIONS.labels(outcome.status.name.lower()).inc()
        metrics.ACTION_SECONDS.observe(took)
        if outcome.physics_seconds > 0 and took > 0:
            metrics.REAL_TIME_FACTOR.set(outcome.physics_seconds / took)
        with self._lock:
            self._steps += 1
            self._executed = (command.session_id, command.sequence)
        state = self._refresh_state()
        log.info(
            "robot %s seq %d %s %s -> %s: %s %s",
            self.robot_id,
            command.sequence,
            action.name,
            before,
            self.body.cell(),
            outcome.status.value,
            outcome.reason,
        )
        self._publish_result(command, outcome, state)
        self._publish_state()

    def _place(self, query: zenoh.Query, cell: Cell) -> None:
        with query:
            self.body.place(cell)
            state = self._refresh_state()
            log.info("robot %s placed at %s", self.robot_id, cell)
            reply(query, self.key("place"), state.SerializeToString())
        self._publish_state()

    def _answer_camera(self, query: zenoh.Query) -> None:
        with query:
            try:
                png = self.body.camera_png(320, 240)
            except NoCamera as exc:
                query.reply_err(str(exc))
                return
            reply(query, self.key("camera"), png, zenoh.Encoding.IMAGE_PNG)

    # --- publishing -------------------------------------------------------------------

    def _refresh_state(self) -> robot_pb2.RobotState:
        pose, cell = self.body.pose(), self.body.cell()
        with self._lock:
            self._state = robot_pb2.RobotState(
                robot_id=self.robot_id,
                cell=cell_to_proto(cell),
                heading=pose.heading,
                propositions=sorted(self.body.env.label(cell)),
                step=self._steps,
                last_sequence=self._executed[1],
                x_m=pose.x,
                y_m=pose.y,
                last_session_id=self._executed[0],
                fleet=self.fleet,
                boot_id=self.boot_id,
            )
            return self._state

    def _publish_state(self) -> None:
        with self._lock:
            state = robot_pb2.RobotState()
            state.CopyFrom(self._state)
        now = Timestamp()
        now.GetCurrentTime()
        state.time.CopyFrom(now)
        publish(self._state_pub, state.SerializeToString())

    def _publish_result(
        self, command: robot_pb2.ActionCommand, outcome: Outcome, state: robot_pb2.RobotState
    ) -> None:
        result = robot_pb2.ActionResult(
            robot_id=self.robot_id,
            sequence=command.sequence,
            status=_STATUS[outcome.status],
            reason=outcome.reason,
            state=state,
            session_id=command.session_id,
        )
        publish(self._result_pub, result.SerializeToString())

    def _refuse(self, command: robot_pb2.ActionCommand, reason: str) -> None:
        log.warning(
            "robot %s refused seq %d of session %s: %s",
            self.robot_id,
            command.sequence,
            quote(command.session_id),
            reason,
        )
        with self._lock:
            state = robot_pb2.RobotState()
            state.CopyFrom(self._state)
        result = robot_pb2.ActionResult(
            robot_id=self.robot_id,
            sequence=command.sequence,
            status=robot_pb2.ACTION_STATUS_REFUSED,
            reason=reason,
            state=state,
            # whose command it was, for its learner; an id no learner makes is not sent back
            session_id=command.session_id if len(command.session_id) <= MAX_SESSION_ID else "",
        )
        metrics.ACTIONS.labels("refused").inc()
        publish(self._result_pub, result.SerializeToString())

    def _heartbeat(self) -> None:
        while not self._stopping.wait(self.state_period):
            self._publish_state()
