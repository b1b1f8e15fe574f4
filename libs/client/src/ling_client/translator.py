"""The translator's gRPC API: commands and feedback to GLTL formulas, learning, model facts."""

from __future__ import annotations

from collections.abc import Iterable

from ling.translator.v1 import translator_pb2, translator_pb2_grpc
from ling_client.channel import ChannelSettings, Client


class TranslatorClient(Client):
    SERVICE = translator_pb2.DESCRIPTOR.services_by_name["TranslatorService"].full_name
    RETRYABLE = (
        "Translate",
        "ModelInfo",
    )

    def __init__(self, address: str, settings: ChannelSettings | None = None) -> None:
        super().__init__(address, settings)
        self.stub = translator_pb2_grpc.TranslatorServiceStub(self.channel)

    def translate(
        self, request: translator_pb2.TranslateRequest, timeout: float | None = None
    ) -> translator_pb2.TranslateResponse:
        return self.stub.Translate(request, timeout=self.deadline(timeout))

    def learn(
        self, pairs: Iterable[tuple[str, str]], timeout: float | None = None
    ) -> translator_pb2.LearnResponse:
        """Queue (text, formula) pairs for the model to learn; the version that will have them."""
        request = translator_pb2.LearnRequest(
            pairs=[translator_pb2.TrainingPair(text=t, formula=f) for t, f in pairs]
        )
        return self.stub.Learn(request, timeout=self.deadline(timeout))

    def model_info(self, timeout: float | None = None) -> translator_pb2.ModelInfoResponse:
        return self.stub.ModelInfo(
            translator_pb2.ModelInfoRequest(), timeout=self.deadline(timeout)
        )
