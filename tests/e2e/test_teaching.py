"""A teaching session across every service, each its own process: real Zenoh, real gRPC, real
Redis behind knowledge and learner. kuri-1 is taught, kuri-2 uses what was shared, the learner
is killed mid-session and resumes, and bad requests get the right status codes."""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import grpc
import pytest
import redis

from ling.demo import Trainer
from ling.launcher import FleetPlan, Launcher, free_port, router
from ling.v1 import (
    common_pb2,
    knowledge_pb2,
    knowledge_pb2_grpc,
    learner_pb2,
    learner_pb2_grpc,
)

pytestmark = pytest.mark.slow
REDIS = "redis://127.0.0.1:6379/0"


@dataclass
class Fleet:
    plan: FleetPlan
    launcher: Launcher
    learner: learner_pb2_grpc.LearnerStub
    knowledge: knowledge_pb2_grpc.KnowledgeStub
    logs: Path


@pytest.fixture(scope="module")
def fleet(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    var = tmp_path_factory.mktemp("fleet")
    prefix = f"test:{uuid.uuid4().hex[:8]}"
    plan = FleetPlan(
        var=var,
        zenoh=f"tcp/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in ("translator", "knowledge", "learner")},
        body="grid",
        extra={
            "translator": {"LING_TRANSLATOR_CHECKPOINT": str(tiny_model)},
            "knowledge": {
                "LING_REDIS_URL": REDIS,
                "LING_KNOWLEDGE_REDIS_PREFIX": f"{prefix}:knowledge",
            },
            "learner": {
                "LING_REDIS_URL": REDIS,
                "LING_LEARNER_REDIS_PREFIX": f"{prefix}:learner",
                "LING_LEARNER_EPISODE_STEPS": "25",
                "LING_ROBOT_TIMEOUT": "10",
            },
        },
    )
    with router(plan.zenoh) as bus:
        launcher = Launcher(var / "logs", bus)
        try:
            for service in plan.services():
                launcher.start(service, timeout=120)
            yield Fleet(
                plan,
                launcher,
                learner_pb2_grpc.LearnerStub(grpc.insecure_channel(plan.address("learner"))),
                knowledge_pb2_grpc.KnowledgeStub(grpc.insecure_channel(plan.address("knowledge"))),
                var / "logs",
            )
        finally:
            codes = launcher.stop()
            client = redis.Redis.from_url(REDIS)
            for key in client.scan_iter(f"*{prefix}:*"):  # knowledge braces its prefix
                client.delete(key)
    assert all(code == 0 for code in codes.values()), codes
    for log in (var / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name


def code_of(call: object) -> grpc.StatusCode:
    assert isinstance(call, grpc.RpcError) and isinstance(call, grpc.Call)
    return call.code()


def test_bad_requests_get_the_right_codes(fleet: Fleet) -> None:
    def fails(call: object, request: object) -> tuple[grpc.StatusCode, str]:
        with pytest.raises(grpc.RpcError) as caught:
            call(request, timeout=30)  # type: ignore[operator]
        error = caught.value
        assert isinstance(error, grpc.Call)
        return error.code(), str(error.details())

    start = learner_pb2.StartTaskRequest
    code, why = fails(fleet.learner.StartTask, start(robot_id="kuri-9", command="go", trainer="a"))
    assert code == grpc.StatusCode.NOT_FOUND and "kuri-9" in why
    code, why = fails(fleet.learner.GetSession, learner_pb2.GetSessionRequest(session_id="nope"))
    assert code == grpc.StatusCode.NOT_FOUND and "nope" in why
    code, why = fails(
        fleet.learner.StartTask, start(robot_id="kuri-1", command="go " * 400, trainer="a")
    )
    assert code == grpc.StatusCode.INVALID_ARGUMENT and "1,000" in why
    code, why = fails(fleet.learner.StartTask, start(robot_id="kuri/1", command="go", trainer="a"))
    assert code == grpc.StatusCode.INVALID_ARGUMENT
    code, why = fails(
        fleet.learner.Feedback, learner_pb2.FeedbackRequest(session_id="nope", value=1.0)
    )
    assert code == grpc.StatusCode.NOT_FOUND
    entry = knowledge_pb2.KnowledgeEntry(command="go", formula="F (", trainer="a")
    code, why = fails(fleet.knowledge.Put, knowledge_pb2.PutRequest(entry=entry))
    assert code == grpc.StatusCode.INVALID_ARGUMENT


def test_a_taught_task_is_shared_and_used_by_another_robot_without_feedback(fleet: Fleet) -> None:
    ann = Trainer(fleet.learner, "ann", seed=1, theta=0.0, step_seconds=0.2)
    taught = ann.teach("kuri-1", "go to the fridge", "F fridge", share=True, training=True)
    assert taught.learned == ["F fridge"], taught
    assert taught.feedback > 0
    listed = fleet.knowledge.List(knowledge_pb2.ListRequest(trainer="bob", fleet="home"))
    assert [(e.command, e.formula, e.scope) for e in listed.entries] == [
        ("go to the fridge", "F fridge", knowledge_pb2.SCOPE_FLEET)
    ]
    bob = Trainer(fleet.learner, "bob", seed=2, theta=0.0, step_seconds=0.2)
    used = bob.teach("kuri-2", "go to the fridge", "F fridge", share=False, training=False)
    assert used.feedback == 0 and used.learned == ["F fridge"], used
    assert used.shown[-1] == (0, 0)  # it went to the fridge, untaught
    # The translator heard the shared pair on the bus and learns it.
    deadline = time.monotonic() + 30
    log = fleet.logs / "translator.log"
    while "learning the fleet's 'go to the fridge'" not in log.read_text():
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.2)


def test_a_learner_killed_mid_session_resumes_without_losing_feedback(fleet: Fleet) -> None:
    stub = fleet.learner
    session = stub.StartTask(
        learner_pb2.StartTaskRequest(
            robot_id="kuri-1", command="go to the window", trainer="ann", step_seconds=0.1
        )
    )
    sid = session.session_id
    for value in (1.0, -1.0, 1.0, 1.0):
        session = stub.Feedback(learner_pb2.FeedbackRequest(session_id=sid, value=value))
    assert session.feedback_count == 4
    fleet.launcher.process("learner").kill()  # no chance to clean up
    fleet.launcher.process("learner").wait()
    learner = next(s for s in fleet.plan.services() if s.name == "learner")
    fleet.launcher.start(learner, timeout=60)
    resumed = stub.GetSession(learner_pb2.GetSessionRequest(robot_id="kuri-1"))
    assert resumed.session_id == sid
    assert resumed.feedback_count == 4 and resumed.step >= session.step
    deadline = time.monotonic() + 30
    while stub.GetSession(learner_pb2.GetSessionRequest(session_id=sid)).step <= resumed.step:
        assert time.monotonic() < deadline, "the resumed session does not act"
        time.sleep(0.1)
    stub.Feedback(learner_pb2.FeedbackRequest(session_id=sid, value=1.0))
    moved = stub.Replace(learner_pb2.ReplaceRequest(session_id=sid, cell=common_pb2.Cell(x=3, y=0)))
    assert moved.feedback_count == 5 and moved.episode == resumed.episode + 1
    busy = learner_pb2.StartTaskRequest(robot_id="kuri-1", command="go to the oven", trainer="c")
    with pytest.raises(grpc.RpcError) as caught:
        stub.StartTask(busy)
    assert code_of(caught.value) == grpc.StatusCode.FAILED_PRECONDITION
    finished = stub.Finish(learner_pb2.FinishRequest(session_id=sid), timeout=60)
    while finished.status == learner_pb2.SESSION_STATUS_RESTARTING:
        finished = stub.Finish(learner_pb2.FinishRequest(session_id=sid), timeout=60)
    assert finished.status == learner_pb2.SESSION_STATUS_FINISHED and finished.learned
