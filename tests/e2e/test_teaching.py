"""A teaching session across every service, each its own process: real Zenoh, real gRPC, real
Redis behind knowledge and learner. kuri-1 is taught, kuri-2 uses what was shared, the learner
is killed mid-session and resumes, and bad requests get the right status codes."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import grpc
import pytest

from ling.knowledge.v1 import knowledge_pb2
from ling.learner.v1 import learner_pb2
from ling.waiting import wait_until
from ling_client import field_violations
from ling_tools.demo import Trainer, confirm

from .conftest import Fleet

pytestmark = pytest.mark.slow


def code_of(call: object) -> grpc.StatusCode:
    assert isinstance(call, grpc.RpcError) and isinstance(call, grpc.Call)
    return call.code()


def test_bad_requests_get_the_right_codes(fleet: Fleet) -> None:
    def fails(call: Callable[[], object]) -> tuple[grpc.StatusCode, str, list[str]]:
        """The code, the message and the BadRequest fields of a call that must fail."""
        with pytest.raises(grpc.RpcError) as caught:
            call()
        error = caught.value
        assert isinstance(error, grpc.Call)
        return error.code(), str(error.details()), list(field_violations(error))

    def start(robot_id: str, command: str, praise: list[str] | None = None) -> Callable[[], object]:
        request = learner_pb2.StartTaskRequest(
            robot_id=robot_id, command=command, trainer="a", praise_examples=praise
        )
        return lambda: fleet.learner("a").start_task(request, timeout=30)

    code, why, _ = fails(start("kuri-9", "go"))
    assert code == grpc.StatusCode.NOT_FOUND and "kuri-9" in why
    code, why, _ = fails(lambda: fleet.learner("a").get_session(session_id="nope"))
    assert code == grpc.StatusCode.NOT_FOUND and "nope" in why
    code, why, fields = fails(start("kuri-1", "go " * 400))
    assert code == grpc.StatusCode.INVALID_ARGUMENT and "1,000" in why and fields == ["command"]
    code, why, fields = fails(start("kuri-1", "go to the bathroom, then the fridge"))
    assert code == grpc.StatusCode.INVALID_ARGUMENT and fields == ["command"], why
    assert "kuri-1 does not know 'bathroom' here: the living_room has charger, fridge" in why
    code, why, fields = fails(start("kuri/1", "go"))
    assert code == grpc.StatusCode.INVALID_ARGUMENT and fields == ["robot_id"]
    code, why, fields = fails(start("kuri-1", "go", ["yes"] * 11))
    assert code == grpc.StatusCode.INVALID_ARGUMENT and fields == ["praise_examples"]
    code, why, _ = fails(lambda: fleet.learner("a").feedback("nope", value=1.0))
    assert code == grpc.StatusCode.NOT_FOUND
    for huge in (1e308, -11.0, float("nan")):  # no one signal outweighs every later one
        code, why, fields = fails(partial(fleet.learner("a").feedback, "x", value=huge))
        assert code == grpc.StatusCode.INVALID_ARGUMENT and fields == ["value"], why
    no_feedback = learner_pb2.FeedbackRequest(session_id="x")
    code, why, fields = fails(lambda: fleet.learner("a").stub.Feedback(no_feedback, timeout=10))
    assert code == grpc.StatusCode.INVALID_ARGUMENT and fields == ["feedback"]
    no_cell = learner_pb2.ReplaceRequest(session_id="x")
    code, why, fields = fails(lambda: fleet.learner("a").stub.Replace(no_cell, timeout=10))
    assert code == grpc.StatusCode.INVALID_ARGUMENT and fields == ["cell"]
    entry = knowledge_pb2.KnowledgeEntry(command="go", formula="F (", trainer="a")
    code, why, fields = fails(lambda: fleet.knowledge("a").put(entry))
    assert code == grpc.StatusCode.INVALID_ARGUMENT and fields == ["entry.formula"]


def test_a_taught_task_is_shared_and_used_by_another_robot_without_feedback(fleet: Fleet) -> None:
    ann = Trainer(fleet.learner("ann"), "ann", seed=1, theta=0.0, step_seconds=0.2)
    taught = ann.teach("kuri-1", "go to the fridge", "F fridge", share=True, training=True)
    assert taught.learned == ["F fridge"], taught
    assert taught.feedback > 0
    listed = list(fleet.knowledge("bob").entries())
    assert [(e.command, e.formula, e.scope) for e in listed] == [
        ("go to the fridge", "F fridge", knowledge_pb2.SCOPE_FLEET)
    ]
    # ann's entry moves another trainer's robot unsupervised once someone else confirmed it
    match = (
        fleet.knowledge("bob")
        .lookup(knowledge_pb2.LookupRequest(command="go to the fridge", k=1))
        .matches[0]
    )
    assert not match.trusted
    (confirmed,) = confirm(fleet.knowledge("bob"), "bob", "home", "go to the fridge")
    assert [c.trainer for c in confirmed.confirmations] == ["bob"]
    bob = Trainer(fleet.learner("bob"), "bob", seed=2, theta=0.0, step_seconds=0.2)
    used = bob.teach("kuri-2", "go to the fridge", "F fridge", share=False, training=False)
    assert used.feedback == 0 and used.learned == ["F fridge"], used
    assert used.shown[-1] == (0, 0)  # it went to the fridge, untaught
    # The translator heard the shared pair on the bus and learns it.
    log = fleet.logs / "translator.log"
    heard = "learning the fleet's 'go to the fridge'"
    assert wait_until(lambda: heard in log.read_text(), 30, interval=0.2), log.read_text()


def test_a_learner_killed_mid_session_resumes_without_losing_feedback(fleet: Fleet) -> None:
    client = fleet.learner("ann")
    request = learner_pb2.StartTaskRequest(
        robot_id="kuri-1", command="go to the window", trainer="ann"
    )
    request.step_pause.FromMilliseconds(100)
    session = client.start_task(request)
    sid = session.session_id
    for value in (1.0, -1.0, 1.0, 1.0):
        session = client.feedback(sid, value=value)
    assert session.feedback_count == 4
    fleet.launcher.process("learner").kill()  # no chance to clean up
    fleet.launcher.process("learner").wait()
    learner = next(s for s in fleet.plan.services() if s.name == "learner")
    fleet.launcher.start(learner, timeout=60)
    resumed = client.get_session(robot_id="kuri-1")
    assert resumed.session_id == sid
    assert resumed.feedback_count == 4 and resumed.step >= session.step
    acts = wait_until(lambda: client.get_session(session_id=sid).step > resumed.step, 30)
    assert acts, "the resumed session does not act"
    client.feedback(sid, value=1.0)
    moved = client.replace(sid, (3, 0))
    assert moved.feedback_count == 5 and moved.episode == resumed.episode + 1
    with pytest.raises(grpc.RpcError) as caught:
        client.replace(sid, (99, 0))
    assert code_of(caught.value) == grpc.StatusCode.INVALID_ARGUMENT
    assert list(field_violations(caught.value)) == ["cell"]
    busy = learner_pb2.StartTaskRequest(robot_id="kuri-1", command="go to the oven", trainer="c")
    with pytest.raises(grpc.RpcError) as caught:
        fleet.learner("c").start_task(busy)
    assert code_of(caught.value) == grpc.StatusCode.FAILED_PRECONDITION
    finished = client.finish(sid, timeout=60)
    while finished.status in (
        learner_pb2.SESSION_STATUS_RESTARTING,
        learner_pb2.SESSION_STATUS_ASKING,
    ):
        finished = client.finish(sid, timeout=60)
    assert finished.status == learner_pb2.SESSION_STATUS_FINISHED and finished.learned


def test_an_untaught_robot_heads_somewhere(fleet: Fleet) -> None:
    """Issue 22: given no feedback, kuri-2 stayed in its corner, STAY and moves into the wall;
    now it never bumps into a wall and, after each split nobody judged, steps on for the
    leading reading."""
    client = fleet.learner("cy")
    request = learner_pb2.StartTaskRequest(
        robot_id="kuri-2",
        command="go to the window then go to the fridge",
        trainer="cy",
        training_mode=True,
    )
    request.step_pause.FromMilliseconds(50)
    session = client.start_task(request)
    start, cells = (session.cell.x, session.cell.y), set()

    def moved() -> bool:
        now = client.get_session(session_id=session.session_id)
        cells.add((now.cell.x, now.cell.y))
        return len(cells - {start}) >= 2 and now.step >= 6

    assert wait_until(moved, 30, interval=0.05), cells
    finished = client.finish(session.session_id, timeout=60)
    while finished.status in (
        learner_pb2.SESSION_STATUS_RESTARTING,
        learner_pb2.SESSION_STATUS_ASKING,
    ):
        finished = client.finish(session.session_id, timeout=60)
    assert finished.status == learner_pb2.SESSION_STATUS_FINISHED


def test_the_robot_asks_about_a_place_before_it_settles(fleet: Fleet) -> None:
    """Issue 22: where its leading readings disagree about a place, the finish signal is
    answered with a question; a yes said or sent judges the readings, a finish declines."""
    client = fleet.learner("cy")
    request = learner_pb2.StartTaskRequest(
        robot_id="kuri-2", command="go to the charger", trainer="cy", training_mode=True
    )
    request.step_pause.FromMilliseconds(50)
    session = client.start_task(request)
    sid = session.session_id
    assert wait_until(lambda: client.get_session(session_id=sid).step >= 3, 30, interval=0.05)
    asking = client.finish(sid, timeout=60)
    assert asking.status == learner_pb2.SESSION_STATUS_ASKING, asking
    assert asking.question.place in {"fridge", "charger", "oven", "table", "window"}
    assert asking.question.text == asking.remark and asking.question.place in asking.remark
    said = client.feedback(sid, text="yes, please", timeout=60)  # spoken: the answer
    assert said.feedback_count == asking.feedback_count + 1
    assert said.question != asking.question
    with pytest.raises(grpc.RpcError) as refused:
        while True:  # answer until it asks no more; then an answer is out of place
            client.answer(sid, False, timeout=60)
    assert refused.value.code() == grpc.StatusCode.FAILED_PRECONDITION
    finished = client.get_session(session_id=sid)  # the answers may have finished it
    while finished.status != learner_pb2.SESSION_STATUS_FINISHED:
        finished = client.finish(sid, timeout=60)
    assert finished.learned
