"""The session manager frees what a session held once it is finished, and bounds what it admits:
a finished session's runner and strand go, and its robot's client when no other session holds
it, while its reads, its watchers and its end stay; a robot that is not on the bus and a
trainer's session beyond their share are refused before anything is held; a robot that left the
bus mid-command and is back is driven on at once."""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any

import pytest

from learner.config import Teaching
from learner.manager import (
    RETRY_SECONDS,
    SessionManager,
    Snapshot,
    UnknownRobot,
    new_session_id,
)
from learner.presence import Presence
from learner.session import SessionError, Status, StepRecord, Task
from learner.store import SqliteStore
from ling.bus import cell_to_proto
from ling.env import LIVING_ROOM, Action, Cell, Environment
from ling.errors import DeadlineExceeded, ResourceExhausted, Unavailable
from ling.robot.v1 import robot_pb2
from ling.waiting import wait_until
from ling_client import RobotUnreachable


class Robots:
    """Grid robots that execute at once; counts who holds which (``learner.robots.Robots``)."""

    def __init__(self, on_bus: set[str]) -> None:
        self.on_bus = on_bus
        self.holders: Counter[str] = Counter()
        self.lock = threading.Lock()

    def hold(self, robot_id: str) -> None:
        with self.lock:
            self.holders[robot_id] += 1

    def release(self, robot_id: str) -> None:
        with self.lock:
            assert self.holders[robot_id] > 0, f"{robot_id} released more often than held"
            self.holders[robot_id] -= 1

    @contextmanager
    def _held(self, robot_id: str) -> Iterator[None]:
        self.hold(robot_id)
        try:
            yield
        finally:
            self.release(robot_id)

    def held(self, robot_id: str) -> AbstractContextManager[None]:
        assert robot_id in self.on_bus, "a client only for a robot on the bus"
        return self._held(robot_id)

    def holding(self) -> int:
        with self.lock:
            return sum(self.holders.values())

    def state(self, robot_id: str) -> robot_pb2.RobotState:
        return robot_pb2.RobotState(robot_id=robot_id, cell=cell_to_proto((3, 0)), fleet="home")

    def environment(self, robot_id: str) -> Environment:
        return LIVING_ROOM

    def place(self, robot_id: str, cell: Cell) -> Cell:
        return cell

    def execute(
        self, robot_id: str, action: Action, sequence: int, session_id: str, abort: object = None
    ) -> robot_pb2.ActionResult:
        return robot_pb2.ActionResult(
            robot_id=robot_id,
            sequence=sequence,
            session_id=session_id,
            status=robot_pb2.ACTION_STATUS_DONE,
            state=self.state(robot_id),
        )


class OnBus(Presence):
    """The bus as far as StartTask asks: the tokens of ``robots`` are heard."""

    def __init__(self, robots: Robots) -> None:
        super().__init__()
        self.robots = robots

    def here(self, robot_id: str, timeout: float) -> bool:
        return robot_id in self.robots.on_bus


class Knowledge:
    """Takes what a finished session learned."""

    def __init__(self) -> None:
        self.pairs: list[tuple[Any, ...]] = []

    def put(self, *pair: Any) -> None:
        self.pairs.append(pair)


@pytest.fixture
def managed(tmp_path: Path) -> Iterator[tuple[SessionManager, Robots]]:
    robots = Robots({"kuri-1", "kuri-2", "kuri-3"})
    store = SqliteStore(tmp_path / "sessions.db")
    teaching = Teaching("home", 0.0, 10_000, 0, 0, 1, robot_timeout=1.0, trainer_sessions=2)
    knowledge = Knowledge()  # top_p and top_k are 0: the translator is never asked
    presence = OnBus(robots)
    manager = SessionManager(store, robots, None, knowledge, teaching, presence)  # type: ignore[arg-type]
    try:
        yield manager, robots
    finally:
        manager.stop()
        store.close()


def start(manager: SessionManager, robot_id: str, trainer: str = "ann") -> str:
    """A session executing (not training): one Finish ends it."""
    task = Task(new_session_id(robot_id), robot_id, "go to the window", trainer, "home", False,
                False, 0.01)  # fmt: skip
    return manager.start(task).task.session_id


