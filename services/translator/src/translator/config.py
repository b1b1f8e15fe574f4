"""Configuration of the translator service, read from environment variables.

| variable | meaning | default |
|---|---|---|
| LING_TRANSLATOR_CHECKPOINT | model checkpoint, trained first if absent | var/translator/model.pt |
| LING_GRPC_ADDRESS | where gRPC listens | 127.0.0.1:50051 |
| LING_TRANSLATOR_TOP_K | candidates when a request asks for 0 | 5 |
| LING_LOG_LEVEL | logging level | INFO |
| LING_ZENOH_MODE / _LISTEN / _CONNECT | how to join the bus (``ling.bus``) | peer, none, none |
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ling.bus import BusConfig
from ling.limits import MAX_CANDIDATES


@dataclass(frozen=True)
class Config:
    checkpoint: Path
    grpc_address: str
    top_k: int
    log_level: str
    bus: BusConfig

    @classmethod
    def from_env(cls, environ: Mapping[str, str] = os.environ) -> Config:
        top_k = int(environ.get("LING_TRANSLATOR_TOP_K", "5"))
        if not 1 <= top_k <= MAX_CANDIDATES:
            raise ValueError(f"LING_TRANSLATOR_TOP_K must be 1 to {MAX_CANDIDATES}")
        return cls(
            checkpoint=Path(environ.get("LING_TRANSLATOR_CHECKPOINT", "var/translator/model.pt")),
            grpc_address=environ.get("LING_GRPC_ADDRESS", "127.0.0.1:50051"),
            top_k=top_k,
            log_level=environ.get("LING_LOG_LEVEL", "INFO").upper(),
            bus=BusConfig.from_env(environ),
        )
