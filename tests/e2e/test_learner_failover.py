"""Two learners on one store, across every service as processes: either takes any session's
calls (passing them to the one that drives it), and when the one that drives a session is
killed with SIGKILL the other takes it up within ten seconds, with every acknowledged feedback
signal, while a restarted learner does not take back what the other drives."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import grpc
import pytest

from learner.store import Lease, RedisStore, holder
from ling.learner.v1 import learner_pb2
from ling.settings import RedisTarget
from ling.status import field_violations
from ling.waiting import wait_until
from ling_client import LearnerClient
from ling_tools.launcher import Service, free_port

from .conftest import Fleet, running_fleet

pytestmark = pytest.mark.slow
FAILOVER_S = 10.0  # issue 19's target for a session to be driven again


@dataclass
class Pair:
    fleet: Fleet
    second: Service  # the learner beside the fleet's own, on the same store

    def clients(self, trainer: str) -> tuple[LearnerClient, LearnerClient]:
        """The fleet's learner and the second one, called as ``trainer``."""
        return self.fleet.learner(trainer), self.fleet.learner(trainer, self.second.grpc)

    def holder(self, robot_id: str) -> Lease | None:
        environ = self.second.environ
        target = RedisTarget(environ["LING_REDIS_URL"])
        store = RedisStore(target, environ["LING_LEARNER_REDIS_PREFIX"])
        try:
            return holder(store, robot_id)
        finally:
            store.close()


@pytest.fixture(scope="module")
def pair(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Pair]:
    robots = ("kuri-1", "kuri-2", "kuri-4")  # one robot per test
    with running_fleet(tiny_model, tmp_path_factory.mktemp("failover"), robots=robots) as fleet:
        first = first_learner(fleet)
        address = f"127.0.0.1:{free_port()}"
        environ = {**first.environ, "LING_GRPC_ADDRESS": address}
        second = replace(first, name="learner-2", environ=environ, grpc=address)
        fleet.launcher.start(second, timeout=60)
        yield Pair(fleet, second)


def start(client: LearnerClient, robot_id: str, trainer: str) -> learner_pb2.Session:
    request = learner_pb2.StartTaskRequest(
        robot_id=robot_id, command="go to the window", trainer=trainer
    )
    request.step_pause.FromMilliseconds(100)
    return client.start_task(request)


def test_either_learner_takes_a_sessions_calls(pair: Pair) -> None:
    first, second = pair.clients("ann")
    sid = start(first, "kuri-1", "ann").session_id
    assert second.feedback(sid, value=1.0).feedback_count == 1  # passed on to the first
    assert second.feedback(sid, text="good robot").feedback_count == 2
    assert first.get_session(session_id=sid).feedback_count == 2
    assert second.get_session(robot_id="kuri-1").session_id == sid
    moved = second.replace(sid, (3, 0))
    assert moved.episode == 2 and (moved.cell.x, moved.cell.y) == (3, 0)
    with pytest.raises(grpc.RpcError) as refused:
        second.replace(sid, (99, 0))  # the driver's refusal, as it said it
    assert refused.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert list(field_violations(refused.value)) == ["cell"]
    with pytest.raises(grpc.RpcError) as busy:
        start(second, "kuri-1", "ann")  # held by the first learner
    assert busy.value.code() == grpc.StatusCode.FAILED_PRECONDITION
    assert f"busy with session {sid}" in str(busy.value.details())
    events = second.watch_session(sid)
    try:
        steps = (e.step for e in events if e.HasField("step"))
        assert next(steps).step >= 1  # a step the first learner made, passed on
    finally:
        events.cancel()  # type: ignore[no-untyped-call]
    with pytest.raises(grpc.RpcError) as others:
        pair.clients("bob")[1].feedback(sid, value=1.0)
    assert others.value.code() == grpc.StatusCode.PERMISSION_DENIED  # checked where it landed


def test_a_killed_learners_sessions_are_taken_up_by_the_other(pair: Pair) -> None:
    fleet = pair.fleet
    first, second = pair.clients("cat")
    sid = start(second, "kuri-2", "cat").session_id
    for value in (1.0, -1.0, 1.0):
        second.feedback(sid, value=value)
    assert (lease := pair.holder("kuri-2")) is not None and lease.address == pair.second.grpc
    before = second.get_session(session_id=sid).step
    fleet.launcher.process("learner-2").kill()  # no chance to give its leases up
    killed = time.monotonic()
    fleet.launcher.process("learner-2").wait()
    assert wait_until(lambda: first.get_session(session_id=sid).step > before + 1, 2 * FAILOVER_S)
    took = time.monotonic() - killed
    print(f"session driven again {took:.2f} s after SIGKILL")
    assert took < FAILOVER_S, took
    resumed = first.feedback(sid, value=1.0)
    assert resumed.feedback_count == 4, resumed  # the three acknowledged before, and this one
    assert "taken up at step" in (fleet.logs / "learner.log").read_text()

    fleet.launcher.start(pair.second, timeout=60)  # back at its address: it takes nothing back
    assert second.feedback(sid, value=1.0).feedback_count == 5  # passed on to the first
    lease = pair.holder("kuri-2")
    assert lease is not None and lease.address == fleet.plan.address("learner"), lease


def test_a_stopped_learners_sessions_go_on_at_the_first_call_to_another(pair: Pair) -> None:
    """A learner stopped in order (a rollout, a scale-down) gives its robots up: a trainer's
    next call, wherever it lands, finds the session driven again, nothing lost."""
    fleet = pair.fleet
    clients = dict(zip(("learner", "learner-2"), pair.clients("dan"), strict=True))
    addresses = {"learner": fleet.plan.address("learner"), "learner-2": pair.second.grpc}
    sid = start(clients["learner-2"], "kuri-4", "dan").session_id
    count = clients["learner-2"].feedback(sid, value=1.0).feedback_count
    lease = pair.holder("kuri-4")
    assert lease is not None
    driver = next(name for name, address in addresses.items() if address == lease.address)
    other = next(name for name in addresses if name != driver)
    process = fleet.launcher.process(driver)
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=30) == 0
    session = clients[other].feedback(sid, value=-1.0)  # taken up where it landed, or before
    assert session.feedback_count == count + 1
    assert session.status == learner_pb2.SESSION_STATUS_RUNNING
    taken = pair.holder("kuri-4")
    assert taken is not None and taken.address == addresses[other]
    assert taken.token == lease.token + 2  # given up (its token spent), not left to run out
    service = pair.second if driver == "learner-2" else first_learner(fleet)
    fleet.launcher.start(service, timeout=60)


def first_learner(fleet: Fleet) -> Service:
    return next(s for s in fleet.plan.services() if s.name == "learner")