def running(manager: SessionManager) -> int:
    with manager._lock:
        return len(manager._runners)


def strands(manager: SessionManager) -> int:
    """Sessions whose turns have not ended (``learner.strands``)."""
    return manager.pool.live()


def test_a_finished_session_is_evicted_and_still_read(
    managed: tuple[SessionManager, Robots],
) -> None:
    manager, robots = managed
    session_id = start(manager, "kuri-1")
    assert running(manager) == 1 and robots.holders["kuri-1"] == 1
    finished = manager.finish(session_id)
    assert finished.status == Status.FINISHED
    assert wait_until(lambda: running(manager) == 0 and strands(manager) == 0, 10)
    assert robots.holding() == 0
    assert manager.get(session_id).status == Status.FINISHED  # from the store
    assert manager.latest("kuri-1") == session_id
    assert list(manager.watch(session_id, threading.Event())) == [manager.get(session_id)]
    with pytest.raises(SessionError, match="is finished"):  # FAILED_PRECONDITION, as before
        manager.feedback(session_id, 1.0, None, 0)
    start(manager, "kuri-1")  # the robot is free again


def test_a_watcher_gets_the_final_snapshot_and_the_end(
    managed: tuple[SessionManager, Robots],
) -> None:
    manager, _ = managed
    session_id = start(manager, "kuri-1")
    seen: list[Snapshot | StepRecord] = []
    watching = threading.Thread(
        target=lambda: seen.extend(manager.watch(session_id, threading.Event()))
    )
    watching.start()  # fmt: skip
    assert wait_until(lambda: any(isinstance(e, StepRecord) for e in seen), 10)
    manager.finish(session_id)
    watching.join(timeout=10)
    assert not watching.is_alive(), "the stream ended"
    last = seen[-1]
    assert isinstance(last, Snapshot) and last.status == Status.FINISHED


def test_many_short_sessions_leave_nothing_behind(managed: tuple[SessionManager, Robots]) -> None:
    manager, robots = managed
    for _ in range(40):
        manager.finish(start(manager, "kuri-2"))
    assert wait_until(lambda: running(manager) == 0 and strands(manager) == 0, 10)
    assert robots.holding() == 0 and not manager._by_robot and not manager._starting


def test_a_robot_not_on_the_bus_is_not_found_and_holds_nothing(
    managed: tuple[SessionManager, Robots],
) -> None:
    manager, robots = managed
    for n in range(5):
        with pytest.raises(UnknownRobot, match="no liveliness token of it"):
            start(manager, f"ghost-{n}")
    assert robots.holding() == 0 and running(manager) == 0 and not manager._starting


def test_a_trainer_runs_as_many_sessions_as_they_may(
    managed: tuple[SessionManager, Robots],
) -> None:
    manager, _ = managed
    first = start(manager, "kuri-1")
    start(manager, "kuri-2")
    with pytest.raises(ResourceExhausted, match="LING_LEARNER_TRAINER_SESSIONS"):
        start(manager, "kuri-3")
    start(manager, "kuri-3", trainer="bob")  # another trainer's share
    manager.finish(first)
    start(manager, "kuri-1")  # a finished session no longer counts


def test_a_busy_robot_is_refused(managed: tuple[SessionManager, Robots]) -> None:
    manager, robots = managed
    start(manager, "kuri-1")
    with pytest.raises(SessionError, match="is busy"):
        start(manager, "kuri-1", trainer="bob")
    assert robots.holders["kuri-1"] == 1


