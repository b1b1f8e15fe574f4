"""gRPC ``LearnerService`` (proto/ling/learner/v1/learner.proto) over the session manager.

Who calls is the verified principal (``ling.security.principal``): a trainer starts sessions as
themself, on the robots of their own fleet only, and only a session's trainer (or an admin of
its fleet, or a service) reads it, watches it, or sends it Feedback, Replace and Finish;
anything else is PERMISSION_DENIED. Requests are checked here against ``ling.limits``; what is
refused raises a ``ling.errors`` class (here, in the manager, the session, the robots and the
peers) and the server's interceptor gives its code: a bad request is INVALID_ARGUMENT naming the
field, an unknown session or robot (one not on the bus) NOT_FOUND, a request the session cannot
take now (busy robot, finished session, late feedback) FAILED_PRECONDITION, a session beyond its
trainer's share of the learner RESOURCE_EXHAUSTED, an unreachable robot or peer UNAVAILABLE, a
session that takes no request in time DEADLINE_EXCEEDED.

A call about a session that another learner drives is checked here and passed on to it
(``learner.forwarding``); a session's state is read from the shared store by any learner.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import cast

import grpc
from google.protobuf.duration_pb2 import Duration
from google.protobuf.timestamp_pb2 import Timestamp

from learner.algorithms.questions import Question
from learner.forwarding import Forwarder
from learner.manager import SessionManager, Snapshot, new_session_id
from learner.reaction import MAX_REACTION_SECONDS, Reaction
from learner.session import Status, StepRecord, Task
from ling.bus import action_to_proto, cell_to_proto
from ling.errors import InvalidArgument, PermissionDenied
from ling.learner.v1 import learner_pb2, learner_pb2_grpc
from ling.limits import (
    MAX_EXAMPLES,
    MAX_FEEDBACK,
    MAX_FEEDBACK_AGE,
    MAX_STEP_SECONDS,
    check_id,
    check_name,
    check_range,
    check_text,
    check_texts,
)
from ling.security.principal import authorize, current, on_behalf

_STATUS = {
    Status.RUNNING: learner_pb2.SESSION_STATUS_RUNNING,
    Status.RESTARTING: learner_pb2.SESSION_STATUS_RESTARTING,
    Status.WAITING: learner_pb2.SESSION_STATUS_WAITING,
    Status.FINISHED: learner_pb2.SESSION_STATUS_FINISHED,
    Status.PAUSED: learner_pb2.SESSION_STATUS_PAUSED,
    Status.ASKING: learner_pb2.SESSION_STATUS_ASKING,
}
# The session's names for where a hypothesis came from (learner.session), as the enum says them.
_SOURCES = {
    "template": learner_pb2.HYPOTHESIS_SOURCE_TEMPLATE,
    "translator": learner_pb2.HYPOTHESIS_SOURCE_TRANSLATOR,
    "knowledge": learner_pb2.HYPOTHESIS_SOURCE_KNOWLEDGE,
    "instruction": learner_pb2.HYPOTHESIS_SOURCE_INSTRUCTION,
}


def task_of(request: learner_pb2.StartTaskRequest, fleet: str, step_seconds: float) -> Task:
    """The task a StartTask asks for; InvalidArgument naming the field when it is not one.

    ``fleet`` is the learner's: a trainer of another fleet may not teach its robots.
    ``step_seconds`` is the server's pause, taken when the request sets no step_pause.
    """
    check_id(request.robot_id, "robot_id")
    caller = current()
    if caller is not None and not caller.is_service and caller.fleet != fleet:
        raise PermissionDenied(
            f"this learner teaches the robots of fleet {fleet}, not of {caller.fleet}"
        )
    trainer, _ = on_behalf(request.trainer, fleet, f"teach robot {request.robot_id}")
    if request.HasField("step_pause"):
        step_seconds = check_range(
            "step_pause", _seconds(request.step_pause), 0.0, MAX_STEP_SECONDS
        )
    return Task(
        session_id=new_session_id(request.robot_id),
        robot_id=request.robot_id,
        command=check_text("command", request.command),
        trainer=check_name("trainer", trainer, required=True),
        fleet=fleet,
        share=request.share,
        training=request.training_mode,
        step_seconds=step_seconds,
        praise=check_texts("praise_examples", request.praise_examples, MAX_EXAMPLES),
        blame=check_texts("blame_examples", request.blame_examples, MAX_EXAMPLES),
        reaction=reaction_of(request),
    )


def reaction_of(request: learner_pb2.StartTaskRequest) -> Reaction:
    """The trainer's reaction time a StartTask asks for: the seed's where a bound is unset."""
    seed = Reaction()
    if not request.HasField("reaction"):
        return seed
    given = request.reaction
    low, high = (
        check_range(f"reaction.{name}", _seconds(getattr(given, name)), 0.0, MAX_REACTION_SECONDS)
        if given.HasField(name)
        else default
        for name, default in (("min", seed.min_seconds), ("max", seed.max_seconds))
    )
    if low > high:
        unset = ", the default" if not given.HasField("min") else ""
        raise InvalidArgument(
            "reaction", f"min ({low:g} s{unset}) must not exceed max ({high:g} s)"
        )
    return Reaction(low, high)


def _seconds(duration: Duration) -> float:
    # nanoseconds, an int of any size: a timedelta overflows on a Duration's far ends
    return duration.ToNanoseconds() / 1e9


def session_to_proto(snapshot: Snapshot) -> learner_pb2.Session:
    task = snapshot.task
    started = Timestamp()
    started.FromNanoseconds(int(task.started * 1e9))
    reaction = learner_pb2.ReactionTime()
    reaction.min.FromNanoseconds(round(task.reaction.min_seconds * 1e9))
    reaction.max.FromNanoseconds(round(task.reaction.max_seconds * 1e9))
    return learner_pb2.Session(
        session_id=task.session_id,
        robot_id=task.robot_id,
        command=task.command,
        trainer=task.trainer,
        status=_STATUS[snapshot.status],
        round=task.round,
        step=snapshot.step,
        hypotheses=[
            learner_pb2.Hypothesis(formula=f, weight=w, source=_SOURCES[s])
            for f, w, s in snapshot.hypotheses
        ],
        learned=snapshot.learned,
        cell=cell_to_proto(snapshot.cell),
        feedback_count=snapshot.feedback_count,
        started=started,
        environment=snapshot.environment,
        episode=snapshot.episode,
        fleet=task.fleet,
        problem=snapshot.problem,
        reaction=reaction,
        ambiguity=snapshot.ambiguity,
        remark=snapshot.remark,
        question=None if snapshot.question is None else question_to_proto(snapshot.question),
    )


def question_to_proto(question: Question) -> learner_pb2.Question:
    return learner_pb2.Question(
        text=question.text,
        kind=cast(
            learner_pb2.QuestionKind,
            learner_pb2.QuestionKind.Value(f"QUESTION_KIND_{question.kind.upper()}"),
        ),
        place=question.place,
        other=question.other,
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


class LearnerServicer(learner_pb2_grpc.LearnerServiceServicer):
    def __init__(self, manager: SessionManager, forwarder: Forwarder) -> None:
        self.manager = manager
        self.forwarder = forwarder

    def _theirs(self, session_id: str, what: str) -> str:
        """``session_id`` if the caller may ``what`` in it: the session's trainer, an admin of
        its fleet, or a service; PermissionDenied otherwise, NotFound for no such session."""
        task = self.manager.get(session_id).task
        authorize(task.trainer, task.fleet, f"{what} session {session_id}")
        return session_id

    def StartTask(
        self, request: learner_pb2.StartTaskRequest, context: grpc.ServicerContext
    ) -> learner_pb2.StartTaskResponse:
        teaching = self.manager.teaching
        task = task_of(request, teaching.fleet, teaching.step_seconds)
        return learner_pb2.StartTaskResponse(session=session_to_proto(self.manager.start(task)))

    def Feedback(
        self, request: learner_pb2.FeedbackRequest, context: grpc.ServicerContext
    ) -> learner_pb2.FeedbackResponse:
        which = request.WhichOneof("feedback")
        if which is None:
            raise InvalidArgument("feedback", "needs a value or a text")
        if which == "value":
            check_range("value", request.value, -MAX_FEEDBACK, MAX_FEEDBACK)  # NaN too
        text = check_text("text", request.text) if which == "text" else None
        value = request.value if which == "value" else None
        age = check_range("age", _seconds(request.age), 0.0, MAX_FEEDBACK_AGE)
        judged = time.time() - age  # on this learner's clock: a forwarded request says its age
        session_id = self._theirs(request.session_id, "give feedback in")
        session = self.forwarder.call(
            session_id,
            lambda: session_to_proto(
                self.manager.feedback(session_id, value, text, request.step, judged)
            ),
            lambda learner: learner.feedback(
                session_id,
                value,
                text,
                request.step,
                age=min(time.time() - judged, MAX_FEEDBACK_AGE),  # its wait is not its fault
                timeout=context.time_remaining(),
            ),
        )
        return learner_pb2.FeedbackResponse(session=session)

    def Finish(
        self, request: learner_pb2.FinishRequest, context: grpc.ServicerContext
    ) -> learner_pb2.FinishResponse:
        session_id = self._theirs(request.session_id, "finish")
        session = self.forwarder.call(
            session_id,
            lambda: session_to_proto(self.manager.finish(session_id)),
            lambda learner: learner.finish(session_id, timeout=context.time_remaining()),
        )
        return learner_pb2.FinishResponse(session=session)

    def Answer(
        self, request: learner_pb2.AnswerRequest, context: grpc.ServicerContext
    ) -> learner_pb2.AnswerResponse:
        session_id = self._theirs(request.session_id, "answer in")
        session = self.forwarder.call(
            session_id,
            lambda: session_to_proto(self.manager.answer(session_id, request.yes)),
            lambda learner: learner.answer(
                session_id, request.yes, timeout=context.time_remaining()
            ),
        )
        return learner_pb2.AnswerResponse(session=session)

    def Replace(
        self, request: learner_pb2.ReplaceRequest, context: grpc.ServicerContext
    ) -> learner_pb2.ReplaceResponse:
        if not request.HasField("cell"):
            raise InvalidArgument("cell", "must be set: the cell to put the robot in")
        cell = (request.cell.x, request.cell.y)
        session_id = self._theirs(request.session_id, "move the robot of")
        session = self.forwarder.call(
            session_id,
            lambda: session_to_proto(self.manager.replace(session_id, cell)),
            lambda learner: learner.replace(session_id, cell, timeout=context.time_remaining()),
        )
        return learner_pb2.ReplaceResponse(session=session)

    def GetSession(
        self, request: learner_pb2.GetSessionRequest, context: grpc.ServicerContext
    ) -> learner_pb2.GetSessionResponse:
        session_id = request.session_id
        if not session_id:  # the robot's latest session
            session_id = self.manager.latest(check_id(request.robot_id, "robot_id"))
        session_id = self._theirs(session_id, "read")
        return learner_pb2.GetSessionResponse(
            session=session_to_proto(self.manager.get(session_id))
        )

    def WatchSession(
        self, request: learner_pb2.WatchSessionRequest, context: grpc.ServicerContext
    ) -> Iterator[learner_pb2.WatchSessionResponse]:
        cancelled = threading.Event()
        context.add_callback(cancelled.set)
        session_id = self._theirs(request.session_id, "watch")

        def here() -> Iterator[learner_pb2.WatchSessionResponse]:
            for event in self.manager.watch(session_id, cancelled):
                if isinstance(event, StepRecord):
                    yield learner_pb2.WatchSessionResponse(step=step_to_proto(event))
                else:
                    yield learner_pb2.WatchSessionResponse(session=session_to_proto(event))

        yield from self.forwarder.watch(session_id, here, cancelled, context.add_callback)
