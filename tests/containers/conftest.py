"""The container tier: the fleet of deploy/compose.yaml in podman containers, as
``ling_tools.pod`` runs it (knowledge and translator with two replicas each), on a network
namespace of its own that has a loopback and nothing else (``make test-containers`` builds
the images first). Each test's thread joins that namespace (``inside``), so its calls reach
the services at 127.0.0.1 on Compose's ports, as the services reach each other.

Needs root and podman (``make test-containers``; ``.ci/run`` installs them). Whatever the
tests do, the fleet's containers, volumes and namespace are removed at the end, and the run
fails if any is left.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from ling.security import pki
from ling_client import ChannelSettings, KnowledgeClient, LearnerClient, TranslatorClient
from ling_tools.pod import (
    REPLICA_PORT_STEP,
    ROOT,
    PodFleet,
    environment,
    inside,
    machine_state,
    podman,
)

NAME = "ling-test"
SCALE = {"knowledge": 2, "translator": 2}
#: The services' gRPC ports in Compose (replica n: + 100 (n - 1), ling_tools.pod).
PORTS = {"translator": 50051, "knowledge": 50052, "learner": 50053}
#: The keys the containers read as uid 10001 (the images' user, ling/zenohd's too).
SERVICE_KEYS = (
    "translator",
    "knowledge",
    "learner",
    "router",
    "robot-adapter/kuri-1",
    "robot-adapter/kuri-2",
)


@dataclass
class Pod:
    """The running fleet and the operator's clients of it."""

    fleet: PodFleet
    channel: Callable[..., ChannelSettings]
    _clients: ExitStack = field(default_factory=ExitStack)

    def address(self, service: str, replica: int = 1) -> str:
        return f"127.0.0.1:{PORTS[service] + REPLICA_PORT_STEP * (replica - 1)}"

    def learner(self, trainer: str) -> LearnerClient:
        client = LearnerClient(self.address("learner"), self.channel(trainer))
        return self._clients.enter_context(client)

    def knowledge(self, trainer: str, replica: int = 1) -> KnowledgeClient:
        client = KnowledgeClient(self.address("knowledge", replica), self.channel(trainer))
        return self._clients.enter_context(client)

    def translator(self, replica: int = 1) -> TranslatorClient:
        client = TranslatorClient(self.address("translator", replica), self.channel("ann"))
        return self._clients.enter_context(client)

    def name(self, host: str) -> str:
        return self.fleet.container(host).name

    def logs(self, host: str) -> str:
        done = podman("logs", self.name(host), check=False)
        return done.stdout + done.stderr


def _project(directory: Path, fleet_pki: Path) -> Path:
    """What Compose reads beside its file, made as deploy/README.md says: the fleet's PKI in
    var/pki with a router certificate that names zenohd, the keys readable by the images'
    user, the router's config and Prometheus's."""
    shutil.copytree(fleet_pki, directory / "var" / "pki")
    pkidir = directory / "var" / "pki"
    pki.issue(pkidir, "router", hosts=("zenohd", *pki.LOOPBACK))
    for name in SERVICE_KEYS:
        os.chown(pkidir / f"{name}.key", 10001, 10001)
    (directory / "zenoh").mkdir()
    shutil.copy(ROOT / "deploy" / "zenoh" / "router.json5", directory / "zenoh")
    shutil.copytree(ROOT / "deploy" / "prometheus", directory / "prometheus")
    return directory


@pytest.hookimpl(trylast=True)  # after -m has deselected what it deselects
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tier runs on its own: its tests' threads join the fleet's namespace, and gRPC and
    Zenoh threads they start stay there for the rest of the process."""
    here = Path(__file__).parent
    tiers = {Path(item.path).is_relative_to(here) for item in items}
    if tiers == {True, False}:
        raise pytest.UsageError(
            "tests/containers runs alone: make test-containers (pytest -m containers "
            "tests/containers), and the other tiers with make test"
        )


@pytest.fixture(scope="session")
def pod(
    fleet_pki: Path,
    channel: Callable[..., ChannelSettings],
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[Pod]:
    """The fleet, up and healthy; afterwards removed, and nothing of it left."""
    project = _project(tmp_path_factory.mktemp("compose"), fleet_pki)
    fleet = PodFleet.from_compose(NAME, project_dir=project, scale=SCALE, env=environment())
    images = sorted({c.image for c in fleet.containers})
    missing = [i for i in images if podman("image", "exists", i, check=False).returncode != 0]
    if missing:
        pytest.fail(f"images missing: {', '.join(missing)}; make test-containers builds them")
    fleet.down()  # what a run that was killed may have left
    before = machine_state()
    running = Pod(fleet, channel)
    try:
        fleet.up(timeout=300)
        yield running
        running._clients.close()
        logs = {c.host: running.logs(c.host) for c in fleet.containers}
    finally:
        fleet.down()
    assert fleet.leftovers() == []
    assert machine_state() <= before, machine_state() - before
    broken = {host: text for host, text in logs.items() if "Traceback" in text}
    assert not broken, "\n".join(
        f"--- {host}, from its first traceback:\n{text[text.index('Traceback') :][:6000]}"
        for host, text in broken.items()
    )


@pytest.fixture(autouse=True)
def inside_the_fleet(pod: Pod) -> Iterator[None]:
    """Each test on the fleet's loopback: its calls reach the services at 127.0.0.1."""
    with inside(pod.fleet.name):
        yield