def test_a_failed_checkpoint_does_not_end_the_session(
    managed: tuple[SessionManager, Robots], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A store that refuses writes for a while (Redis restarting) costs the session a retry;
    its turns go on, and the session finishes once the store is back."""
    manager, _ = managed
    monkeypatch.setattr("learner.manager.RETRY_SECONDS", 0.05)
    session_id = start(manager, "kuri-1")
    put = manager.store.put
    refused = threading.Event()

    def refusing(*args: Any, **kwargs: Any) -> None:
        refused.set()
        raise ConnectionError("the store is restarting")

    monkeypatch.setattr(manager.store, "put", refusing)
    assert refused.wait(10)
    assert wait_until(lambda: "cannot go on" in manager.get(session_id).problem, 10)
    assert strands(manager) == 1
    monkeypatch.setattr(manager.store, "put", put)
    assert manager.finish(session_id).status == Status.FINISHED


def test_a_change_the_store_does_not_take_is_not_made(
    managed: tuple[SessionManager, Robots], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Feedback and Finish whose checkpoint fails are UNAVAILABLE and leave the session as it
    was: a trainer who tries again is counted once, and the session ends only once its end is
    in the store."""
    manager, _ = managed
    monkeypatch.setattr("learner.manager.RETRY_SECONDS", 0.05)
    session_id = start(manager, "kuri-1")
    put = manager.store.put

    def refusing(*args: Any, **kwargs: Any) -> None:  # as the stores say it (ling.storage)
        raise Unavailable("the session store cannot be reached: it is restarting")

    monkeypatch.setattr(manager.store, "put", refusing)
    with pytest.raises(Unavailable, match="not made"):  # the feedback, then its checkpoint
        manager.feedback(session_id, 1.0, None, 0)
    with pytest.raises(Unavailable, match="cannot be reached"):  # the robot's curriculum
        manager.finish(session_id)
    assert running(manager) == 1 and strands(manager) == 1  # not evicted: not in the store
    monkeypatch.setattr(manager.store, "put", put)
    assert wait_until(lambda: "cannot go on" not in manager.get(session_id).problem, 10)
    assert manager.feedback(session_id, 1.0, None, 0).feedback_count == 1
    assert manager.finish(session_id).status == Status.FINISHED
    assert wait_until(lambda: running(manager) == 0, 10)
    assert manager.get(session_id).status == Status.FINISHED  # from the store


def test_a_request_that_timed_out_is_not_applied(
    managed: tuple[SessionManager, Robots], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A Feedback the session did not take in time is DEADLINE_EXCEEDED and never
    applied later: the trainer who tries again is counted once."""
    manager, robots = managed
    session_id = start(manager, "kuri-1")
    acting, release = threading.Event(), threading.Event()
    execute = robots.execute

    def slow(*args: Any, **kwargs: Any) -> robot_pb2.ActionResult:
        acting.set()
        release.wait(10)
        return execute(*args, **kwargs)

    monkeypatch.setattr(robots, "execute", slow)
    assert acting.wait(10)
    with pytest.raises(DeadlineExceeded, match="not applied"):
        manager.feedback(session_id, 1.0, None, 0)  # robot_timeout is 1 s
    monkeypatch.setattr(robots, "execute", execute)
    release.set()
    assert manager.feedback(session_id, 1.0, None, 0).feedback_count == 1


@pytest.mark.parametrize("paused", [False, True], ids=["back at once", "back after a pause"])
def test_a_robot_back_on_the_bus_is_driven_on_at_once(
    managed: tuple[SessionManager, Robots], monkeypatch: pytest.MonkeyPatch, paused: bool
) -> None:
    """Its router died with a command in flight and its client joined another router (at once,
    or after the session paused): the command failed for its absence, and the session steps on
    once it is back, not RETRY_SECONDS later (a robot's own failure waits those out)."""
    manager, robots = managed
    session_id = start(manager, "kuri-1")
    assert wait_until(lambda: manager.get(session_id).step >= 1, 10)
    execute, failed = robots.execute, threading.Event()

    def lost(*args: Any, **kwargs: Any) -> robot_pb2.ActionResult:
        monkeypatch.setattr(robots, "execute", execute)  # this command only
        manager.presence.heard("kuri-1", False)
        if not paused:
            manager.presence.heard("kuri-1", True)
        failed.set()
        raise RobotUnreachable("robot kuri-1 left the bus")

    monkeypatch.setattr(robots, "execute", lost)
    assert failed.wait(10)
    if paused:
        assert wait_until(lambda: "paused until" in manager.get(session_id).problem, 10)
    before = manager.get(session_id).step
    manager.presence.heard("kuri-1", True)
    back = time.monotonic()
    assert wait_until(lambda: manager.get(session_id).step > before + 1, 2 * RETRY_SECONDS)
    assert time.monotonic() - back < RETRY_SECONDS / 2
