"""Configuration of the learner service, read from environment variables.

| variable | meaning | default |
|---|---|---|
| LING_GRPC_ADDRESS | where gRPC `LearnerService` listens | 127.0.0.1:50053 |
| LING_TRANSLATOR_ADDRESS | gRPC address of the translator | 127.0.0.1:50051 |
| LING_KNOWLEDGE_ADDRESS | gRPC address of the knowledge store | 127.0.0.1:50052 |
| REDIS_URL | session checkpoints in Redis when set | (unset: SQLite) |
| LING_LEARNER_REDIS_PREFIX | prefix of the learner's Redis keys | ling:learner |
| LING_LEARNER_DB | SQLite file of session checkpoints when no REDIS_URL | var/learner/sessions.db |
| LING_FLEET | fleet of the robots this learner teaches | home |
| LING_LEARNER_STEP_SECONDS | pause after each action when a task asks for 0 | 1.0 |
| LING_LEARNER_EPISODE_STEPS | actions per episode before the robot waits | 40 |
| LING_LEARNER_TOP_P | formulas asked of the translator per command (p) | 5 |
| LING_LEARNER_TOP_K | formulas asked of knowledge per command (k) | 3 |
| LING_LEARNER_TOP_Q | formulas per spoken instruction (q, Alg. 7) | 3 |
| LING_ROBOT_TIMEOUT | seconds to wait for a robot's answer | 30 |
| LING_LOG_LEVEL | logging level | INFO |
| LING_ZENOH_MODE / _LISTEN / _CONNECT | how to join the bus (``ling.bus``) | peer, none, none |
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ling.bus import BusConfig, check_id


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


@dataclass(frozen=True)
class Config:
    grpc_address: str
    translator_address: str
    knowledge_address: str
    redis_url: str | None
    redis_prefix: str
    database: Path
    teaching: Teaching
    log_level: str
    bus: BusConfig

    @classmethod
    def from_env(cls, environ: Mapping[str, str] = os.environ) -> Config:
        def number(name: str, default: str, low: float, high: float) -> float:
            raw = environ.get(name, default)
            try:
                value = float(raw)
            except ValueError:
                raise ValueError(f"{name} must be a number, not {raw!r}") from None
            if not low <= value <= high:
                raise ValueError(f"{name} must lie in [{low:g}, {high:g}], not {raw}")
            return value

        fleet = environ.get("LING_FLEET", "home")
        check_id(fleet)
        teaching = Teaching(
            fleet=fleet,
            step_seconds=number("LING_LEARNER_STEP_SECONDS", "1.0", 0.0, 60.0),
            episode_steps=int(number("LING_LEARNER_EPISODE_STEPS", "40", 1, 10_000)),
            top_p=int(number("LING_LEARNER_TOP_P", "5", 0, 20)),
            top_k=int(number("LING_LEARNER_TOP_K", "3", 0, 50)),
            top_q=int(number("LING_LEARNER_TOP_Q", "3", 1, 20)),
            robot_timeout=number("LING_ROBOT_TIMEOUT", "30", 0.1, 3_600),
        )
        return cls(
            grpc_address=environ.get("LING_GRPC_ADDRESS", "127.0.0.1:50053"),
            translator_address=environ.get("LING_TRANSLATOR_ADDRESS", "127.0.0.1:50051"),
            knowledge_address=environ.get("LING_KNOWLEDGE_ADDRESS", "127.0.0.1:50052"),
            redis_url=environ.get("REDIS_URL") or None,
            redis_prefix=environ.get("LING_LEARNER_REDIS_PREFIX", "ling:learner"),
            database=Path(environ.get("LING_LEARNER_DB", "var/learner/sessions.db")),
            teaching=teaching,
            log_level=environ.get("LING_LOG_LEVEL", "INFO").upper(),
            bus=BusConfig.from_env(environ),
        )
