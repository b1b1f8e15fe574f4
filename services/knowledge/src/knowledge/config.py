"""Configuration of the knowledge service, read from environment variables.

| variable | meaning | default |
|---|---|---|
| REDIS_URL | Redis backend when set (redis://, rediss:// or unix://) | unset: SQLite |
| LING_KNOWLEDGE_REDIS_PREFIX | Redis key prefix: keys are ``{prefix}:...`` | ling:knowledge |
| LING_KNOWLEDGE_DB | SQLite file, without REDIS_URL (parent made) | var/knowledge/knowledge.db |
| LING_GRPC_ADDRESS | where gRPC listens | 127.0.0.1:50052 |
| LING_LOG_LEVEL | logging level | INFO |
| LING_ZENOH_MODE / _LISTEN / _CONNECT | how to join the bus (``ling.bus``) | peer, none, none |
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ling.bus import BusConfig

_REDIS_SCHEMES = ("redis://", "rediss://", "unix://")
#: Braces would break the hash tag that keeps all keys in one Cluster slot.
_PREFIX = re.compile(r"[A-Za-z0-9_.:-]+")


@dataclass(frozen=True)
class Config:
    redis_url: str | None
    redis_prefix: str
    database: Path
    grpc_address: str
    log_level: str
    bus: BusConfig

    @classmethod
    def from_env(cls, environ: Mapping[str, str] = os.environ) -> Config:
        redis_url = environ.get("REDIS_URL") or None
        if redis_url is not None and not redis_url.startswith(_REDIS_SCHEMES):
            raise ValueError(f"REDIS_URL must start with {', '.join(_REDIS_SCHEMES)}")
        prefix = environ.get("LING_KNOWLEDGE_REDIS_PREFIX", "ling:knowledge")
        if not _PREFIX.fullmatch(prefix):
            raise ValueError("LING_KNOWLEDGE_REDIS_PREFIX must be letters, digits and _ . : -")
        database = Path(environ.get("LING_KNOWLEDGE_DB", "var/knowledge/knowledge.db"))
        if redis_url is None:
            database.parent.mkdir(parents=True, exist_ok=True)
        return cls(
            redis_url=redis_url,
            redis_prefix=prefix,
            database=database,
            grpc_address=environ.get("LING_GRPC_ADDRESS", "127.0.0.1:50052"),
            log_level=environ.get("LING_LOG_LEVEL", "INFO").upper(),
            bus=BusConfig.from_env(environ),
        )
