"""The learner's messages: StartTask's step pause and reaction time as Durations, hypothesis
sources as an enum."""

from __future__ import annotations

from datetime import timedelta

import pytest

from learner.manager import Snapshot
from learner.reaction import Reaction
from learner.servicer import session_to_proto, task_of
from learner.session import Status, Task
from ling.errors import InvalidArgument
from ling.learner.v1 import learner_pb2

SERVER_PAUSE = 1.0


def start(pause: timedelta | None = None) -> learner_pb2.StartTaskRequest:
    request = learner_pb2.StartTaskRequest(robot_id="kuri-1", command="go", trainer="ann")
    if pause is not None:
        request.step_pause.FromTimedelta(pause)
    return request


@pytest.mark.parametrize(
    ("pause", "seconds"),
    [(None, SERVER_PAUSE), (timedelta(0), 0.0), (timedelta(milliseconds=250), 0.25)],
)
def test_an_unset_pause_is_the_servers_and_zero_is_a_pause(
    pause: timedelta | None, seconds: float
) -> None:
    assert task_of(start(pause), "home", SERVER_PAUSE).step_seconds == seconds


@pytest.mark.parametrize("pause", [timedelta(seconds=-1), timedelta(seconds=60, microseconds=1)])
def test_a_pause_outside_zero_to_sixty_seconds_is_refused(pause: timedelta) -> None:
    with pytest.raises(ValueError, match="step_pause"):
        task_of(start(pause), "home", SERVER_PAUSE)


@pytest.mark.parametrize("seconds", [-(2**63), 2**63 - 1])
def test_a_pause_at_the_ends_of_a_duration_is_refused_not_a_crash(seconds: int) -> None:
    request = start()
    request.step_pause.seconds = seconds  # beyond what a timedelta holds (found by tests/fuzz)
    with pytest.raises(ValueError, match="step_pause"):
        task_of(request, "home", SERVER_PAUSE)


def test_an_unset_reaction_time_is_the_seeds_and_either_bound_may_be_set_alone() -> None:
    assert task_of(start(), "home", SERVER_PAUSE).reaction == Reaction(0.2, 0.8)
    request = start()
    request.reaction.max.FromMilliseconds(1500)  # a slower trainer
    assert task_of(request, "home", SERVER_PAUSE).reaction == Reaction(0.2, 1.5)
    request.reaction.min.FromMilliseconds(0)
    assert task_of(request, "home", SERVER_PAUSE).reaction == Reaction(0.0, 1.5)
    shown = session_to_proto(snapshot(task_of(request, "home", SERVER_PAUSE))).reaction
    assert (shown.min.ToMilliseconds(), shown.max.ToMilliseconds()) == (0, 1500)


@pytest.mark.parametrize(
    ("low_ms", "high_ms", "field"),
    [(900, None, "reaction"), (None, 10_001, "reaction.max"), (-1, None, "reaction.min")],
)
def test_a_reaction_time_out_of_order_or_range_is_refused_naming_its_field(
    low_ms: int | None, high_ms: int | None, field: str
) -> None:
    request = start()
    for bound, ms in ((request.reaction.min, low_ms), (request.reaction.max, high_ms)):
        if ms is not None:
            bound.FromMilliseconds(ms)
    with pytest.raises(InvalidArgument) as caught:
        task_of(request, "home", SERVER_PAUSE)
    assert caught.value.field == field


def snapshot(task: Task, sources: tuple[str, ...] = ()) -> Snapshot:
    return Snapshot(
        task=task,
        status=Status.RUNNING,
        step=0,
        episode=1,
        feedback_count=0,
        learned=(),
        cell=(0, 0),
        environment="living_room",
        problem="",
        hypotheses=tuple((f"F p{i}", 1.0, name) for i, name in enumerate(sources)),
    )


def test_every_source_of_a_session_has_its_enum_value() -> None:
    names = ("template", "translator", "knowledge", "instruction")
    sources = [
        h.source
        for h in session_to_proto(
            snapshot(task_of(start(), "home", SERVER_PAUSE), names)
        ).hypotheses
    ]
    assert [learner_pb2.HypothesisSource.Name(s) for s in sources] == [
        f"HYPOTHESIS_SOURCE_{name.upper()}" for name in names
    ]
