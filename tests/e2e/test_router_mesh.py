"""A fleet on a mesh of two routers, every service its own process: the services are spread
over both, and when a router is killed with SIGKILL the services that had joined it move to the
other, so that a session whose robot was on it goes on; the router restarted joins the mesh
again."""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ling.learner.v1 import learner_pb2
from ling.waiting import wait_until
from ling_tools.launcher import Service

from .conftest import Fleet, running_fleet

pytestmark = pytest.mark.slow
MOVED_S = 10.0  # a killed router's services are on the other well within this


@pytest.fixture(scope="module")
def mesh(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    with running_fleet(tiny_model, tmp_path_factory.mktemp("mesh"), routers=2) as fleet:
        yield fleet


def first_router(service: Service) -> str:
    return service.environ["LING_ZENOH_CONNECT"].split(",")[0]


def test_the_services_are_spread_over_the_routers(mesh: Fleet) -> None:
    services = [s for s in mesh.plan.services() if not s.router]
    assert {first_router(s) for s in services} == set(mesh.plan.routers)
    robots = [s for s in services if s.name.startswith("robot-adapter/")]
    assert {first_router(s) for s in robots} == set(mesh.plan.routers)  # one on each
    for service in services:  # and each knows them all, to move to another
        assert sorted(service.environ["LING_ZENOH_CONNECT"].split(",")) == sorted(mesh.plan.routers)


def test_a_session_goes_on_when_its_robots_router_is_killed(mesh: Fleet) -> None:
    (second,) = mesh.plan.mesh
    services = mesh.plan.services()
    router = next(s for s in services if s.router)
    robot = next(
        s.name.removeprefix("robot-adapter/")
        for s in services
        if s.name.startswith("robot-adapter/") and first_router(s) == second
    )
    learner = mesh.learner("ann")
    request = learner_pb2.StartTaskRequest(
        robot_id=robot, command="go to the window", trainer="ann"
    )
    request.step_pause.FromMilliseconds(100)
    sid = learner.start_task(request).session_id
    assert learner.feedback(sid, value=1.0).feedback_count == 1
    assert wait_until(lambda: learner.get_session(session_id=sid).step >= 2, 30)

    before = learner.get_session(session_id=sid).step
    process = mesh.launcher.process(router.name)
    process.kill()
    killed = time.monotonic()
    process.wait()
    assert wait_until(lambda: learner.get_session(session_id=sid).step > before + 2, 3 * MOVED_S)
    took = time.monotonic() - killed
    print(f"{robot}'s session stepped on {took:.2f} s after its router's SIGKILL")
    assert took < MOVED_S, took
    assert learner.feedback(sid, value=1.0).feedback_count == 2

    mesh.launcher.start(router, timeout=60)  # met by the launcher's router again
    other = next(r for r in mesh.plan.robots if r != robot)
    request.robot_id = other
    started = learner.start_task(request)  # the robot on the router that stayed
    assert wait_until(lambda: learner.get_session(session_id=started.session_id).step >= 2, 30)
    for session_id in (sid, started.session_id):
        assert finish(mesh, session_id).status == learner_pb2.SESSION_STATUS_FINISHED
    finished = learner.get_session(session_id=sid)
    log = (mesh.logs / f"robot-adapter-{robot}.log").read_text()
    executed = [int(seq) for seq in re.findall(rf"robot {robot} seq (\d+) [A-Z]+ ", log)]
    assert executed == sorted(set(executed))  # none twice, none out of order
    # every step the learner observed was executed once, and the command in flight at the
    # end at most
    assert finished.step <= len(executed) <= finished.step + 1, (finished.step, executed)


def finish(fleet: Fleet, session_id: str) -> learner_pb2.Session:
    learner = fleet.learner("ann")
    finished = learner.finish(session_id, timeout=60)
    while finished.status in (
        learner_pb2.SESSION_STATUS_RESTARTING,
        learner_pb2.SESSION_STATUS_ASKING,
    ):
        finished = learner.finish(session_id, timeout=60)
    return finished
