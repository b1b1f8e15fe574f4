"""gRPC ``Learner`` (proto/ling/v1/learner.proto) over the session manager.

Requests are checked here, and every domain error maps to a status code in ``_status`` and
nowhere else: a bad request is INVALID_ARGUMENT with the reason, an unknown session or robot
NOT_FOUND, a request the session cannot take now (busy robot, finished session, late feedback)
FAILED_PRECONDITION, an unreachable robot or peer UNAVAILABLE.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import TimeoutError as FutureTimeout
from contextlib import contextmanager
from typing import TypeVar

import grpc
from google.protobuf.timestamp_pb2 import Timestamp

from learner.manager import SessionManager, Snapshot, UnknownRobot, UnknownSession, new_session_id
from learner.peers import PeerUnavailable
from learner.session import SessionError, Status, StepRecord, Task
from ling.bus import action_to_proto, cell_to_proto, check_id
from ling.v1 import learner_pb2, learner_pb2_grpc
from ling_client import RobotRefused, RobotUnreachable

T = TypeVar("T")
MAX_TEXT = 1_000
MAX_EXAMPLES = 10

_STATUS = {
    Status.RUNNING: learner_pb2.SESSION_STATUS_RUNNING,
    Status.RESTARTING: learner_pb2.SESSION_STATUS_RESTARTING,
    Status.WAITING: learner_pb2.SESSION_STATUS_WAITING,
    Status.FINISHED: learner_pb2.SESSION_STATUS_FINISHED,
}


def _status(exc: Exception) -> grpc.StatusCode:
    if isinstance(exc, UnknownSession | UnknownRobot):
        return grpc.StatusCode.NOT_FOUND
    if isinstance(exc, SessionError | RobotRefused):
        return grpc.StatusCode.FAILED_PRECONDITION
    if isinstance(exc, ValueError):
        return grpc.StatusCode.INVALID_ARGUMENT
    if isinstance(exc, RobotUnreachable | PeerUnavailable):
        return grpc.StatusCode.UNAVAILABLE
    if isinstance(exc, FutureTimeout):
        return grpc.StatusCode.DEADLINE_EXCEEDED
    return grpc.StatusCode.INTERNAL


@contextmanager
def _answering(context: grpc.ServicerContext) -> Iterator[None]:
    try:
        yield
    except grpc.RpcError:
        raise  # an abort already on its way
    except (LookupError, ValueError, RuntimeError, FutureTimeout) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        context.abort(_status(exc), str(message) or type(exc).__name__)


def _text(value: str, what: str) -> str:
    if not value.strip():
        raise ValueError(f"{what} is empty")
    if len(value) > MAX_TEXT:
        raise ValueError(f"{what} has {len(value)} characters; at most {MAX_TEXT:,} are taken")
    return value


def _examples(values: list[str], what: str) -> tuple[str, ...]:
    if len(values) > MAX_EXAMPLES:
        raise ValueError(f"at most {MAX_EXAMPLES} {what} examples, not {len(values)}")
    return tuple(_text(v, f"a {what} example") for v in values)


def task_of(request: learner_pb2.StartTaskRequest, fleet: str, step_seconds: float) -> Task:
    """The task a StartTask asks for; ValueError with the reason when it is not one."""
    check_id(request.robot_id)
    if not 0.0 <= request.step_seconds <= 60.0 or math.isnan(request.step_seconds):
        raise ValueError(f"step_seconds must lie in [0, 60], not {request.step_seconds}")
    return Task(
        session_id=new_session_id(request.robot_id),
        robot_id=request.robot_id,
        command=_text(request.command, "the command"),
        trainer=_text(request.trainer, "the trainer"),
        fleet=fleet,
        share=request.share,
        training=request.training_mode,
        step_seconds=request.step_seconds or step_seconds,
        praise=_examples(list(request.praise_examples), "praise"),
        blame=_examples(list(request.blame_examples), "blame"),
    )


def session_to_proto(snapshot: Snapshot) -> learner_pb2.Session:
    task = snapshot.task
    started = Timestamp()
    started.FromNanoseconds(int(task.started * 1e9))
    return learner_pb2.Session(
        session_id=task.session_id,
        robot_id=task.robot_id,
        command=task.command,
        trainer=task.trainer,
        status=_STATUS[snapshot.status],
        round=task.round,
        step=snapshot.step,
        hypotheses=[
            learner_pb2.Hypothesis(formula=f, weight=w, source=s) for f, w, s in snapshot.hypotheses
        ],
        learned=snapshot.learned,
        cell=cell_to_proto(snapshot.cell),
        feedback_count=snapshot.feedback_count,
        started=started,
        environment=snapshot.environment,
        episode=snapshot.episode,
        fleet=task.fleet,
        problem=snapshot.problem,
    )


def step_to_proto(step: StepRecord) -> learner_pb2.Step:
    return learner_pb2.Step(
        step=step.step,
        cell=cell_to_proto(step.cell),
        action=action_to_proto(step.action),  # type: ignore[arg-type]
        vote_share=step.vote_share,
        arrived=cell_to_proto(step.arrived),
        episode=step.episode,
    )


class LearnerServicer(learner_pb2_grpc.LearnerServicer):
    def __init__(self, manager: SessionManager) -> None:
        self.manager = manager

    def _session(
        self, context: grpc.ServicerContext, work: Callable[[], Snapshot]
    ) -> learner_pb2.Session:
        with _answering(context):
            return session_to_proto(work())
        raise AssertionError("unreachable")  # abort raised

    def StartTask(
        self, request: learner_pb2.StartTaskRequest, context: grpc.ServicerContext
    ) -> learner_pb2.Session:
        teaching = self.manager.teaching
        return self._session(
            context,
            lambda: self.manager.start(task_of(request, teaching.fleet, teaching.step_seconds)),
        )

    def Feedback(
        self, request: learner_pb2.FeedbackRequest, context: grpc.ServicerContext
    ) -> learner_pb2.Session:
        def give() -> Snapshot:
            which = request.WhichOneof("feedback")
            if which is None:
                raise ValueError("feedback needs a value or a text")
            if which == "value" and not math.isfinite(request.value):
                raise ValueError(f"feedback value must be a finite number, not {request.value}")
            text = _text(request.text, "the feedback text") if which == "text" else None
            value = request.value if which == "value" else None
            return self.manager.feedback(request.session_id, value, text, request.step)

        return self._session(context, give)

    def Finish(
        self, request: learner_pb2.FinishRequest, context: grpc.ServicerContext
    ) -> learner_pb2.Session:
        return self._session(context, lambda: self.manager.finish(request.session_id))

    def Replace(
        self, request: learner_pb2.ReplaceRequest, context: grpc.ServicerContext
    ) -> learner_pb2.Session:
        def place() -> Snapshot:
            if not request.HasField("cell"):
                raise ValueError("replace needs the cell to put the robot in")
            return self.manager.replace(request.session_id, (request.cell.x, request.cell.y))

        return self._session(context, place)

    def GetSession(
        self, request: learner_pb2.GetSessionRequest, context: grpc.ServicerContext
    ) -> learner_pb2.Session:
        def read() -> Snapshot:
            if request.session_id:
                return self.manager.get(request.session_id)
            check_id(request.robot_id)
            return self.manager.get(self.manager.latest(request.robot_id))

        return self._session(context, read)

    def WatchSession(
        self, request: learner_pb2.WatchSessionRequest, context: grpc.ServicerContext
    ) -> Iterator[learner_pb2.SessionEvent]:
        cancelled = threading.Event()
        context.add_callback(cancelled.set)
        with _answering(context):
            for event in self.manager.watch(request.session_id, cancelled):
                if isinstance(event, StepRecord):
                    yield learner_pb2.SessionEvent(step=step_to_proto(event))
                else:
                    yield learner_pb2.SessionEvent(session=session_to_proto(event))
