"""The container tier: the fleet of deploy/compose.yaml in podman containers, as
``ling_tools.pod`` runs it (knowledge and translator with two replicas each), on a network
namespace of its own that has a loopback and nothing else. ``make images`` builds what is
missing first. The tests' own calls join that namespace (``inside``), so they reach the
services at 127.0.0.1 on Compose's ports, as the services reach each other.

Needs root and podman (``make test-containers``; ``.ci/run`` installs them). Whatever the
tests do, the fleet's containers, volumes and namespace are removed at the end, and the run
fails if any is left.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from ling.security import pki
from ling_client import ChannelSettings, KnowledgeClient, LearnerClient, TranslatorClient
from ling_tools.pod import LOCAL_IMAGES, ROOT, PodFleet, inside, podman

NAME = "ling-test"
SCALE = {"knowledge": 2, "translator": 2}
#: The services' gRPC ports in Compose (replica n: + 100 (n - 1), ling_tools.pod).
PORTS = {"translator": 50051, "knowledge": 50052, "learner": 50053}
#: The keys each container reads as uid 10001 (the images' user), besides the router's.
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
        return f"127.0.0.1:{PORTS[service] + 100 * (replica - 1)}"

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
    user, and the router's config."""
    shutil.copytree(fleet_pki, directory / "var" / "pki")
    pkidir = directory / "var" / "pki"
    pki.issue(pkidir, "router", hosts=("zenohd", *pki.LOOPBACK))
    for name in SERVICE_KEYS:
        os.chown(pkidir / f"{name}.key", 10001, 10001)
    (directory / "zenoh").mkdir()
    shutil.copy(ROOT / "deploy" / "zenoh" / "router.json5", directory / "zenoh")
    return directory


@pytest.fixture(scope="session")
def pod(
    fleet_pki: Path,
    channel: Callable[..., ChannelSettings],
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[Pod]:
    subprocess.run(["make", "images"], cwd=ROOT, check=True)
    project = _project(tmp_path_factory.mktemp("compose"), fleet_pki)
    env = {**LOCAL_IMAGES, **os.environ}
    fleet = PodFleet.from_compose(NAME, project_dir=project, scale=SCALE, env=env)
    fleet.down()  # what a run that was killed may have left
    volumes = set(podman("volume", "ls", "--quiet").stdout.split())
    running = Pod(fleet, channel)
    try:
        fleet.up(timeout=300)
        with inside(NAME):
            yield running
            running._clients.close()
        logs = {c.host: running.logs(c.host) for c in fleet.containers}
    finally:
        fleet.down()
    assert fleet.leftovers() == []
    assert set(podman("volume", "ls", "--quiet").stdout.split()) <= volumes, "volumes left"
    broken = [host for host, text in logs.items() if "Traceback" in text]
    assert not broken, {host: logs[host][-3000:] for host in broken}
