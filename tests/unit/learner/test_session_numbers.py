"""A session's thread against a robot whose count forged commands moved: it resynchronises and
goes on, and no number a robot gives ends it (the robot's side: a grid body and the adapter's
own ``Numbering``, in process)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import pytest

from learner import manager as manager_module
from learner.config import Teaching
from learner.manager import SessionManager, Snapshot
from learner.session import Task
from learner.store import SqliteStore
from ling.bus import cell_to_proto
from ling.env import LIVING_ROOM, Action, Cell, Environment
from ling.limits import MAX_SEQUENCE
from ling.robot.v1 import robot_pb2
from ling.waiting import wait_until
from ling_client import RobotRefused
from robot_adapter.body import GridBody
from robot_adapter.bridge import Numbering

SESSION = "kuri-1-numbers"


class Robot:
    """The robots of one learner: kuri-1 numbers and executes as the adapter does; ``forge``
    plays a command of anyone's, and ``lie`` makes the state query answer a forged count."""

    def __init__(self) -> None:
        self.body = GridBody(LIVING_ROOM, (3, 0))
        self.numbering = Numbering()
        self.executed: list[tuple[str, int]] = []
        self.lie: tuple[str, int] | None = None
        self.lock = threading.Lock()

    def forge(self, session_id: str, ahead: int) -> int:
        """Execute a forged command ``ahead`` past the robot's count of ``session_id``."""
        with self.lock:
            counted = self.numbering.last if session_id == self.numbering.session_id else 0
            sequence = counted + ahead
            assert self.numbering.refusal(session_id, sequence) is None
            self.numbering.accept(session_id, sequence)
            self.executed.append((session_id, sequence))
            return sequence

    def state(self, robot_id: str) -> robot_pb2.RobotState:
        with self.lock:
            last = self.lie or (self.executed[-1] if self.executed else ("", 0))
            return robot_pb2.RobotState(
                robot_id=robot_id,
                cell=cell_to_proto(self.body.cell()),
                last_session_id=last[0],
                last_sequence=last[1],
                fleet="home",
            )

    def execute(
        self, robot_id: str, action: Action, sequence: int, session_id: str
    ) -> robot_pb2.ActionResult:
        with self.lock:
            reason = self.numbering.refusal(session_id, sequence)
            if reason is not None:
                raise RobotRefused(f"robot {robot_id} refused command {sequence}: {reason}")
            self.numbering.accept(session_id, sequence)
            self.body.execute(action)
            self.executed.append((session_id, sequence))
        return robot_pb2.ActionResult(
            robot_id=robot_id,
            sequence=sequence,
            session_id=session_id,
            status=robot_pb2.ACTION_STATUS_DONE,
            state=self.state(robot_id),
        )

    def environment(self, robot_id: str) -> Environment:
        return LIVING_ROOM

    def present(self, robot_id: str) -> bool:
        return True

    def hold(self, robot_id: str) -> None:
        pass

    release = hold

    def held(self, robot_id: str) -> AbstractContextManager[None]:
        return nullcontext()

    def place(self, robot_id: str, cell: Cell) -> Cell:
        self.body.place(cell)
        return cell

    def ours(self) -> int:
        """How many commands of the session the robot executed."""
        with self.lock:
            return sum(1 for session_id, _ in self.executed if session_id == SESSION)


@pytest.fixture
def running(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> Iterator[tuple[SessionManager, Robot]]:
    monkeypatch.setattr(manager_module, "RETRY_SECONDS", 0.05)
    robot = Robot()
    store = SqliteStore(tmp_path / "sessions.db")
    teaching = Teaching("home", 0.0, 10_000, top_p=0, top_k=0, top_q=1, robot_timeout=1.0)
    peers: Any = None  # top_p and top_k are 0: neither peer is asked
    manager = SessionManager(store, robot, peers, peers, teaching)  # type: ignore[arg-type]
    task = Task(SESSION, "kuri-1", "go to the window", "ann", "home", False, True, 0.01)
    manager.start(task)
    try:
        yield manager, robot
    finally:
        manager.stop()
        store.close()


def goes_on(manager: SessionManager, robot: Robot, steps: int) -> Snapshot:
    """The session executes ``steps`` more commands on the robot, its thread alive."""
    target = robot.ours() + steps
    assert wait_until(lambda: robot.ours() >= target, 20, interval=0.01), robot.executed[-5:]
    snapshot = manager.get(SESSION)
    assert manager._runner(SESSION).thread.is_alive()
    return snapshot


def test_forged_numbers_of_the_session_move_its_count_and_it_goes_on(
    running: tuple[SessionManager, Robot],
) -> None:
    manager, robot = running
    goes_on(manager, robot, 3)
    forged = robot.forge(SESSION, 50)  # a forged command within the gap: the robot counts it
    goes_on(manager, robot, 3)
    ours = [n for s, n in robot.executed if s == SESSION]
    assert ours[-4:] == [forged, forged + 1, forged + 2, forged + 3]  # numbered on after it


def test_another_sessions_command_does_not_wedge_the_robot(
    running: tuple[SessionManager, Robot],
) -> None:
    manager, robot = running
    goes_on(manager, robot, 2)
    assert robot.forge(SESSION, 100) > 100  # the session's count beyond 100 ...
    goes_on(manager, robot, 2)
    robot.forge("mallory", 1)  # ... and another session's command: the robot counts anew
    goes_on(manager, robot, 3)
    assert robot.executed[-1][0] == SESSION and robot.numbering.last <= 3


def test_a_forged_end_of_the_range_says_a_problem_and_never_ends_the_thread(
    running: tuple[SessionManager, Robot],
) -> None:
    manager, robot = running
    goes_on(manager, robot, 2)
    with robot.lock:
        robot.lie = (SESSION, MAX_SEQUENCE)  # the state query answers a forged count ...
    robot.forge(SESSION, 100)  # ... and a forged command makes the robot refuse the next
    assert wait_until(lambda: "refused" in manager.get(SESSION).problem, 10, interval=0.01)
    with robot.lock:
        robot.lie = None
    goes_on(manager, robot, 3)
