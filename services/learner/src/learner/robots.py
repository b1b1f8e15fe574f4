"""The robots as the learner sees them: Zenoh requests to any robot adapter (DESIGN.md, Messages).

``environment`` and ``state`` ask the robot's queryables, ``place`` picks it up and puts it in a
cell, ``execute`` publishes an ActionCommand and waits for the ActionResult of its sequence
number. A robot that does not answer within the timeout raises ``RobotUnreachable``; one that
refuses a command raises ``RobotRefused`` with its reason. Results are read on a thread of our
own per robot (never in a Zenoh callback) and handed to the waiting caller.
"""

from __future__ import annotations

import logging
import threading
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout

import zenoh
from google.protobuf.message import DecodeError

from ling.bus import (
    PROTOBUF,
    action_to_proto,
    ask,
    cell_to_proto,
    environment_from_proto,
    robot_key,
    serve_channel,
)
from ling.env import Action, Cell, Environment
from ling.v1 import common_pb2

log = logging.getLogger(__name__)


class RobotUnreachable(RuntimeError):
    """The robot did not answer in time: it is not on the bus, or not routed yet."""


class RobotRefused(RuntimeError):
    """The robot answered with a refusal or an error."""


class _Results:
    """The result feed of one robot, matched to waiting commands by sequence number."""

    def __init__(self, session: zenoh.Session, robot_id: str) -> None:
        self.waiting: dict[int, Future[common_pb2.ActionResult]] = {}
        self.lock = threading.Lock()
        self.subscriber = session.declare_subscriber(robot_key(robot_id, "result"))
        serve_channel(self.subscriber.handler, self._on_result, robot_key(robot_id, "result"), log)

    def _on_result(self, sample: zenoh.Sample) -> None:
        try:
            result = common_pb2.ActionResult.FromString(sample.payload.to_bytes())
        except DecodeError:
            log.warning("malformed ActionResult on %s", sample.key_expr)
            return
        with self.lock:
            future = self.waiting.pop(result.sequence, None)
        if future is not None:
            future.set_result(result)

    def expect(self, sequence: int) -> Future[common_pb2.ActionResult]:
        future: Future[common_pb2.ActionResult] = Future()
        with self.lock:
            self.waiting[sequence] = future
        return future

    def forget(self, sequence: int) -> None:
        with self.lock:
            self.waiting.pop(sequence, None)


class Robots:
    def __init__(self, session: zenoh.Session, timeout: float) -> None:
        self.session = session
        self.timeout = timeout
        self._results: dict[str, _Results] = {}
        self._lock = threading.Lock()

    def close(self) -> None:
        with self._lock:
            for results in self._results.values():
                results.subscriber.undeclare()
            self._results.clear()

    def _ask(self, robot_id: str, topic: str, payload: bytes = b"") -> bytes:
        """Query until answered: a robot that just joined may not be routed yet."""
        key = robot_key(robot_id, topic)
        reply = ask(self.session, key, payload, self.timeout)
        if reply is None:
            raise RobotUnreachable(
                f"robot {robot_id} did not answer on {key} within {self.timeout:g} s: is it up?"
            )
        if reply.ok is not None:
            return bytes(reply.ok.payload.to_bytes())
        reason = reply.err.payload.to_string() if reply.err is not None else "no reason"
        raise RobotRefused(f"robot {robot_id}: {reason}")

    def environment(self, robot_id: str) -> Environment:
        self._feed(robot_id)  # subscribe before the first command can be sent
        return environment_from_proto(common_pb2.Environment.FromString(self._ask(robot_id, "env")))

    def state(self, robot_id: str) -> common_pb2.RobotState:
        return common_pb2.RobotState.FromString(self._ask(robot_id, "state"))

    def place(self, robot_id: str, cell: Cell) -> Cell:
        data = self._ask(robot_id, "place", cell_to_proto(cell).SerializeToString())
        state = common_pb2.RobotState.FromString(data)
        return (state.cell.x, state.cell.y)

    def execute(
        self, robot_id: str, action: Action, sequence: int, session_id: str
    ) -> common_pb2.ActionResult:
        """Send one command and wait for its result; BLOCKED and TIMED_OUT are results too."""
        feed = self._feed(robot_id)
        future = feed.expect(sequence)
        command = common_pb2.ActionCommand(
            robot_id=robot_id,
            action=action_to_proto(action),  # type: ignore[arg-type]
            sequence=sequence,
            session_id=session_id,
        )
        self.session.put(
            robot_key(robot_id, "action"), command.SerializeToString(), encoding=PROTOBUF
        )
        try:
            result = future.result(timeout=self.timeout)
        except FutureTimeout:
            feed.forget(sequence)
            raise RobotUnreachable(
                f"robot {robot_id} gave no result for command {sequence} within {self.timeout:g} s"
            ) from None
        if result.status == common_pb2.ACTION_STATUS_REFUSED:
            raise RobotRefused(f"robot {robot_id} refused command {sequence}: {result.reason}")
        return result

    def _feed(self, robot_id: str) -> _Results:
        with self._lock:
            if robot_id not in self._results:
                self._results[robot_id] = _Results(self.session, robot_id)
            return self._results[robot_id]
