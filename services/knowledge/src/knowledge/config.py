"""The knowledge service's settings (``LING_*``; ``python -m knowledge --help`` lists them)."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from pydantic import Field

from ling.limits import MAX_CONFIRMATIONS, MAX_TRAINER_ENTRIES
from ling.settings import Address, RedisPrefix, RedisSettings
from ling_client import addresses


class KnowledgeSettings(RedisSettings):
    SERVICE: ClassVar[str] = "knowledge"
    knowledge_redis_prefix: RedisPrefix = Field(
        default="ling:knowledge", description="Redis key prefix: keys are {prefix}:..."
    )
    knowledge_db: Path = Field(
        default=Path("var/knowledge/knowledge.db"),
        description="the SQLite file without LING_REDIS_URL (its folder is made on opening)",
    )
    knowledge_confirmations: int = Field(
        default=1,
        ge=0,
        le=MAX_CONFIRMATIONS,
        description="other trainers' confirmations a shared entry needs before another "
        "trainer's robot carries it out without feedback (0: sharing is enough)",
    )
    knowledge_trainer_entries: int = Field(
        default=MAX_TRAINER_ENTRIES,
        ge=1,
        le=MAX_TRAINER_ENTRIES,
        description="entries one trainer of a fleet may hold: a put of another one is "
        "RESOURCE_EXHAUSTED (counting one again takes none)",
    )
    grpc_address: Address = Field(default=addresses.KNOWLEDGE, description="where gRPC listens")
