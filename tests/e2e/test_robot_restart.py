"""A robot adapter killed with SIGKILL mid-session, across every service as processes, behind the
fleet's router and its access control: the learner pauses the session at once (the robot's
liveliness token goes), takes feedback meanwhile, and when the adapter is started again goes on
from the robot's start cell, in a new episode, numbering anew, without a command executed twice
or refused."""

from __future__ import annotations

import re
import time
from collections.abc import Callable

import pytest

from ling.learner.v1 import learner_pb2
from ling.waiting import poll

from .conftest import Fleet

pytestmark = pytest.mark.slow
ROBOT = "kuri-2"
PAUSED = learner_pb2.SESSION_STATUS_PAUSED
ROBOT_TIMEOUT = 10.0  # the fleet's LING_ROBOT_TIMEOUT: pausing must not wait for it
EXECUTED = re.compile(rf"robot {ROBOT} seq (\d+) [A-Z]+ ")


def until(
    get: Callable[[], learner_pb2.Session], ok: Callable[[learner_pb2.Session], bool]
) -> tuple[learner_pb2.Session, float]:
    """The first session state that is ``ok`` (polled), and the seconds it took."""
    began = time.monotonic()
    found = poll(lambda _: s if ok(s := get()) else None, 30, interval=0.02)
    assert found is not None, get()
    return found, time.monotonic() - began


def executed_per_boot(text: str) -> list[list[int]]:
    """The sequence numbers the adapter executed, per run of it (a run's log opens with its
    ready line)."""
    boots: list[list[int]] = []
    for line in text.splitlines():
        if f"robot {ROBOT} ready in" in line:
            boots.append([])
        elif (found := EXECUTED.search(line)) is not None:
            boots[-1].append(int(found.group(1)))
    return boots


def test_a_robot_killed_mid_session_pauses_it_and_it_resumes_from_the_start_cell(
    fleet: Fleet,
) -> None:
    client = fleet.learner("ann")
    request = learner_pb2.StartTaskRequest(
        robot_id=ROBOT, command="go to the window", trainer="ann", training_mode=True
    )
    request.step_pause.FromMilliseconds(200)
    started = client.start_task(request)
    sid, start = started.session_id, (started.cell.x, started.cell.y)

    def get() -> learner_pb2.Session:
        return client.get_session(session_id=sid)

    elsewhere = (3, 0) if start != (3, 0) else (0, 0)
    moved = client.replace(sid, elsewhere)  # away from where a restart puts it
    until(get, lambda s: s.step > moved.step)  # acting there
    adapter = fleet.launcher.process(f"robot-adapter/{ROBOT}")
    adapter.kill()
    adapter.wait()
    paused, pausing = until(get, lambda s: s.status == PAUSED)
    assert pausing < ROBOT_TIMEOUT / 4, pausing
    assert "left the bus" in paused.problem
    acknowledged = client.feedback(sid, value=-1.0)  # the trainer goes on meanwhile
    assert acknowledged.feedback_count == paused.feedback_count + 1
    service = next(s for s in fleet.plan.services() if s.name == f"robot-adapter/{ROBOT}")
    spawned = time.monotonic()
    fleet.launcher.start(service, timeout=60)  # returns once its token is heard
    starting = time.monotonic() - spawned
    resumed, resuming = until(get, lambda s: s.status != PAUSED)
    print(
        f"paused {pausing:.2f} s after SIGKILL; the adapter was up {starting:.2f} s after it "
        f"was started again, and the session resumed {resuming:.2f} s after that"
    )
    assert resuming < 5, resuming
    assert resumed.episode == paused.episode + 1 and not resumed.problem
    assert resumed.feedback_count == acknowledged.feedback_count  # nothing acknowledged lost
    said = (fleet.logs / "learner.log").read_text()
    assert f"episode {resumed.episode} begins at {start}" in said  # resynchronised to the cell
    until(get, lambda s: s.step > resumed.step)  # and acts on
    finished = client.finish(sid, timeout=60)
    while finished.status in (
        learner_pb2.SESSION_STATUS_RESTARTING,
        learner_pb2.SESSION_STATUS_ASKING,
    ):
        finished = client.finish(sid, timeout=60)
    assert finished.status == learner_pb2.SESSION_STATUS_FINISHED
    robot_log = (fleet.logs / f"robot-adapter-{ROBOT}.log").read_text()
    boots = executed_per_boot(robot_log)
    assert len(boots) == 2 and boots[1][0] == 1, boots  # the count anew after the restart
    for numbers in boots:
        assert numbers == sorted(set(numbers)), numbers  # none executed twice
    executed = sum(len(numbers) for numbers in boots)
    # every step the learner observed was executed once; the command in flight at the kill
    # may have been executed and its result lost with the process
    assert finished.step <= executed <= finished.step + 1, (finished.step, boots)
    assert "refused" not in robot_log
