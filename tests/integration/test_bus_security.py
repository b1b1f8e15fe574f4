"""The bus's attacks of issue 15 as regression tests: a real router with the fleet's access
control (``ling.security.acl``) on loopback, and sessions that show the fleet's certificates.

A message the router drops never arrives, and no answer says "that is all"; so each test sends
what must be dropped first and then, from the same session, something that must arrive: the
router handles a session's messages in order, so once the second is heard the first would have
been heard too.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from ling.bus import CHANGES_KEY, BusConfig, alive_key, ask, open_session, robot_key
from ling.env import Action
from ling.healthcheck import Alive
from ling.security import acl, pki
from ling_client import RobotClient
from ling_tools.launcher import FleetPlan, free_port
from ling_tools.launcher import router as launcher_router

from .conftest import start_service, stop_service

ROBOTS = ("kuri-1", "kuri-2")
NAMES = (
    "router",
    "learner",
    "knowledge",
    "translator",
    "operator",
    *(f"robot-adapter/{robot}" for robot in ROBOTS),
)
Join = Callable[[str], zenoh.Session]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("bus-pki")
    pki.ensure(directory, NAMES)
    return directory


@pytest.fixture(scope="module")
def router(fleet: Path) -> Iterator[str]:
    """The fleet's router (the config ``python -m ling.security.acl`` writes); its endpoint."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    roster = acl.Roster(ROBOTS, ("operator",))
    config = acl.router_config(roster, (endpoint,), pki.credentials(fleet, "router"))
    with zenoh.open(zenoh.Config.from_json5(json.dumps(config))):
        yield endpoint


@pytest.fixture
def join(fleet: Path, router: str) -> Iterator[Join]:
    """Open a client session of the router as ``name``; all are closed after the test."""
    sessions: list[zenoh.Session] = []

    def session(name: str) -> zenoh.Session:
        bus = BusConfig(mode="client", connect=(router,))
        sessions.append(open_session(bus, pki.credentials(fleet, name)))
        return sessions[-1]

    yield session
    for opened in reversed(sessions):
        opened.close()


class Heard:
    """The payloads a subscriber hears, in order."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.samples: queue.Queue[str] = queue.Queue()
        session.declare_subscriber(key, lambda sample: self.samples.put(sample.payload.to_string()))

    def until(self, last: str, timeout: float = 10.0) -> list[str]:
        """Everything heard up to and with ``last``; fails if ``last`` does not come."""
        heard: list[str] = []
        while not heard or heard[-1] != last:
            try:
                heard.append(self.samples.get(timeout=timeout))
            except queue.Empty:
                pytest.fail(f"{last!r} never came; heard {heard}")
        return heard


def routed(sender: zenoh.Session, heard: Heard, key: str) -> None:
    """Put on ``key`` until ``heard`` hears it: the subscriber's declaration has reached the
    router, and everything its session declared before. What was heard is consumed."""
    for attempt in range(100):
        sender.put(key, f"route {attempt}")
        try:
            while heard.samples.get(timeout=0.1) != f"route {attempt}":
                continue  # an earlier attempt's, late
            return
        except queue.Empty:
            continue
    pytest.fail(f"no route for {key}")


def own_token(name: str) -> str:
    """The liveliness key expression ``name`` may hold or look for."""
    if name.startswith("robot-adapter/"):
        return alive_key("robot-adapter", name.removeprefix("robot-adapter/"))
    return "ling/v1/alive/**" if name == "operator" else f"ling/v1/alive/{name}/**"


def handled(session: zenoh.Session, name: str) -> None:
    """Return once the router has handled everything ``session`` sent so far: it answers the
    session's next question only after them."""
    list(session.liveliness().get(own_token(name), timeout=5))


def test_a_plain_tcp_client_cannot_open_a_session(router: str) -> None:
    plain = router.replace("tls/", "tcp/", 1)
    with pytest.raises(zenoh.ZError):
        open_session(BusConfig(mode="client", connect=(plain,)), None)


def test_a_tls_client_without_a_certificate_is_refused(fleet: Path, router: str) -> None:
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([router]))
    config.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(fleet / "ca.crt")))
    with pytest.raises(zenoh.ZError):
        zenoh.open(config)


