"""The end-to-end tier's fleet: every service its own process, on a bus and ports of its own,
secure as ``ling up`` runs it, with Redis behind knowledge and learner."""

from __future__ import annotations

import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from ling.settings import RedisTarget
from ling.storage import delete_tagged
from ling_client import KnowledgeClient, LearnerClient
from ling_tools.launcher import FleetPlan, Launcher, free_port, router

REDIS = RedisTarget("redis://127.0.0.1:6379/0")  # CI starts it


@dataclass
class Fleet:
    plan: FleetPlan
    launcher: Launcher
    logs: Path
    _clients: ExitStack = field(default_factory=ExitStack)
    _learners: dict[tuple[str, str], LearnerClient] = field(default_factory=dict)
    _knowledge: dict[str, KnowledgeClient] = field(default_factory=dict)

    def learner(self, trainer: str, address: str | None = None) -> LearnerClient:
        """The learner (or the one at ``address``), called as ``trainer`` (with their own
        token)."""
        address = address or self.plan.address("learner")
        if (trainer, address) not in self._learners:
            client = LearnerClient(address, self.plan.channel(trainer))
            self._learners[trainer, address] = self._clients.enter_context(client)
        return self._learners[trainer, address]

    def knowledge(self, trainer: str) -> KnowledgeClient:
        """Knowledge, called as ``trainer``."""
        if trainer not in self._knowledge:
            client = KnowledgeClient(self.plan.address("knowledge"), self.plan.channel(trainer))
            self._knowledge[trainer] = self._clients.enter_context(client)
        return self._knowledge[trainer]

    def close(self) -> None:
        self._clients.close()


MODULES = ("knowledge", "translator", "robot_adapter", "learner")


@contextmanager
def running_fleet(
    tiny_model: Path,
    var: Path,
    environ: Mapping[str, str] | None = None,
    robots: Sequence[str] = ("kuri-1", "kuri-2"),
    routers: int = 1,
    store: RedisTarget = REDIS,
) -> Iterator[Fleet]:
    """The fleet, every service with ``environ`` besides its own settings, on a mesh of
    ``routers``, knowledge and learner on the Redis (or cluster) ``store``; on leaving, every
    service must exit 0 and no log may hold a traceback."""
    prefix = f"test:{uuid.uuid4().hex[:8]}"
    prefixes = {"knowledge": f"{prefix}:knowledge", "learner": f"{prefix}:learner"}
    stored = {"LING_REDIS_URL": store.url, "LING_REDIS_CLUSTER": str(store.cluster).lower()}
    own: dict[str, dict[str, str]] = {
        "translator": {"LING_TRANSLATOR_CHECKPOINT": str(tiny_model)},
        "knowledge": {**stored, "LING_KNOWLEDGE_REDIS_PREFIX": prefixes["knowledge"]},
        "learner": {
            **stored,
            "LING_LEARNER_REDIS_PREFIX": prefixes["learner"],
            "LING_LEARNER_EPISODE_STEPS": "25",
            "LING_ROBOT_TIMEOUT": "10",
        },
    }
    plan = FleetPlan(
        var=var,
        zenoh=f"tls/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in ("translator", "knowledge", "learner")},
        body="grid",
        robots=tuple(robots),
        visitors=("kuri-3",),  # test_security's robot of another fleet
        mesh=tuple(f"tls/127.0.0.1:{free_port()}" for _ in range(routers - 1)),
        extra={module: {**(environ or {}), **own.get(module, {})} for module in MODULES},
    )
    plan.prepare()
    with router(plan) as bus:
        launcher = Launcher(var / "logs", bus, plan.credentials())
        fleet = Fleet(plan, launcher, var / "logs")
        try:
            for service in plan.services():
                launcher.start(service, timeout=120)
            yield fleet
        finally:
            fleet.close()
            codes = launcher.stop()
            for tag in prefixes.values():
                delete_tagged(store, tag)
    assert all(code == 0 for code in codes.values()), codes
    for log in (var / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name


@pytest.fixture(scope="module")
def fleet(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    with running_fleet(tiny_model, tmp_path_factory.mktemp("fleet")) as running:
        yield running
