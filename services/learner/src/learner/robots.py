"""The robots as the learner sees them: one SDK client (``ling_client.RobotClient``) per robot
a session has asked for, over the learner's Zenoh session."""

from __future__ import annotations

import threading
from concurrent.futures import Future

import zenoh

from ling.env import Action, Cell, Environment
from ling.robot.v1 import robot_pb2
from ling_client import RobotClient


class Robots:
    def __init__(self, session: zenoh.Session, timeout: float) -> None:
        self.session = session
        self.timeout = timeout
        self._clients: dict[str, RobotClient] = {}
        self._lock = threading.Lock()

    def close(self) -> None:
        with self._lock:
            for client in self._clients.values():
                client.close()
            self._clients.clear()

    def _client(self, robot_id: str) -> RobotClient:
        with self._lock:
            if robot_id not in self._clients:
                self._clients[robot_id] = RobotClient(self.session, robot_id, self.timeout)
            return self._clients[robot_id]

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
