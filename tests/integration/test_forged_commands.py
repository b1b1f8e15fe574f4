"""Forged action commands against a real robot adapter (grid body) and a real learner, each its
own process: a plain Zenoh client injects commands with the learner's sequence number + 1,000,
with 2^64 - 1, and of another session, and the learner's commands are still executed."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zenoh
from google.protobuf.duration_pb2 import Duration

from ling.bus import PROTOBUF, robot_key, serve_channel
from ling.learner.v1 import learner_pb2
from ling.limits import MAX_SEQUENCE
from ling.robot.v1 import robot_pb2
from ling.waiting import wait_until
from ling_client import ChannelSettings, LearnerClient
from ling_tools.launcher import free_port

from .conftest import start_service, stop_service, wait_for_reply, wait_serving

pytestmark = pytest.mark.slow
log = logging.getLogger(__name__)
ROBOT = "kuri-4"  # one the test PKI has a certificate for
DONE = robot_pb2.ACTION_STATUS_DONE
REFUSED = robot_pb2.ACTION_STATUS_REFUSED


@dataclass
class Results:
    """Every ActionResult the robot publishes, in order, read on a thread of our own."""

    subscriber: zenoh.Subscriber[zenoh.Handler[zenoh.Sample]]
    seen: list[robot_pb2.ActionResult] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        serve_channel(self.subscriber.handler, self._on_sample, "test-results", log)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.seen.append(robot_pb2.ActionResult.FromString(sample.payload.to_bytes()))

    def of(self, session_id: str, status: int = DONE) -> list[robot_pb2.ActionResult]:
        with self.lock:
            return [r for r in self.seen if r.session_id == session_id and r.status == status]

    def answer(self, session_id: str, sequence: int) -> robot_pb2.ActionResult | None:
        with self.lock:
            return next(
                (r for r in self.seen if (r.session_id, r.sequence) == (session_id, sequence)),
                None,
            )


@dataclass
class Fleet:
    learner: LearnerClient
    session_id: str
    results: Results
    logs: Path


@pytest.fixture
def fleet(
    endpoint: str,
    client_session: zenoh.Session,
    tmp_path: Path,
    channel: Callable[..., ChannelSettings],
) -> Iterator[Fleet]:
    """A robot and a learner teaching it, both joined to the test's Zenoh session."""
    robot_log, learner_log = tmp_path / "robot-adapter.log", tmp_path / "learner.log"
    robot = start_service(
        "robot_adapter",
        {
            "LING_ROBOT_ID": ROBOT,
            "LING_ROBOT_BODY": "grid",
            "LING_START_CELL": "3,0",
            "LING_ZENOH_CONNECT": endpoint,
        },
        robot_log,
    )
    address = f"127.0.0.1:{free_port()}"
    nowhere = f"127.0.0.1:{free_port()}"  # top_p and top_k are 0: no peer is asked
    learner = start_service(
        "learner",
        {
            "LING_GRPC_ADDRESS": address,
            "LING_ZENOH_CONNECT": endpoint,
            "LING_LEARNER_DB": str(tmp_path / "sessions.db"),
            "LING_LEARNER_TOP_P": "0",
            "LING_LEARNER_TOP_K": "0",
            "LING_TRANSLATOR_ADDRESS": nowhere,
            "LING_KNOWLEDGE_ADDRESS": nowhere,
            "LING_LEARNER_EPISODE_STEPS": "10000",
            "LING_ROBOT_TIMEOUT": "10",
        },
        learner_log,
    )
    client = LearnerClient(address, channel("ann"))
    results = Results(client_session.declare_subscriber(robot_key(ROBOT, "result")))
    try:
        wait_for_reply(client_session, robot_key(ROBOT, "env"), robot, robot_log)
        wait_serving(address, learner, learner_log)
        session = client.start_task(
            learner_pb2.StartTaskRequest(
                robot_id=ROBOT,
                command="go to the window",
                trainer="ann",
                training_mode=True,
                step_pause=Duration(nanos=50_000_000),
            )
        )
        yield Fleet(client, session.session_id, results, tmp_path)
    finally:
        results.subscriber.undeclare()
        client.close()
        codes = stop_service(learner), stop_service(robot)
    assert codes == (0, 0), learner_log.read_text() + robot_log.read_text()
    for path in (robot_log, learner_log):
        assert "Traceback" not in path.read_text(), path.read_text()


def inject(session: zenoh.Session, session_id: str, sequence: int) -> None:
    """What a plain Zenoh client can do: put an ActionCommand on the robot's action key."""
    command = robot_pb2.ActionCommand(
        robot_id=ROBOT, action=robot_pb2.ACTION_STAY, sequence=sequence, session_id=session_id
    )
    session.put(robot_key(ROBOT, "action"), command.SerializeToString(), encoding=PROTOBUF)


def learner_goes_on(fleet: Fleet, steps: int) -> None:
    """The robot executes ``steps`` more of the learner's commands; a session whose episode
    ended is put back, so that it acts again."""
    target = len(fleet.results.of(fleet.session_id)) + steps

    def executed() -> bool:
        if len(fleet.results.of(fleet.session_id)) >= target:
            return True
        session = fleet.learner.get_session(fleet.session_id)
        if session.status == learner_pb2.SESSION_STATUS_WAITING:
            fleet.learner.replace(fleet.session_id, (3, 0))
        return False

    assert wait_until(executed, 60, interval=0.05), fleet.results.seen[-5:]


def test_forged_commands_neither_wedge_the_robot_nor_end_the_session(
    fleet: Fleet, client_session: zenoh.Session
) -> None:
    learner_goes_on(fleet, 3)
    own = fleet.results.of(fleet.session_id)[-1].sequence
    forged = [
        (fleet.session_id, own + 1_000),
        (fleet.session_id, MAX_SEQUENCE),
        ("mallory-1", MAX_SEQUENCE),
        ("mallory-1", 1),  # another session's first command: executed, the count starts anew
    ]
    for session_id, sequence in forged:
        inject(client_session, session_id, sequence)
    answered = wait_until(
        lambda: all(fleet.results.answer(*command) is not None for command in forged), 20
    )
    assert answered, fleet.results.seen[-10:]
    statuses = [fleet.results.answer(*command).status for command in forged]  # type: ignore[union-attr]
    assert statuses == [REFUSED, REFUSED, REFUSED, DONE]
    assert "jumps more than 100" in fleet.results.answer(*forged[0]).reason  # type: ignore[union-attr]
    learner_goes_on(fleet, 3)
    # a forged number within the gap moves the session's count: the learner's next command is
    # refused, and it numbers on from the robot's state
    counted = fleet.results.of(fleet.session_id)[-1].sequence
    inject(client_session, fleet.session_id, counted + 60)
    learner_goes_on(fleet, 3)
    assert fleet.results.of(fleet.session_id)[-1].sequence > counted + 60
    session = fleet.learner.get_session(fleet.session_id)
    assert session.status in (
        learner_pb2.SESSION_STATUS_RUNNING,
        learner_pb2.SESSION_STATUS_WAITING,
    )
    text = (fleet.logs / "learner.log").read_text()
    assert "commands numbered on from" in text
