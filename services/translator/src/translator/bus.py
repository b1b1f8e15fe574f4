"""The translator on Zenoh: the translate queryable, and learning what the fleet shares.

``ling/v1/translator/translate`` takes a TranslateRequest and answers a TranslateResponse (or
an error reply with the reason). Every KnowledgeChange on ``ling/v1/knowledge/changes`` that
leaves an entry shared with the fleet (a put shared at once, or a later Share) is learned, so a
pair taught on any robot is learned here.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import zenoh

from ling.bus import CHANGES_KEY, PROTOBUF, TRANSLATE_KEY, serve_channel
from ling.errors import InvalidArgument
from ling.gltl.formula import FormulaError, propositions
from ling.gltl.parser import parse
from ling.knowledge.v1 import knowledge_pb2
from ling.translator.v1 import translator_pb2
from translator.served import ServedModel
from translator.servicer import translate

log = logging.getLogger(__name__)


def shared_with_the_fleet(change: knowledge_pb2.KnowledgeChange) -> bool:
    """A put or a scope change after which the fleet may use the entry: one to learn."""
    return (
        change.kind in (knowledge_pb2.CHANGE_KIND_PUT, knowledge_pb2.CHANGE_KIND_SCOPE)
        and change.entry.scope == knowledge_pb2.SCOPE_FLEET
    )


def attach(session: zenoh.Session, served: ServedModel, default_k: int) -> Callable[[], None]:
    """Declare everything; returns the function that undeclares it."""
    queryable = session.declare_queryable(TRANSLATE_KEY)
    changes = session.declare_subscriber(CHANGES_KEY)

    def on_query(query: zenoh.Query) -> None:
        with query:
            try:
                request = translator_pb2.TranslateRequest.FromString(
                    query.payload.to_bytes() if query.payload is not None else b""
                )
                response = translate(served, request, default_k)
            except InvalidArgument as exc:
                query.reply_err(str(exc))
                return
            query.reply(TRANSLATE_KEY, response.SerializeToString(), encoding=PROTOBUF)

    def on_change(sample: zenoh.Sample) -> None:
        change = knowledge_pb2.KnowledgeChange.FromString(sample.payload.to_bytes())
        entry = change.entry
        if not shared_with_the_fleet(change):
            return
        try:
            formula = parse(entry.formula)
        except FormulaError as exc:
            log.warning("knowledge entry %s has a bad formula, not learned: %s", entry.id, exc)
            return
        served.learn([(entry.command, formula, sorted(propositions(formula)))])
        log.info("learning the fleet's %r -> %s", entry.command, entry.formula)

    serve_channel(queryable.handler, on_query, TRANSLATE_KEY, log)
    serve_channel(changes.handler, on_change, CHANGES_KEY, log)

    def detach() -> None:
        queryable.undeclare()
        changes.undeclare()

    return detach
