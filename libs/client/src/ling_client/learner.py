"""The learner's gRPC API: teaching sessions, one per robot."""

from __future__ import annotations

import grpc

from ling.learner.v1 import learner_pb2, learner_pb2_grpc
from ling.robot.v1 import robot_pb2
from ling_client.channel import ChannelSettings, Client

# StartTask, Replace, Finish and Answer wait for the robot (each question up to the learner's
# LING_ROBOT_TIMEOUT, 30 s by default), and Finish and Answer for the episode they may restart.
ROBOT_TIMEOUT = 120.0


class LearnerClient(Client):
    SERVICE = learner_pb2.DESCRIPTOR.services_by_name["LearnerService"].full_name
    RETRYABLE = (
        "GetSession",
        "WatchSession",
    )

    def __init__(
        self,
        address: str,
        settings: ChannelSettings | None = None,
        robot_timeout: float = ROBOT_TIMEOUT,
    ) -> None:
        super().__init__(address, settings)
        self.stub = learner_pb2_grpc.LearnerServiceStub(self.channel)
        self.robot_timeout = robot_timeout

    def _robot_deadline(self, timeout: float | None) -> float:
        return self.robot_timeout if timeout is None else timeout

    def start_task(
        self, request: learner_pb2.StartTaskRequest, timeout: float | None = None
    ) -> learner_pb2.Session:
        """Start a task; the robot begins to act."""
        return self.stub.StartTask(request, timeout=self._robot_deadline(timeout)).session

    def feedback(
        self,
        session_id: str,
        value: float | None = None,
        text: str | None = None,
        step: int = 0,
        age: float | None = None,
        timeout: float | None = None,
    ) -> learner_pb2.Session:
        """Evaluative (``value``) or spoken (``text``) feedback, about ``step`` (0: the step the
        trainer's reaction time points at), given ``age`` seconds before this call."""
        if (value is None) == (text is None):
            raise ValueError("feedback is either a value or a text")
        request = learner_pb2.FeedbackRequest(session_id=session_id, step=step)
        if age is not None:
            request.age.FromNanoseconds(round(age * 1e9))
        if value is not None:
            request.value = value
        else:
            request.text = str(text)
        return self.stub.Feedback(request, timeout=self.deadline(timeout)).session

    def finish(self, session_id: str, timeout: float | None = None) -> learner_pb2.Session:
        """The trainer's finish signal; RESTARTING when the learner asks for another episode."""
        request = learner_pb2.FinishRequest(session_id=session_id)
        return self.stub.Finish(request, timeout=self._robot_deadline(timeout)).session

    def answer(
        self, session_id: str, yes: bool, timeout: float | None = None
    ) -> learner_pb2.Session:
        """Yes or no to the question the robot asked (``Session.question``, while ASKING)."""
        request = learner_pb2.AnswerRequest(session_id=session_id, yes=yes)
        return self.stub.Answer(request, timeout=self._robot_deadline(timeout)).session

    def replace(
        self, session_id: str, cell: tuple[int, int], timeout: float | None = None
    ) -> learner_pb2.Session:
        """Pick the robot up and put it in ``cell``: a new episode begins there."""
        request = learner_pb2.ReplaceRequest(
            session_id=session_id, cell=robot_pb2.Cell(x=cell[0], y=cell[1])
        )
        return self.stub.Replace(request, timeout=self._robot_deadline(timeout)).session

    def get_session(
        self, session_id: str = "", robot_id: str = "", timeout: float | None = None
    ) -> learner_pb2.Session:
        """A session by its id, or a robot's latest."""
        request = learner_pb2.GetSessionRequest(session_id=session_id, robot_id=robot_id)
        return self.stub.GetSession(request, timeout=self.deadline(timeout)).session

    def watch_session(self, session_id: str) -> grpc.CallIterator[learner_pb2.WatchSessionResponse]:
        """The session's events (a step or the session) as they happen, without a deadline;
        ``cancel()`` ends them."""
        return self.stub.WatchSession(learner_pb2.WatchSessionRequest(session_id=session_id))
