"""Entries and changes to and from their protobuf messages (proto/ling/v1/knowledge.proto)."""

from __future__ import annotations

from google.protobuf.timestamp_pb2 import Timestamp

from knowledge.entries import Change, ChangeKind, Draft, Entry, Scope, draft
from ling.errors import InvalidArgument
from ling.v1 import knowledge_pb2

_SCOPE_TO_PROTO = {
    Scope.PRIVATE: knowledge_pb2.SCOPE_PRIVATE,
    Scope.FLEET: knowledge_pb2.SCOPE_FLEET,
}
#: Unset is private: sharing takes the trainer's explicit consent.
_SCOPE_FROM_PROTO = {
    knowledge_pb2.SCOPE_UNSPECIFIED: Scope.PRIVATE,
    knowledge_pb2.SCOPE_PRIVATE: Scope.PRIVATE,
    knowledge_pb2.SCOPE_FLEET: Scope.FLEET,
}
_KIND_TO_PROTO = {
    ChangeKind.PUT: knowledge_pb2.CHANGE_KIND_PUT,
    ChangeKind.SCOPE: knowledge_pb2.CHANGE_KIND_SCOPE,
    ChangeKind.DELETE: knowledge_pb2.CHANGE_KIND_DELETE,
}


def _timestamp(micros: int) -> Timestamp:
    stamp = Timestamp()
    stamp.FromMicroseconds(micros)
    return stamp


def entry_to_proto(entry: Entry) -> knowledge_pb2.KnowledgeEntry:
    return knowledge_pb2.KnowledgeEntry(
        id=entry.id,
        command=entry.command,
        formula=entry.formula,
        environment=entry.environment,
        trainer=entry.trainer,
        robot=entry.robot,
        fleet=entry.fleet,
        scope=_SCOPE_TO_PROTO[entry.scope],
        taught_count=entry.taught_count,
        used_count=entry.used_count,
        created=_timestamp(entry.created),
        updated=_timestamp(entry.updated),
    )


def change_to_proto(change: Change) -> knowledge_pb2.KnowledgeChange:
    return knowledge_pb2.KnowledgeChange(
        kind=_KIND_TO_PROTO[change.kind],
        entry=entry_to_proto(change.entry),
        revision=change.revision,
    )


def draft_from_proto(message: knowledge_pb2.KnowledgeEntry) -> Draft:
    """A put's entry, validated; id, counts and timestamps are ignored."""
    scope = _SCOPE_FROM_PROTO.get(message.scope)
    if scope is None:
        raise InvalidArgument("scope", f"{message.scope} is not a Scope")
    return draft(
        command=message.command,
        formula=message.formula,
        environment=message.environment,
        trainer=message.trainer,
        robot=message.robot,
        fleet=message.fleet,
        scope=scope,
    )
