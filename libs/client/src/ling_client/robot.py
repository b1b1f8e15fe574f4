"""A robot adapter's API on the bus (Zenoh): its environment, state, placing, and actions.

``environment``, ``state`` and ``place`` ask the robot's queryables; ``execute`` publishes an
ActionCommand and waits for the ActionResult of its session and sequence number (another
session's command of the same number, a forged one say, is not taken for it), or until an
``abort`` future completes (a learner's: the robot left the bus). A robot that does not answer
within the timeout, or an abort, raises ``RobotUnreachable``; one that refuses raises
``RobotRefused`` with its reason. Results are read by a ``ResultFeed`` (never in a Zenoh
callback) and handed to the waiting caller: the client's own, or one feed that a caller driving
many robots shares among their clients (one subscriber and one thread, not one per robot).
"""

from __future__ import annotations

import logging
import threading
from concurrent.futures import FIRST_COMPLETED, Future, wait
from typing import Any

import zenoh
from google.protobuf.message import DecodeError

from ling.bus import (
    PREFIX,
    action_to_proto,
    ask,
    cell_to_proto,
    environment_from_proto,
    put,
    robot_key,
    serve_channel,
)
from ling.env import Action, Cell, Environment
from ling.errors import FailedPrecondition, Unavailable
from ling.robot.v1 import robot_pb2
from ling_client.closing import Closing

log = logging.getLogger(__name__)


class RobotUnreachable(Unavailable):
    """The robot did not answer in time: it is not on the bus, or not routed yet."""


class RobotRefused(FailedPrecondition):
    """The robot answered with a refusal or an error."""


class ResultFeed(Closing):
    """The ActionResults of one robot (``robot_id``) or of every robot (``"*"``), read on one
    thread and handed to whoever expects them: by the robot its key names (a robot publishes
    on its own key only, the router's access control sees to it), the session and the
    sequence number. Subscribed when made, before any command it is to answer is sent."""

    def __init__(self, session: zenoh.Session, robot_id: str = "*") -> None:
        self._waiting: dict[tuple[str, str, int], Future[robot_pb2.ActionResult]] = {}
        self._lock = threading.Lock()
        key = robot_key(robot_id, "result") if robot_id != "*" else f"{PREFIX}/robot/*/result"
        self._results = session.declare_subscriber(key)
        serve_channel(self._results.handler, self._on_result, key, log)

    def close(self) -> None:
        self._results.undeclare()

    def expect(
        self, robot_id: str, session_id: str, sequence: int
    ) -> Future[robot_pb2.ActionResult]:
        """The result to come of the robot's command ``sequence`` of ``session_id``."""
        future: Future[robot_pb2.ActionResult] = Future()
        with self._lock:
            self._waiting[robot_id, session_id, sequence] = future
        return future

    def forget(self, robot_id: str, session_id: str, sequence: int) -> None:
        with self._lock:
            self._waiting.pop((robot_id, session_id, sequence), None)

    def _on_result(self, sample: zenoh.Sample) -> None:
        robot_id = str(sample.key_expr).split("/")[-2]
        try:
            result = robot_pb2.ActionResult.FromString(sample.payload.to_bytes())
        except DecodeError:
            log.warning("malformed ActionResult on %s", sample.key_expr)
            return
        with self._lock:
            future = self._waiting.pop((robot_id, result.session_id, result.sequence), None)
        if future is not None:
            future.set_result(result)


class RobotClient(Closing):
    """One robot, through a Zenoh session the caller owns; its results come from ``feed``
    (the caller's, shared) or from a feed of its own, which ``close()`` ends."""

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        timeout: float = 10.0,
        feed: ResultFeed | None = None,
    ) -> None:
        self.session, self.robot_id, self.timeout = session, robot_id, timeout
        self._own_feed = feed is None
        self._feed = ResultFeed(session, robot_id) if feed is None else feed

    def close(self) -> None:
        if self._own_feed:
            self._feed.close()

    def ask(self, topic: str, payload: bytes = b"") -> bytes:
        """The robot's answer on ``topic`` (env, state, place, camera); asks until answered, for
        a robot that just joined may not be routed yet."""
        key = robot_key(self.robot_id, topic)
        reply = ask(self.session, key, payload, self.timeout)
        if reply is None:
            raise RobotUnreachable(
                f"robot {self.robot_id} did not answer on {key} within {self.timeout:g} s: "
                "is it up?"
            )
        if reply.ok is not None:
            return bytes(reply.ok.payload.to_bytes())
        reason = reply.err.payload.to_string() if reply.err is not None else "no reason"
        raise RobotRefused(f"robot {self.robot_id}: {reason}")

    def environment(self) -> Environment:
        return environment_from_proto(robot_pb2.Environment.FromString(self.ask("env")))

    def state(self) -> robot_pb2.RobotState:
        return robot_pb2.RobotState.FromString(self.ask("state"))

    def place(self, cell: Cell) -> robot_pb2.RobotState:
        """Pick the robot up and put it in ``cell``; its state there."""
        return robot_pb2.RobotState.FromString(
            self.ask("place", cell_to_proto(cell).SerializeToString())
        )

    def execute(
        self, action: Action, sequence: int, session_id: str, abort: Future[str] | None = None
    ) -> robot_pb2.ActionResult:
        """Send one command and wait for its result; BLOCKED and TIMED_OUT are results too.
        ``abort`` completing, with a reason, ends the wait at once."""
        future = self._feed.expect(self.robot_id, session_id, sequence)
        command = robot_pb2.ActionCommand(
            robot_id=self.robot_id,
            action=action_to_proto(action),  # type: ignore[arg-type]
            sequence=sequence,
            session_id=session_id,
        )
        key = robot_key(self.robot_id, "action")
        put(self.session, key, command.SerializeToString())
        ends: list[Future[Any]] = [future] if abort is None else [future, abort]
        wait(ends, self.timeout, FIRST_COMPLETED)
        if not future.done():
            self._feed.forget(self.robot_id, session_id, sequence)
            if abort is not None and abort.done():
                raise RobotUnreachable(f"command {sequence} not answered: {abort.result()}")
            raise RobotUnreachable(
                f"robot {self.robot_id} gave no result for command {sequence} within "
                f"{self.timeout:g} s"
            )
        result = future.result()
        if result.status == robot_pb2.ACTION_STATUS_REFUSED:
            raise RobotRefused(f"robot {self.robot_id} refused command {sequence}: {result.reason}")
        return result
