"""gRPC ``TranslatorService`` (proto/ling/translator/v1/translator.proto) over the served model.

Domain errors map to status codes here and nowhere else: a request that cannot be translated
(empty, over 1,000 characters, k out of range, a formula that does not parse in Learn) is
INVALID_ARGUMENT with the reason.
"""

from __future__ import annotations

import grpc

from ling.gltl.formula import FormulaError, propositions
from ling.gltl.parser import parse
from ling.translator.v1 import translator_pb2, translator_pb2_grpc
from translator.engine import Candidate, TranslationError
from translator.feedback import Kind, classify
from translator.served import ServedModel

_KIND = {
    Kind.PRAISE: translator_pb2.UTTERANCE_KIND_PRAISE,
    Kind.BLAME: translator_pb2.UTTERANCE_KIND_BLAME,
    Kind.INSTRUCTION: translator_pb2.UTTERANCE_KIND_INSTRUCTION,
}


def candidate_to_proto(candidate: Candidate) -> translator_pb2.Candidate:
    return translator_pb2.Candidate(
        formula=candidate.text, prefix=candidate.prefix, log_probability=candidate.log_probability
    )


def translate(
    served: ServedModel, request: translator_pb2.TranslateRequest, default_k: int
) -> translator_pb2.TranslateResponse:
    """Shared by gRPC and the Zenoh queryable; raises TranslationError on a bad request."""
    model = served.current
    candidates = model.translate(
        request.text, list(request.propositions), request.top_k or default_k
    )
    return translator_pb2.TranslateResponse(
        candidates=[candidate_to_proto(c) for c in candidates],
        kind=_KIND[
            classify(
                request.text,
                request.propositions,
                list(request.praise_examples),
                list(request.blame_examples),
            )
        ],
        model_version=int(model.meta.get("version", 1)),
    )


class TranslatorServicer(translator_pb2_grpc.TranslatorServiceServicer):
    def __init__(self, served: ServedModel, default_k: int) -> None:
        self.served = served
        self.default_k = default_k

    def Translate(
        self, request: translator_pb2.TranslateRequest, context: grpc.ServicerContext
    ) -> translator_pb2.TranslateResponse:
        try:
            return translate(self.served, request, self.default_k)
        except TranslationError as exc:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(exc))
            raise  # abort raises; this line only satisfies the type checker

    def Learn(
        self, request: translator_pb2.LearnRequest, context: grpc.ServicerContext
    ) -> translator_pb2.LearnResponse:
        if not request.pairs:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "no pairs to learn")
        taught = []
        for i, pair in enumerate(request.pairs):
            if not pair.text.strip() or len(pair.text) > 1_000:
                context.abort(
                    grpc.StatusCode.INVALID_ARGUMENT,
                    f"pair {i}: text must be 1 to 1,000 characters",
                )
            try:
                formula = parse(pair.formula)
            except FormulaError as exc:
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"pair {i}: {exc}")
                raise
            taught.append((pair.text, formula, sorted(propositions(formula))))
        target, queued = self.served.learn(taught)
        return translator_pb2.LearnResponse(target_version=target, queued=queued)

    def ModelInfo(
        self, request: translator_pb2.ModelInfoRequest, context: grpc.ServicerContext
    ) -> translator_pb2.ModelInfoResponse:
        model = self.served.current
        return translator_pb2.ModelInfoResponse(
            version=int(model.meta.get("version", 1)),
            parameters=model.parameters,
            training_pairs=int(model.meta.get("pairs", 0)),
            vocabulary=len(model.source),
            learning=self.served.learning,
        )
