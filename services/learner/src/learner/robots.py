"""The robots as the learner sees them, over the learner's Zenoh session.

A robot is asked through an SDK client (``ling_client.RobotClient``) that exists only while
something holds the robot (``hold``/``release``, ``held``): a starting or running session. Every
client takes its results from one feed of all robots' results (one subscriber, one thread),
however many robots the learner drives. Whether a robot is on the bus at all is
``learner.presence``'s.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from concurrent.futures import Future
from contextlib import contextmanager

import zenoh

from ling.env import Action, Cell, Environment
from ling.robot.v1 import robot_pb2
from ling_client import ResultFeed, RobotClient


class Robots:
    def __init__(self, session: zenoh.Session, timeout: float) -> None:
        self.session = session
        self.timeout = timeout
        self._feed = ResultFeed(session)
        self._clients: dict[str, tuple[RobotClient, int]] = {}  # and how many hold it
        self._lock = threading.Lock()

    def close(self) -> None:
        with self._lock:
            for client, _ in self._clients.values():
                client.close()
            self._clients.clear()
        self._feed.close()

    def hold(self, robot_id: str) -> None:
        """Keep a client of the robot until as many ``release``."""
        with self._lock:
            if robot_id in self._clients:
                client, holders = self._clients[robot_id]
            else:
                client = RobotClient(self.session, robot_id, self.timeout, self._feed)
                holders = 0
            self._clients[robot_id] = client, holders + 1

    def release(self, robot_id: str) -> None:
        with self._lock:
            client, holders = self._clients.pop(robot_id)
            if holders > 1:
                self._clients[robot_id] = client, holders - 1
                return
        client.close()

    @contextmanager
    def held(self, robot_id: str) -> Iterator[None]:
        self.hold(robot_id)
        try:
            yield
        finally:
            self.release(robot_id)

    def _client(self, robot_id: str) -> RobotClient:
        with self._lock:
            return self._clients[robot_id][0]

    def environment(self, robot_id: str) -> Environment:
        return self._client(robot_id).environment()

    def state(self, robot_id: str) -> robot_pb2.RobotState:
        return self._client(robot_id).state()

    def place(self, robot_id: str, cell: Cell) -> Cell:
        state = self._client(robot_id).place(cell)
        return (state.cell.x, state.cell.y)

    def execute(
        self,
        robot_id: str,
        action: Action,
        sequence: int,
        session_id: str,
        abort: Future[str] | None = None,
    ) -> robot_pb2.ActionResult:
        """Send one command and wait for its result, or until ``abort`` completes (the robot
        left the bus); BLOCKED and TIMED_OUT are results too."""
        return self._client(robot_id).execute(action, sequence, session_id, abort)