def test_a_certificate_of_another_ca_is_refused(fleet: Path, router: str, tmp_path: Path) -> None:
    pki.ensure(tmp_path, ["robot-adapter/kuri-1"])  # same name, a stranger's CA
    foreign = pki.credentials(tmp_path, "robot-adapter/kuri-1")
    trusting = pki.Credentials(fleet / "ca.crt", foreign.cert, foreign.key)  # trusts the router
    with pytest.raises(zenoh.ZError):
        open_session(BusConfig(mode="client", connect=(router,)), trusting)


def test_a_robot_publishes_for_itself_only(join: Join) -> None:
    learner, kuri_2 = join("learner"), join("robot-adapter/kuri-2")
    states = Heard(learner, "ling/v1/robot/*/state")
    results = Heard(learner, "ling/v1/robot/*/result")
    routed(kuri_2, states, robot_key("kuri-2", "state"))
    routed(kuri_2, results, robot_key("kuri-2", "result"))
    kuri_2.put(robot_key("kuri-1", "state"), "forged state")
    kuri_2.put(robot_key("kuri-1", "result"), "forged result")
    kuri_2.put(robot_key("kuri-2", "result"), "own result")
    kuri_2.put(robot_key("kuri-2", "state"), "own state")
    assert results.until("own result") == ["own result"]
    assert states.until("own state") == ["own state"]


def test_a_robot_hears_its_own_actions_only_and_only_the_learner_sends_them(
    join: Join,
) -> None:
    learner, operator = join("learner"), join("operator")
    kuri_1, kuri_2 = join("robot-adapter/kuri-1"), join("robot-adapter/kuri-2")
    stolen = Heard(kuri_2, robot_key("kuri-1", "action"))  # refused: nothing ever arrives
    own = Heard(kuri_2, robot_key("kuri-2", "action"))
    actions = Heard(kuri_1, robot_key("kuri-1", "action"))
    routed(learner, actions, robot_key("kuri-1", "action"))
    routed(learner, own, robot_key("kuri-2", "action"))  # and so the stolen one's declaration
    operator.put(robot_key("kuri-1", "action"), "from the operator")
    handled(operator, "operator")
    kuri_2.put(robot_key("kuri-1", "action"), "from kuri-2")
    handled(kuri_2, "robot-adapter/kuri-2")
    learner.put(robot_key("kuri-1", "action"), "for kuri-1")
    learner.put(robot_key("kuri-2", "action"), "for kuri-2")
    assert actions.until("for kuri-1") == ["for kuri-1"]
    assert own.until("for kuri-2") == ["for kuri-2"]
    # kuri-2's own put reaches its own subscriber inside its session, never through the router.
    assert list(stolen.samples.queue) == ["from kuri-2"]


def test_only_knowledge_publishes_the_change_feed(join: Join) -> None:
    translator, knowledge = join("translator"), join("knowledge")
    changes = Heard(translator, CHANGES_KEY)
    routed(knowledge, changes, CHANGES_KEY)
    for name in ("learner", "operator", "translator", "robot-adapter/kuri-1"):
        forger = join(name)
        forger.put(CHANGES_KEY, f"forged by {name}")
        handled(forger, name)
    knowledge.put(CHANGES_KEY, "the change")
    assert changes.until("the change") == ["the change"]


def test_liveliness_tokens_only_under_ones_own_name(join: Join) -> None:
    operator, kuri_2 = join("operator"), join("robot-adapter/kuri-2")
    claimed = [("robot-adapter", "kuri-1"), ("learner", "x"), ("knowledge", "y")]
    held = [kuri_2.liveliness().declare_token(alive_key(*name)) for name in claimed]
    held.append(kuri_2.liveliness().declare_token(alive_key("robot-adapter", "kuri-2")))
    handled(kuri_2, "robot-adapter/kuri-2")
    tokens = operator.liveliness().get("ling/v1/alive/**", timeout=5)
    assert [str(r.ok.key_expr) for r in tokens if r.ok] == [alive_key("robot-adapter", "kuri-2")]
    for token in held:
        token.undeclare()


