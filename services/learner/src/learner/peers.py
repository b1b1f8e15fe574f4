"""The services a session talks to over gRPC: the translator and the knowledge store, through
the SDK's clients (``ling_client``: deadlines, retries on UNAVAILABLE, keepalive).

Their failures become two errors: ``PeerUnavailable`` (down, slow, or broken; UNAVAILABLE to
our client) and ``PeerRejected`` (the peer said our request is invalid: a bug of ours, since
both check the same ``ling.limits``, so INTERNAL).
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import grpc

from ling.env import Environment
from ling.errors import InvalidArgument, Unavailable, quote
from ling.gltl.formula import Formula, FormulaError, check_limits, normal_form, to_infix
from ling.gltl.parser import parse
from ling.knowledge.v1 import knowledge_pb2
from ling.translator.v1 import translator_pb2
from ling_client import ChannelSettings
from ling_client import KnowledgeClient as KnowledgeSDK
from ling_client import TranslatorClient as TranslatorSDK

log = logging.getLogger(__name__)


class PeerUnavailable(Unavailable):
    """A peer did not do what was asked; ``retryable`` when asking again later may succeed
    (it was down, slow, or lost a race), not when it refused (a quota, a permission)."""

    def __init__(self, message: str, retryable: bool = True) -> None:
        super().__init__(message)
        self.retryable = retryable


class PeerRejected(ValueError):
    pass


class Kind(enum.Enum):
    PRAISE = "praise"
    BLAME = "blame"
    INSTRUCTION = "instruction"


_KINDS = {
    translator_pb2.UTTERANCE_KIND_PRAISE: Kind.PRAISE,
    translator_pb2.UTTERANCE_KIND_BLAME: Kind.BLAME,
    translator_pb2.UTTERANCE_KIND_INSTRUCTION: Kind.INSTRUCTION,
}


@dataclass(frozen=True)
class Understood:
    """What the translator made of an utterance."""

    kind: Kind
    formulas: list[Formula]  # best first
    log_probabilities: list[float]  # of the formulas, under the translator's model
    unknown_places: tuple[str, ...] = ()  # places named that the environment lacks: no formulas

    def check_places(self, field: str, robot_id: str, env: Environment) -> None:
        """InvalidArgument naming ``field`` when the utterance names places ``env`` lacks: the
        trainer is told so, instead of a session that learns something else."""
        if self.unknown_places:
            unknown = ", ".join(quote(place) for place in self.unknown_places)
            raise InvalidArgument(
                field,
                f"{robot_id} does not know {unknown} here: the {env.name} has "
                f"{', '.join(sorted(env.propositions))}",
            )


@dataclass(frozen=True)
class Match:
    formula: Formula
    score: float  # similarity of the commands, [0, 1]
    trusted: bool  # may the robot carry it out without feedback (LookupMatch.trusted)


#: What a peer answers when asking again later may go through.
RETRYABLE = {
    grpc.StatusCode.UNAVAILABLE,
    grpc.StatusCode.DEADLINE_EXCEEDED,
    grpc.StatusCode.ABORTED,
}


@contextmanager
def _calling(peer: str) -> Iterator[None]:
    try:
        yield
    except grpc.RpcError as exc:
        code, details = exc.code(), exc.details()
        if code == grpc.StatusCode.INVALID_ARGUMENT:
            raise PeerRejected(f"{peer}: {details}") from None
        raise PeerUnavailable(
            f"{peer} failed ({code.name}): {details}", retryable=code in RETRYABLE
        ) from None


def readable_scored(scored: Iterable[tuple[str, float]]) -> list[tuple[Formula, float]]:
    """``readable`` for formulas that come with a score (a log-probability, a similarity): each
    readable one keeps its own."""
    return [(found[0], score) for text, score in scored if (found := readable([text]))]


def readable(texts: Iterable[str]) -> list[Formula]:
    """The formulas among ``texts`` that parse here, in normal form (one operand order, as the
    session compares them; within the limits once normalized too); a peer's one bad formula
    loses only itself."""
    formulas = []
    for text in texts:
        try:
            formulas.append(check_limits(normal_form(parse(text))))
        except FormulaError as exc:
            log.info("a peer's formula left out: %s", exc)
    return formulas


class TranslatorClient:
    """What a session asks the translator, in its own terms (``Understood``, formulas)."""

    def __init__(self, address: str, channel: ChannelSettings | None = None) -> None:
        self.sdk = TranslatorSDK(address, channel)

    def close(self) -> None:
        self.sdk.close()

    def translate(
        self,
        text: str,
        propositions: Sequence[str],
        k: int,
        praise: Sequence[str] = (),
        blame: Sequence[str] = (),
    ) -> Understood:
        request = translator_pb2.TranslateRequest(
            text=text,
            propositions=list(propositions),
            top_k=k,
            praise_examples=list(praise),
            blame_examples=list(blame),
        )
        with _calling("translator"):
            response = self.sdk.translate(request)
        kind = _KINDS.get(response.kind, Kind.INSTRUCTION)
        kept = readable_scored((c.formula, c.log_probability) for c in response.candidates)
        unknown = response.status == translator_pb2.TRANSLATION_STATUS_UNKNOWN_PLACE
        return Understood(
            kind,
            [f for f, _ in kept],
            [score for _, score in kept],
            tuple(response.unknown_places) if unknown else (),
        )


class KnowledgeClient:
    """What a session asks the knowledge store: matches to a command, and what it learned."""

    def __init__(self, address: str, channel: ChannelSettings | None = None) -> None:
        self.sdk = KnowledgeSDK(address, channel)

    def close(self) -> None:
        self.sdk.close()

    def lookup(
        self, command: str, trainer: str, fleet: str, environment: str, k: int
    ) -> list[Match]:
        request = knowledge_pb2.LookupRequest(
            command=command, trainer=trainer, fleet=fleet, environment=environment, k=k
        )
        with _calling("knowledge"):
            response = self.sdk.lookup(request)
        return [
            Match(found[0], m.score, m.trusted)
            for m in response.matches
            if (found := readable([m.entry.formula]))
        ]

    def put(
        self,
        command: str,
        formula: Formula,
        environment: str,
        trainer: str,
        robot: str,
        fleet: str,
        share: bool,
    ) -> str:
        """Store a learned pair (shared with the fleet only by consent); returns its id."""
        entry = knowledge_pb2.KnowledgeEntry(
            command=command,
            formula=to_infix(formula),
            environment=environment,
            trainer=trainer,
            robot=robot,
            fleet=fleet,
            scope=knowledge_pb2.SCOPE_FLEET if share else knowledge_pb2.SCOPE_PRIVATE,
        )
        with _calling("knowledge"):
            response = self.sdk.put(entry)
        return str(response.entry.id)
