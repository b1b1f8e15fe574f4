"""The learner service's settings (``LING_*``; ``python -m learner --help`` lists them)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from pydantic import Field

from ling.settings import Address, GrpcServiceSettings, Identifier, RedisUrl


@dataclass(frozen=True)
class Teaching:
    """How sessions teach: the numbers of sec. 5.4.3 and the pacing of a robot."""

    fleet: str = "home"
    step_seconds: float = 1.0
    episode_steps: int = 40
    top_p: int = 5
    top_k: int = 3
    top_q: int = 3
    robot_timeout: float = 30.0


class LearnerSettings(GrpcServiceSettings):
    SERVICE: ClassVar[str] = "learner"

    translator_address: Address = Field(
        default="127.0.0.1:50051", description="gRPC address of the translator"
    )
    knowledge_address: Address = Field(
        default="127.0.0.1:50052", description="gRPC address of the knowledge store"
    )
    redis_url: RedisUrl = Field(
        default=None,
        description="session checkpoints in Redis; SQLite when unset",
    )
    learner_redis_prefix: str = Field(
        default="ling:learner", description="prefix of the learner's Redis keys"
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
        default=1.0, ge=0, le=60, description="pause after each action when a task asks for 0"
    )
    learner_episode_steps: int = Field(
        default=40, ge=1, le=10_000, description="actions per episode before the robot waits"
    )
    learner_top_p: int = Field(
        default=5, ge=0, le=20, description="formulas asked of the translator per command (p)"
    )
    learner_top_k: int = Field(
        default=3, ge=0, le=50, description="formulas asked of knowledge per command (k)"
    )
    learner_top_q: int = Field(
        default=3, ge=1, le=20, description="formulas per spoken instruction (q, Alg. 7)"
    )
    robot_timeout: float = Field(
        default=30.0, ge=0.1, le=3_600, description="seconds to wait for a robot's answer"
    )
    grpc_address: Address = Field(default="127.0.0.1:50053", description="where gRPC listens")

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
        )
