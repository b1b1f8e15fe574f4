"""A session against a robot whose count forged commands moved, that restarted, or that
left the bus: it resynchronises and goes on from where the robot is, no number a robot gives ends
it, and no command is sent twice (the robot's side: a grid body and the adapter's own
``Numbering``, in process; the bus's side: a ``Presence`` told what the tokens do)."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Future, wait
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import pytest

from learner import manager as manager_module
from learner.config import Teaching
from learner.manager import SessionManager, Snapshot
from learner.presence import Presence
from learner.session import Status, Task
from learner.store import SqliteStore
from ling.bus import cell_to_proto
from ling.env import LIVING_ROOM, Action, Cell, Environment
from ling.limits import MAX_SEQUENCE
from ling.robot.v1 import robot_pb2
from ling.waiting import wait_until
from ling_client import RobotRefused, RobotUnreachable
from robot_adapter.body import GridBody
from robot_adapter.bridge import Numbering

SESSION = "kuri-1-numbers"


class Robot:
    """The robots of one learner: kuri-1 numbers and executes as the adapter does; ``forge``
    plays a command of anyone's, ``lie`` makes the state query answer a forged count, ``restart``
    starts the adapter anew, and with ``hang`` a command is never answered: the caller waits
    for its abort (the robot died with it)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.boots = 0
        self.restart()
        self.executed: list[tuple[str, int]] = []
        self.sent: list[tuple[str, str, int]] = []  # boot id, session, number of every command
        self.lie: tuple[str, int] | None = None
        self.hang = False
        self.hanging = threading.Event()

    def restart(self) -> None:
        """A new process: at the start cell, counting nothing, under a new boot id."""
        with self.lock:
            self.boots += 1
            self.boot_id = f"boot-{self.boots}"
            self.body = GridBody(LIVING_ROOM, (3, 0))
            self.numbering = Numbering()
            self.last = ("", 0)

    def forge(self, session_id: str, ahead: int) -> int:
        """Execute a forged command ``ahead`` past the robot's count of ``session_id``."""
        with self.lock:
            counted = self.numbering.last if session_id == self.numbering.session_id else 0
            sequence = counted + ahead
            assert self.numbering.refusal(session_id, sequence) is None
            self.numbering.accept(session_id, sequence)
            self.executed.append((session_id, sequence))
            self.last = (session_id, sequence)
            return sequence

    def state(self, robot_id: str) -> robot_pb2.RobotState:
        with self.lock:
            last = self.lie or self.last
            return robot_pb2.RobotState(
                robot_id=robot_id,
                cell=cell_to_proto(self.body.cell()),
                last_session_id=last[0],
                last_sequence=last[1],
                fleet="home",
                boot_id=self.boot_id,
            )

    def execute(
        self,
        robot_id: str,
        action: Action,
        sequence: int,
        session_id: str,
        abort: Future[str] | None = None,
    ) -> robot_pb2.ActionResult:
        with self.lock:
            self.sent.append((self.boot_id, session_id, sequence))
            hang = self.hang
        if hang and abort is not None:
            self.hanging.set()
            wait([abort], timeout=30)
            raise RobotUnreachable(f"command {sequence} not answered: {abort.result()}")
        with self.lock:
            reason = self.numbering.refusal(session_id, sequence)
            if reason is not None:
                raise RobotRefused(f"robot {robot_id} refused command {sequence}: {reason}")
            self.numbering.accept(session_id, sequence)
            self.body.execute(action)
            self.executed.append((session_id, sequence))
            self.last = (session_id, sequence)
        return robot_pb2.ActionResult(
            robot_id=robot_id,
            sequence=sequence,
            session_id=session_id,
            status=robot_pb2.ACTION_STATUS_DONE,
            state=self.state(robot_id),
        )

    def environment(self, robot_id: str) -> Environment:
        return LIVING_ROOM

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
    manager = SessionManager(store, robot, peers, peers, teaching, Presence())  # type: ignore[arg-type]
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
    assert not manager._runner(SESSION).strand.ended.is_set()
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


def test_a_restarted_robot_ends_the_episode_and_the_session_goes_on_from_where_it_is(
    running: tuple[SessionManager, Robot], caplog: pytest.LogCaptureFixture
) -> None:
    manager, robot = running
    episode = goes_on(manager, robot, 3).episode
    with caplog.at_level(logging.INFO, logger="learner.manager"):
        robot.restart()  # too quickly for its token to go: the next result says it
        goes_on(manager, robot, 3)
    assert manager.get(SESSION).episode == episode + 1
    (said,) = [r.getMessage() for r in caplog.records if "restarted" in r.getMessage()]
    assert "episode 2 begins at (3, 0)" in said and "boot-2, not boot-1" in said
    assert pause(manager).cell == robot.body.cell()  # the session believes where the robot is


def pause(manager: SessionManager) -> Snapshot:
    """The robot's token goes: the session is PAUSED."""
    manager.presence.heard("kuri-1", alive=False)
    assert wait_until(lambda: manager.get(SESSION).status == Status.PAUSED, 5, interval=0.01)
    return manager.get(SESSION)


def test_a_robot_that_leaves_mid_command_pauses_the_session_at_once_and_it_resumes_on_return(
    running: tuple[SessionManager, Robot],
) -> None:
    manager, robot = running
    manager.presence.departure("kuri-1")  # the session asked already; as it would
    goes_on(manager, robot, 3)
    robot.hang = True  # the robot dies with the next command
    assert robot.hanging.wait(5)
    left = time.monotonic()
    paused = pause(manager)
    assert time.monotonic() - left < 1.0  # not the command's timeout
    assert "left the bus" in paused.problem and paused.episode == 1
    sent = len(robot.sent)
    manager.feedback(SESSION, -1.0, None, 0)  # taken while paused: acknowledged, kept
    with pytest.raises(RobotUnreachable, match="left the bus"):
        manager.replace(SESSION, (0, 0))  # at once: nobody is there to place
    assert len(robot.sent) == sent  # nothing was sent while paused
    robot.hang = False
    robot.restart()
    manager.presence.heard("kuri-1", alive=True)
    resumed = goes_on(manager, robot, 3)
    assert resumed.status == Status.RUNNING and resumed.episode == 2
    assert resumed.feedback_count == paused.feedback_count + 1
    assert next((s, n) for b, s, n in robot.sent if b == "boot-2") == (SESSION, 1)  # anew
    for boot in ("boot-1", "boot-2"):
        numbers = [n for b, s, n in robot.sent if b == boot and s == SESSION]
        assert numbers == sorted(set(numbers)), numbers  # no command sent twice
    assert pause(manager).cell == robot.body.cell()
