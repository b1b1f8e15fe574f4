"""What requests leave behind in a real learner, on the fleet's bus (the launcher's router with
its access control), beside a real robot adapter (grid body) and knowledge, each its own
process: a learner just started teaches the robot, StartTask for robots that do not exist
answers NOT_FOUND at once and leaves no thread, and many short sessions leave the learner's
threads and memory where they were."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import grpc
import pytest

from ling.learner.v1 import learner_pb2
from ling.limits import ROBOT_PRESENCE_SECONDS
from ling.waiting import wait_until
from ling_client import LearnerClient
from ling_tools.launcher import FleetPlan, Launcher, free_port, router

pytestmark = pytest.mark.slow
ROBOT = "kuri-1"


@dataclass
class Learner:
    client: LearnerClient
    pid: int

    def status(self, field: str) -> int:
        """A number of /proc/<pid>/status: Threads, VmRSS (kB)."""
        for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
            name, _, value = line.partition(":")
            if name == field:
                return int(value.split()[0])
        raise KeyError(field)


@pytest.fixture(scope="module")
def learner(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Learner]:
    var = tmp_path_factory.mktemp("fleet")
    plan = FleetPlan(
        var=var,
        zenoh=f"tls/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in ("translator", "knowledge", "learner")},
        robots=(ROBOT,),
        body="grid",
        extra={
            "learner": {
                "LING_LEARNER_TOP_P": "0",  # no translator runs
                "LING_LEARNER_TOP_K": "0",
                "LING_LEARNER_STEP_SECONDS": "0.05",
                "LING_ROBOT_TIMEOUT": "30",  # as under ling up: NOT_FOUND must not wait for it
            }
        },
    )
    plan.prepare()
    with router(plan) as bus:
        launcher = Launcher(var / "logs", bus, plan.credentials())
        try:
            for service in plan.services():
                if service.name != "translator":
                    launcher.start(service, timeout=120)
            with LearnerClient(plan.address("learner"), plan.channel("ann")) as client:
                yield Learner(client, launcher.process("learner").pid)
        finally:
            codes = launcher.stop()
    assert all(code == 0 for code in codes.values()), codes
    for log in (var / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name


def start(learner: Learner, robot_id: str) -> learner_pb2.Session:
    request = learner_pb2.StartTaskRequest(
        robot_id=robot_id, command="go to the window", trainer="ann"
    )
    return learner.client.start_task(request, timeout=60)


def test_a_learner_that_just_started_teaches_a_robot_on_the_bus(learner: Learner) -> None:
    """The first request of a learner serving a moment ago: it heard the robot's token."""
    session = start(learner, ROBOT)
    assert learner.client.finish(session.session_id).status == learner_pb2.SESSION_STATUS_FINISHED


def unknown(learner: Learner, robot_id: str) -> float:
    """Seconds until StartTask for ``robot_id`` answered NOT_FOUND."""
    began = time.monotonic()
    with pytest.raises(grpc.RpcError) as caught:
        start(learner, robot_id)
    assert caught.value.code() == grpc.StatusCode.NOT_FOUND, caught.value.details()
    assert "no liveliness token" in str(caught.value.details())
    return time.monotonic() - began


def test_unknown_robots_are_not_found_at_once_and_leave_no_thread(learner: Learner) -> None:
    for n in range(4):  # the first calls start the server's workers
        unknown(learner, f"warm-{n}")
    before = learner.status("Threads")
    took = [unknown(learner, f"ghost-{n}") for n in range(32)]
    after = learner.status("Threads")
    print(f"threads {before} -> {after} after 32 unknown robots; slowest {max(took):.2f} s")
    assert max(took) < ROBOT_PRESENCE_SECONDS + 3, took
    assert after <= before + 1, (before, after)
    session = start(learner, ROBOT)  # a robot that is there is still taught
    assert learner.client.finish(session.session_id).status == learner_pb2.SESSION_STATUS_FINISHED


def short_session(learner: Learner) -> str:
    """A session that executes (no training): started, then finished at once."""
    session = start(learner, ROBOT)
    finished = learner.client.finish(session.session_id)
    assert finished.status == learner_pb2.SESSION_STATUS_FINISHED
    return session.session_id


def test_many_short_sessions_leave_threads_and_memory_bounded(learner: Learner) -> None:
    for _ in range(30):  # caches, pools and the allocator's arenas fill first
        short_session(learner)
    threads, rss = learner.status("Threads"), learner.status("VmRSS")
    ids = [short_session(learner) for _ in range(100)]
    grown = (learner.status("VmRSS") - rss) / 1024
    print(
        f"threads {threads} -> {learner.status('Threads')}, RSS {rss / 1024:.0f} -> "
        f"{learner.status('VmRSS') / 1024:.0f} MiB after 100 sessions"
    )
    assert learner.status("Threads") <= threads + 1
    assert grown < 10, f"RSS grew {grown:.1f} MiB over 100 sessions"
    # a finished session is read from the store: by id, as the robot's latest, and watched
    first = learner.client.get_session(ids[0])
    assert first.status == learner_pb2.SESSION_STATUS_FINISHED
    latest = learner.client.get_session(robot_id=ROBOT)
    assert latest.session_id == ids[-1]
    watched = list(learner.client.watch_session(ids[0]))
    assert [w.session.session_id for w in watched] == [ids[0]]
    with pytest.raises(grpc.RpcError) as caught:
        learner.client.feedback(ids[0], 1.0)
    assert caught.value.code() == grpc.StatusCode.FAILED_PRECONDITION


def test_feedback_counts_for_the_step_it_names_dated_by_its_age(learner: Learner) -> None:
    """A trainer's judgement of a step the robot has since left (a console sends the step it
    showed) is credited to that step, not refused; one dated before the step is refused."""
    request = learner_pb2.StartTaskRequest(
        robot_id=ROBOT, command="go to the window", trainer="ann", training_mode=True
    )
    request.step_pause.FromMilliseconds(300)
    request.reaction.max.FromSeconds(5)  # within 5 s of the next step, whatever the load
    sid = learner.client.start_task(request, timeout=60).session_id
    assert wait_until(lambda: learner.client.get_session(session_id=sid).step >= 2, 30, 0.01)
    assert learner.client.feedback(sid, value=-1.0, step=1).feedback_count == 1
    for age, code, words in (
        (30.0, grpc.StatusCode.FAILED_PRECONDITION, "before that step was shown"),
        (61.0, grpc.StatusCode.INVALID_ARGUMENT, "age"),
    ):
        with pytest.raises(grpc.RpcError) as caught:
            learner.client.feedback(sid, value=-1.0, step=1, age=age)
        assert caught.value.code() == code and words in str(caught.value.details())
    finished = learner_pb2.SESSION_STATUS_FINISHED
    assert wait_until(lambda: learner.client.finish(sid, timeout=60).status == finished, 120)


def test_a_watcher_of_a_session_that_finishes_gets_its_end(learner: Learner) -> None:
    session = start(learner, ROBOT)
    events: list[learner_pb2.WatchSessionResponse] = []
    stream = learner.client.watch_session(session.session_id)
    reading = threading.Thread(target=lambda: events.extend(stream))
    reading.start()
    assert wait_until(lambda: any(e.HasField("step") for e in events), 30, interval=0.01)
    learner.client.finish(session.session_id)
    reading.join(timeout=30)
    assert not reading.is_alive(), "the stream ended"
    assert events[-1].session.status == learner_pb2.SESSION_STATUS_FINISHED