def test_a_robot_answers_on_its_own_queryables_only(join: Join) -> None:
    learner, kuri_1, kuri_2 = (
        join("learner"),
        join("robot-adapter/kuri-1"),
        join("robot-adapter/kuri-2"),
    )
    key = robot_key("kuri-1", "state")

    def answer(name: str) -> Callable[[zenoh.Query], None]:
        def reply(query: zenoh.Query) -> None:
            query.reply(key, name)

        return reply

    answering = [kuri_1.declare_queryable(key, answer("kuri-1"))]
    assert ask(learner, key, timeout=10) is not None  # routed
    assert ask(kuri_2, key, timeout=1) is None  # a robot may not ask another robot
    answering.append(kuri_2.declare_queryable(key, answer("kuri-2")))
    handled(kuri_2, "robot-adapter/kuri-2")
    replies = learner.get(
        key, target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE, timeout=5
    )
    assert [r.ok.payload.to_string() for r in replies if r.ok] == ["kuri-1"]
    for queryable in answering:
        queryable.undeclare()


@pytest.mark.slow
def test_the_learner_drives_a_robot_adapter_through_the_router(
    fleet: Path, router: str, join: Join, tmp_path: Path
) -> None:
    """A real robot adapter joins as a client with its certificate; the learner's robot client
    asks it, places it and moves it; the robot's own health check and the operator hear it."""
    log = tmp_path / "robot-adapter.log"
    environ = {
        "LING_ROBOT_ID": "kuri-1",
        "LING_ROBOT_BODY": "grid",
        "LING_PKI_DIR": str(fleet),
        "LING_ZENOH_MODE": "client",
        "LING_ZENOH_CONNECT": router,
    }
    process = start_service("robot_adapter", environ, log)
    try:
        heard = Alive(join("operator"), alive_key("robot-adapter", "kuri-1"))
        assert heard.wait(60), log.read_text()
        heard.close()
        with RobotClient(join("learner"), "kuri-1", timeout=20) as robot:
            assert robot.environment().name == "living_room"
            placed = robot.place((0, 0))
            result = robot.execute(Action.UP, placed.last_sequence + 1, "s-1")
            assert (result.state.cell.x, result.state.cell.y) == (0, 1)
        with RobotClient(join("operator"), "kuri-1", timeout=5) as watcher:
            assert watcher.state().cell.y == 1  # an operator may look
        for identity in ("robot-adapter/kuri-1", "operator"):  # its container's probe; ling's
            probe = {**environ, "LING_PROBE_IDENTITY": identity}
            done = subprocess.run(
                [sys.executable, "-m", "ling.healthcheck", "alive", "robot-adapter/kuri-1"],
                env={**os.environ, **probe},
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert done.returncode == 0, done.stderr
    finally:
        assert stop_service(process) == 0, log.read_text()


def test_ling_up_runs_this_router_and_a_plain_one_only_when_insecure(tmp_path: Path) -> None:
    plan = FleetPlan(var=tmp_path, zenoh=f"tls/127.0.0.1:{free_port()}", robots=("kuri-1",))
    plan.prepare()
    assert {s.environ["LING_ZENOH_MODE"] for s in plan.services()} == {"client"}
    with launcher_router(plan):
        bus = BusConfig(mode="client", connect=(plan.zenoh,))
        open_session(bus, pki.credentials(plan.pki_dir, "robot-adapter/kuri-1")).close()
        plain = BusConfig(mode="client", connect=(plan.zenoh.replace("tls/", "tcp/"),))
        with pytest.raises(zenoh.ZError):
            open_session(plain, None)
    insecure = FleetPlan(var=tmp_path, zenoh=f"tcp/127.0.0.1:{free_port()}", insecure=True)
    with launcher_router(insecure):
        open_session(BusConfig(mode="client", connect=(insecure.zenoh,)), None).close()


def test_a_robots_declared_publisher_reaches_a_subscriber_to_every_robot(join: Join) -> None:
    """The learner hears every robot's results through one subscriber to all of them, declared
    after the robots' publishers: the router tells each robot of it, or its declared publisher
    (which sends only to subscriptions it heard of) would send nothing."""
    robot = join("robot-adapter/kuri-1")
    publisher = robot.declare_publisher(robot_key("kuri-1", "result"))
    heard = Heard(join("learner"), "ling/v1/robot/*/result")
    for attempt in range(100):
        publisher.put(f"result {attempt}")
        try:
            assert heard.samples.get(timeout=0.1).startswith("result ")
            return
        except queue.Empty:
            continue
    pytest.fail("a subscriber to every robot's results never heard kuri-1's publisher")
