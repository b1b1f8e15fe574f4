"""The learner service's settings (``LING_*``; ``python -m learner --help`` lists them)."""

from __future__ import annotations

import os
import socket
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from pydantic import Field

from ling.limits import MAX_CANDIDATES, MAX_MATCHES, MAX_STEP_SECONDS, MAX_TRAINER_SESSIONS
from ling.settings import Address, Identifier, RedisPrefix, RedisSettings
from ling_client import addresses


@dataclass(frozen=True)
class Teaching:
    """How sessions teach: the numbers of sec. 5.4.3 and the pacing of a robot (their defaults
    are the settings')."""

    fleet: str
    step_seconds: float
    episode_steps: int
    top_p: int
    top_k: int
    top_q: int
    robot_timeout: float
    trainer_sessions: int = MAX_TRAINER_SESSIONS  # running at once, per trainer


LEASE_SECONDS = 5.0


def new_owner() -> str:
    """A name for this learner process that no other process has had (a lease's holder)."""
    return f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


@dataclass(frozen=True)
class Leasing:
    """How this learner holds the robots it drives (``learner.store.Lease``): as ``owner``,
    for ``seconds`` at a time, renewed every third of them; other learners pass it a session's
    calls at ``address`` (none: it drives alone, and nobody can)."""

    owner: str = field(default_factory=new_owner)
    address: str = ""
    seconds: float = LEASE_SECONDS

    @property
    def tick(self) -> float:
        """How often leases are renewed and sessions nobody drives are looked for."""
        return self.seconds / 3


class LearnerSettings(RedisSettings):
    SERVICE: ClassVar[str] = "learner"

    translator_address: Address = Field(
        default=addresses.TRANSLATOR, description="gRPC address of the translator"
    )
    knowledge_address: Address = Field(
        default=addresses.KNOWLEDGE, description="gRPC address of the knowledge store"
    )
    learner_redis_prefix: RedisPrefix = Field(
        default="ling:learner", description="Redis key prefix: keys are {prefix}:..."
    )
    learner_db: Path = Field(
        default=Path("var/learner/sessions.db"),
        description="SQLite file of session checkpoints without LING_REDIS_URL",
    )
    fleet: Identifier = Field(
        default="home",
        description="fleet of the robots this learner teaches",
    )
    learner_step_seconds: float = Field(
        default=1.0,
        ge=0,
        le=MAX_STEP_SECONDS,
        description="pause after each action when a task sets no step_pause",
    )
    learner_episode_steps: int = Field(
        default=40, ge=1, le=10_000, description="actions per episode before the robot waits"
    )
    learner_top_p: int = Field(
        default=5,
        ge=0,
        le=MAX_CANDIDATES,
        description="formulas asked of the translator per command (p)",
    )
    learner_top_k: int = Field(
        default=3, ge=0, le=MAX_MATCHES, description="formulas asked of knowledge per command (k)"
    )
    learner_top_q: int = Field(
        default=3,
        ge=1,
        le=MAX_CANDIDATES,
        description="formulas per spoken instruction (q, Alg. 7)",
    )
    robot_timeout: float = Field(
        default=30.0, ge=0.1, le=3_600, description="seconds to wait for a robot's answer"
    )
    learner_trainer_sessions: int = Field(
        default=MAX_TRAINER_SESSIONS,
        ge=1,
        le=MAX_TRAINER_SESSIONS,
        description="sessions one trainer may have running on this learner at once",
    )
    grpc_address: Address = Field(default=addresses.LEARNER, description="where gRPC listens")
    learner_advertised_address: Address | None = Field(
        default=None,
        description="where other learners reach this one with the calls of the sessions it "
        "drives (default: LING_GRPC_ADDRESS, with this host's name for a wildcard host)",
    )
    learner_workers: int = Field(
        default=32,
        ge=1,
        le=1024,
        description="threads that run sessions' turns: a session holds one only while it "
        "applies a request or acts (waiting for its robot's result included)",
    )
    learner_lease_seconds: float = Field(
        default=LEASE_SECONDS,
        ge=1,
        le=300,
        description="how long a learner holds a robot without renewing it: after a learner "
        "dies, another drives its sessions within this and a third of it",
    )

    @property
    def leasing(self) -> Leasing:
        address = self.learner_advertised_address or self.grpc_address
        host, _, port = address.rpartition(":")
        if host in ("0.0.0.0", "[::]", "::", ""):
            address = f"{socket.gethostname()}:{port}"
        return Leasing(address=address, seconds=self.learner_lease_seconds)

    @property
    def teaching(self) -> Teaching:
        return Teaching(
            fleet=self.fleet,
            step_seconds=self.learner_step_seconds,
            episode_steps=self.learner_episode_steps,
            top_p=self.learner_top_p,
            top_k=self.learner_top_k,
            top_q=self.learner_top_q,
            robot_timeout=self.robot_timeout,
            trainer_sessions=self.learner_trainer_sessions,
        )
