"""The translator service's settings (``LING_*``; ``python -m translator --help`` lists them)."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from pydantic import Field

from ling.limits import MAX_CANDIDATES
from ling.settings import Address, GrpcServiceSettings
from ling_client import addresses


class TranslatorSettings(GrpcServiceSettings):
    SERVICE: ClassVar[str] = "translator"

    translator_checkpoint: Path = Field(
        default=Path("var/translator/model.pt"),
        description="model checkpoint, trained first if absent",
    )
    translator_models: Path = Field(
        default=Path("var/translator/learned"),
        description="where each fine-tuned version is saved (the newest 3 of the checkpoint), "
        "and the newest loaded from at start",
    )
    translator_top_k: int = Field(
        default=5, ge=1, le=MAX_CANDIDATES, description="candidates when a request asks for 0"
    )
    knowledge_address: Address = Field(
        default=addresses.KNOWLEDGE,
        description="gRPC address of the knowledge store, asked for each shared pair to learn",
    )
    grpc_address: Address = Field(default=addresses.TRANSLATOR, description="where gRPC listens")
