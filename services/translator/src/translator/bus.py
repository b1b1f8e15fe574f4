"""The translator on Zenoh: the translate queryable, and learning what the fleet shares.

``ling/v1/translator/translate`` takes a TranslateRequest and answers a TranslateResponse (or
an error reply with the reason). A KnowledgeChange on ``ling/v1/knowledge/changes`` that says an
entry is shared with the fleet (a put shared at once, a later Share, a confirmation) is only a
hint, so the entry is fetched from the knowledge API (``Get``) and learned only if the store
holds it, shared with the fleet, with the command and formula the change said, and confirmed by
other trainers as often as the store requires: the model is every fleet's, so one trainer alone
does not teach it. A pair taught on any robot is so learned here, once vouched for, and a forged
change is not (one warning each).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import grpc
import zenoh
from google.protobuf.message import DecodeError

from ling.bus import CHANGES_KEY, TRANSLATE_KEY, reply, serve_channel
from ling.errors import InvalidArgument, ResourceExhausted
from ling.knowledge.v1 import knowledge_pb2
from ling.translator.v1 import translator_pb2
from ling_client import KnowledgeClient
from translator.replay import taught_by
from translator.served import ServedModel
from translator.servicer import translate

log = logging.getLogger(__name__)


def shared_with_the_fleet(change: knowledge_pb2.KnowledgeChange) -> bool:
    """A put, a scope change or a confirmation that says the fleet may use the entry: one to
    check (Get) and then learn."""
    kinds = (
        knowledge_pb2.CHANGE_KIND_PUT,
        knowledge_pb2.CHANGE_KIND_SCOPE,
        knowledge_pb2.CHANGE_KIND_CONFIRM,
    )
    return change.kind in kinds and change.entry.scope == knowledge_pb2.SCOPE_FLEET


def backed(
    change: knowledge_pb2.KnowledgeChange, knowledge: KnowledgeClient
) -> knowledge_pb2.KnowledgeEntry | None:
    """The entry a change names as the store holds it, if it is shared with the fleet, vouched
    for by other trainers (``GetResponse.trusted``) and what the change said; None, with the
    reason logged, if not."""
    said = change.entry
    try:
        found = knowledge.get(said.id)
    except grpc.RpcError as exc:
        code = exc.code()
        why = "no such entry" if code == grpc.StatusCode.NOT_FOUND else exc.details()
        log.warning("knowledge change for entry %r not learned: %s (%s)", said.id, why, code.name)
        return None
    stored = found.entry
    if stored.scope != knowledge_pb2.SCOPE_FLEET:
        log.warning("knowledge change for entry %r not learned: it is not shared", said.id)
        return None
    if not found.trusted:
        log.info("entry %r not learned yet: no other trainer confirmed it", said.id)
        return None
    if (stored.command, stored.formula) != (said.command, said.formula):
        log.warning(
            "knowledge change for entry %r not learned: the store holds %r -> %s, not %r -> %s",
            said.id,
            stored.command,
            stored.formula,
            said.command,
            said.formula,
        )
        return None
    return stored


def attach(
    session: zenoh.Session, served: ServedModel, default_k: int, knowledge: KnowledgeClient
) -> Callable[[], None]:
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
            except DecodeError as exc:  # junk gets an answer too, never silence
                query.reply_err(f"the payload is not a TranslateRequest: {exc}")
                return
            except InvalidArgument as exc:
                query.reply_err(str(exc))
                return
            reply(query, TRANSLATE_KEY, response.SerializeToString())

    def on_change(sample: zenoh.Sample) -> None:
        try:
            change = knowledge_pb2.KnowledgeChange.FromString(sample.payload.to_bytes())
        except DecodeError as exc:
            log.warning("a payload on %s is no KnowledgeChange, not learned: %s", CHANGES_KEY, exc)
            return
        if not shared_with_the_fleet(change):
            return
        entry = backed(change, knowledge)
        if entry is None:
            return
        pair = taught_by(entry)
        if pair is None:
            return
        try:
            served.learn([pair])
        except InvalidArgument as exc:  # the store holds it, but it teaches nothing
            log.warning("knowledge entry %s not learned: %s", entry.id, exc.description)
            return
        except ResourceExhausted as exc:  # the fleet teaches faster than it learns
            log.warning("knowledge entry %s not learned: %s", entry.id, exc)
            return
        log.info("learning the fleet's %r -> %s", entry.command, entry.formula)

    serve_channel(queryable.handler, on_query, TRANSLATE_KEY, log)
    serve_channel(changes.handler, on_change, CHANGES_KEY, log)

    def detach() -> None:
        queryable.undeclare()
        changes.undeclare()

    return detach
