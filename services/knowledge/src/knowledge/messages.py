"""Entries, changes and page tokens to and from their protobuf form.

The contract is proto/ling/knowledge/v1/knowledge.proto.
"""

from __future__ import annotations

import base64
import binascii
import json
import re

from google.protobuf.timestamp_pb2 import Timestamp

from knowledge.entries import Change, ChangeKind, Draft, Entry, Scope, draft
from knowledge.index import Match
from ling.errors import InvalidArgument
from ling.knowledge.v1 import knowledge_pb2
from ling.limits import check_id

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
    ChangeKind.CONFIRM: knowledge_pb2.CHANGE_KIND_CONFIRM,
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
        confirmations=[
            knowledge_pb2.Confirmation(trainer=c.trainer, time=_timestamp(c.time))
            for c in entry.confirmations
        ],
    )


def match_to_proto(match: Match, trusted: bool) -> knowledge_pb2.LookupMatch:
    return knowledge_pb2.LookupMatch(
        entry=entry_to_proto(match.entry), score=match.score, trusted=trusted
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


#: Bumped when the payload of a page token changes; tokens of another version are refused.
PAGE_TOKEN_VERSION = 1
_TOKEN = re.compile(r"[A-Za-z0-9_-]+")


def page_token(after: str) -> str:
    """The opaque next_page_token of a page whose last entry is ``after`` ('' after the last).

    Opaque so that the cursor (today the last id) can change without breaking clients: urlsafe
    base64, unpadded, of a small versioned JSON payload.
    """
    if not after:
        return ""
    payload = json.dumps({"v": PAGE_TOKEN_VERSION, "after": after}, separators=(",", ":"))
    return base64.urlsafe_b64encode(payload.encode()).decode().rstrip("=")


def page_cursor(token: str) -> str:
    """The entry id a page token continues after ('' for the first page).

    InvalidArgument naming page_token for anything ``page_token`` did not make.
    """
    if not token:
        return ""
    refused = InvalidArgument(
        "page_token", "is not one this server made: pass next_page_token as is"
    )
    if not _TOKEN.fullmatch(token):
        raise refused
    try:
        payload = json.loads(base64.urlsafe_b64decode(token + "=" * (-len(token) % 4)))
    except (binascii.Error, ValueError):  # not base64, not UTF-8 or not JSON
        raise refused from None
    if not isinstance(payload, dict) or payload.get("v") != PAGE_TOKEN_VERSION:
        raise refused
    after = payload.get("after")
    if not isinstance(after, str):
        raise refused
    try:
        return check_id(after)
    except InvalidArgument:
        raise refused from None
