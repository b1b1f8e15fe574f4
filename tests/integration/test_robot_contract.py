"""The robot contract checker: kept by both bodies, and catching deliberately broken adapters.

Real Zenoh sessions on loopback; each adapter runs in this process behind its own session.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest
import zenoh

from ling.bus import ask
from ling.env import LIVING_ROOM, Action, Cell
from ling.robot.v1 import robot_pb2
from ling.waiting import wait_until
from ling_tools.robot_contract import check_robot
from robot_adapter.body import Body, GridBody, Outcome, Status
from robot_adapter.bridge import RobotBridge
from robot_adapter.kuri import KuriSim

pytestmark = pytest.mark.slow


class WrongWay(GridBody):
    """Cell bookkeeping broken: UP moves down."""

    def execute(self, action: Action) -> Outcome:
        return super().execute(Action.DOWN if action == Action.UP else action)


class Wraps(GridBody):
    """Edges broken: leaving the grid on the left comes back on the right."""

    def execute(self, action: Action) -> Outcome:
        x, y = self.cell()
        if action == Action.LEFT and x == 0:
            self.place((self.env.width - 1, y))
            return Outcome(Status.DONE)
        return super().execute(action)


class AcceptsDuplicates(RobotBridge):
    """Sequence numbers broken: only the robot id and the action are checked."""

    def _check(self, command: robot_pb2.ActionCommand, action: Action | None) -> str | None:
        reason = super()._check(command, action)
        return None if reason is not None and "sequence" in reason else reason


class Silent(RobotBridge):
    """State broken: no RobotState after actions (the heartbeat is off too)."""

    def _publish_state(self) -> None:
        pass


def run(
    session: zenoh.Session,
    client: zenoh.Session,
    body: Body,
    bridge: type[RobotBridge] = RobotBridge,
) -> list[str]:
    adapter = bridge(session, "kuri-1", body, state_period=0.5)
    adapter.start()
    try:
        return check_robot(client, "kuri-1", timeout=3.0)
    finally:
        adapter.stop()
        body.close()


START: Cell = (2, 2)


@pytest.fixture
def sessions(
    server_session: zenoh.Session, client_session: zenoh.Session
) -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    yield server_session, client_session


def test_grid_body_keeps_the_contract(sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    assert run(*sessions, GridBody(LIVING_ROOM, START)) == []


def test_pybullet_kuri_keeps_the_contract(sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    assert run(*sessions, KuriSim(LIVING_ROOM, START)) == []


def test_wrong_way_is_caught(sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    problems = run(*sessions, WrongWay(LIVING_ROOM, START))
    assert any("UP from (2, 2)" in p and "expected (2, 3)" in p for p in problems), problems


def test_wrapping_edges_are_caught(sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    problems = run(*sessions, Wraps(LIVING_ROOM, START))
    assert any("LEFT from (0," in p and "expected BLOCKED" in p for p in problems), problems


def test_accepted_duplicates_are_caught(sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    problems = run(*sessions, GridBody(LIVING_ROOM, START), AcceptsDuplicates)
    assert any("repeated sequence number" in p for p in problems), problems
    assert any("lower sequence number" in p for p in problems), problems
    assert any("a jump of more than 100" in p for p in problems), problems
    assert any("the last sequence number of the range" in p for p in problems), problems


def test_missing_state_is_caught(sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    problems = run(*sessions, GridBody(LIVING_ROOM, START), Silent)
    assert problems and "no valid RobotState" in problems[0], problems


def test_nothing_listening_is_reported(client_session: zenoh.Session) -> None:
    problems = check_robot(client_session, "nobody", timeout=0.5)
    assert problems == ["env query got no answer within 0.5 s"]


def collect(client: zenoh.Session, count: int) -> tuple[threading.Thread, list[object]]:
    """Subscribe to kuri-1's results now; a thread gathers the next ``count`` of them.

    Returns once the robot answers a query from ``client``: the subscription, declared before
    the query on the same link, has then reached the robot's session too.
    """
    subscriber = client.declare_subscriber("ling/v1/robot/kuri-1/result")
    assert ask(client, "ling/v1/robot/kuri-1/env") is not None, "the robot is not on the bus"
    got: list[object] = []

    def gathered() -> bool:
        sample = subscriber.handler.try_recv()
        if sample is not None:
            got.append(robot_pb2.ActionResult.FromString(sample.payload.to_bytes()))
        return len(got) >= count

    def read() -> None:
        try:
            wait_until(gathered, 30, interval=0.01)
        finally:
            subscriber.undeclare()

    thread = threading.Thread(target=read)
    thread.start()
    return thread, got


def send(client: zenoh.Session, action: int, sequence: int) -> None:
    command = robot_pb2.ActionCommand(robot_id="kuri-1", sequence=sequence)
    command.action = action  # type: ignore[assignment]
    client.put("ling/v1/robot/kuri-1/action", command.SerializeToString())


def bridged_kuri(server: zenoh.Session, queue_limit: int) -> tuple[RobotBridge, KuriSim]:
    body = KuriSim(LIVING_ROOM, (0, 0))
    adapter = RobotBridge(server, "kuri-1", body, state_period=0.5, queue_limit=queue_limit)
    adapter.start()
    return adapter, body


def test_commands_arriving_while_moving_run_in_order(
    sessions: tuple[zenoh.Session, zenoh.Session],
) -> None:
    server, client = sessions
    adapter, body = bridged_kuri(server, queue_limit=8)
    try:
        reader, got = collect(client, 3)
        for sequence, action in enumerate(
            [robot_pb2.ACTION_UP, robot_pb2.ACTION_RIGHT, robot_pb2.ACTION_UP], start=1
        ):
            send(client, action, sequence)
        reader.join()
        results = [r for r in got if isinstance(r, robot_pb2.ActionResult)]
        assert [r.sequence for r in results] == [1, 2, 3]
        assert all(r.status == robot_pb2.ACTION_STATUS_DONE for r in results)
        assert (results[-1].state.cell.x, results[-1].state.cell.y) == (1, 2)
    finally:
        adapter.stop()
        body.close()


def test_a_full_queue_refuses_with_a_reason(
    sessions: tuple[zenoh.Session, zenoh.Session],
) -> None:
    server, client = sessions
    adapter, body = bridged_kuri(server, queue_limit=1)
    try:
        reader, got = collect(client, 5)
        for sequence in range(1, 6):
            send(client, robot_pb2.ACTION_UP, sequence)
        reader.join()
        results = [r for r in got if isinstance(r, robot_pb2.ActionResult)]
        assert len(results) == 5
        refused = [r for r in results if r.status == robot_pb2.ACTION_STATUS_REFUSED]
        assert refused and all("the limit is 1" in r.reason for r in refused)
    finally:
        adapter.stop()
        body.close()


def test_results_wait_for_a_congested_link_while_states_may_be_dropped(
    server_session: zenoh.Session,
) -> None:
    """A result the learner never gets costs a robot timeout and a resync; a state dropped
    is followed by a newer one."""
    adapter = RobotBridge(server_session, "kuri-1", GridBody(LIVING_ROOM, START))
    adapter.start()
    try:
        assert adapter._result_pub.congestion_control == zenoh.CongestionControl.BLOCK
        assert adapter._state_pub.congestion_control == zenoh.CongestionControl.DROP
    finally:
        adapter.stop()
