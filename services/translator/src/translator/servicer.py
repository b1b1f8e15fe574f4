"""gRPC ``TranslatorService`` (proto/ling/translator/v1/translator.proto) over the served model.

Requests are checked against ``ling.limits`` (here and in the engine); a request that cannot
be translated or learned (empty or too long text, k out of range, too many propositions or
examples, a formula that does not parse in Learn) raises ``InvalidArgument`` naming the field,
which the server's interceptor turns into INVALID_ARGUMENT. Any authenticated caller may
translate; only the learner may teach the model with Learn (PERMISSION_DENIED otherwise), for
what it learns every fleet's robots hear.
"""

from __future__ import annotations

import grpc

from ling.errors import InvalidArgument, within
from ling.gltl.formula import propositions
from ling.gltl.parser import PROPOSITION, parse_field
from ling.limits import (
    MAX_CANDIDATES,
    MAX_EXAMPLES,
    MAX_NAME,
    MAX_PAIRS,
    MAX_PROPOSITIONS,
    check_count,
    check_name,
    check_range,
    check_text,
    check_texts,
)
from ling.security.principal import authorize_delegate
from ling.translator.v1 import translator_pb2, translator_pb2_grpc
from translator import metrics
from translator.engine import CALIBRATED_K, Candidate, beam_width
from translator.feedback import Kind, classify
from translator.served import ServedModel

_KIND = {
    Kind.PRAISE: translator_pb2.UTTERANCE_KIND_PRAISE,
    Kind.BLAME: translator_pb2.UTTERANCE_KIND_BLAME,
    Kind.INSTRUCTION: translator_pb2.UTTERANCE_KIND_INSTRUCTION,
}


def candidate_to_proto(candidate: Candidate) -> translator_pb2.Candidate:
    return translator_pb2.Candidate(
        formula=candidate.text,
        prefix=candidate.prefix,
        log_probability=candidate.log_probability,
        confidence=candidate.confidence,
    )


def check_propositions(names: list[str]) -> None:
    """Proposition names as formulas write them, few enough for lifting to stay cheap."""
    check_count("propositions", names, MAX_PROPOSITIONS)
    for i, name in enumerate(names):
        if len(name) > MAX_NAME or not PROPOSITION.fullmatch(name):
            raise InvalidArgument(
                f"propositions[{i}]",
                f"must be lowercase letters, digits and _ (at most {MAX_NAME} characters)",
            )


def translate(
    served: ServedModel, request: translator_pb2.TranslateRequest, default_k: int
) -> translator_pb2.TranslateResponse:
    """Shared by gRPC and the Zenoh queryable; raises InvalidArgument on a bad request.
    Timed and counted by result (``translator.metrics``)."""
    with metrics.TRANSLATE_SECONDS.time():
        try:
            response = _translate(served, request, default_k)
        except Exception:
            metrics.TRANSLATIONS.labels("error").inc()
            raise
    unknown = response.status == translator_pb2.TRANSLATION_STATUS_UNKNOWN_PLACE
    metrics.TRANSLATIONS.labels("unknown_place" if unknown else "ok").inc()
    return response


def _translate(
    served: ServedModel, request: translator_pb2.TranslateRequest, default_k: int
) -> translator_pb2.TranslateResponse:
    """An instruction that names a place the propositions lack, or an utterance feedback's
    cues call praise or blame that says to go to, touch or keep off one, gets that answer
    instead of candidates (``translator.unknown``); anything else its candidates."""
    check_propositions(list(request.propositions))
    check_name("environment", request.environment, required=False)
    check_texts("praise_examples", request.praise_examples, MAX_EXAMPLES)
    check_texts("blame_examples", request.blame_examples, MAX_EXAMPLES)
    model = served.current
    k = request.top_k or default_k
    places = list(request.propositions)
    check_text("text", request.text)
    check_range("top_k", k, 1, MAX_CANDIDATES)
    kind = classify(
        request.text, places, list(request.praise_examples), list(request.blame_examples)
    )
    response = translator_pb2.TranslateResponse(
        kind=_KIND[kind], model_version=int(model.meta.get("version", 1))
    )
    instruction = kind == Kind.INSTRUCTION
    # Feedback's cue words do not hide a place to act on: "never touch the lamp" is no blame.
    unknown = model.unknown_places(request.text, places, not instruction) if places else []
    if unknown:
        response.kind = translator_pb2.UTTERANCE_KIND_INSTRUCTION
        response.status = translator_pb2.TRANSLATION_STATUS_UNKNOWN_PLACE
        response.unknown_places.extend(unknown)
        return response
    candidates = model.translate(request.text, places, k)
    metrics.BEAM_SIZE.set(beam_width(max(k, CALIBRATED_K)))
    response.status = translator_pb2.TRANSLATION_STATUS_OK
    response.candidates.extend(candidate_to_proto(c) for c in candidates)
    return response


class TranslatorServicer(translator_pb2_grpc.TranslatorServiceServicer):
    def __init__(self, served: ServedModel, default_k: int) -> None:
        self.served = served
        self.default_k = default_k

    def Translate(
        self, request: translator_pb2.TranslateRequest, context: grpc.ServicerContext
    ) -> translator_pb2.TranslateResponse:
        return translate(self.served, request, self.default_k)

    def Learn(
        self, request: translator_pb2.LearnRequest, context: grpc.ServicerContext
    ) -> translator_pb2.LearnResponse:
        authorize_delegate("teach the translator")
        if not request.pairs:
            raise InvalidArgument("pairs", "must hold at least one pair to learn")
        check_count("pairs", request.pairs, MAX_PAIRS)
        taught = []
        for i, pair in enumerate(request.pairs):
            with within(f"pairs[{i}]"):
                check_text("text", pair.text)
                formula = parse_field(pair.formula)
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
            base=str(model.meta.get("base", "")),
            learned_pairs=len(model.learned),
        )
