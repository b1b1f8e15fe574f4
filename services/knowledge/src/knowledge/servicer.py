"""gRPC ``KnowledgeService`` (proto/ling/knowledge/v1/knowledge.proto) over one replica.

Domain errors map to status codes here and nowhere else (``_CODES``): a bad request (empty or
over 1,000-character command, a formula that does not parse, k outside 1-50, an empty trainer,
an id with '/', a negative page size, a page token the server did not make) is INVALID_ARGUMENT
with the reason; an unknown id is NOT_FOUND; sharing, revoking or deleting another trainer's
entry is PERMISSION_DENIED; sharing an entry that has no fleet is FAILED_PRECONDITION; a watcher
too slow to keep up is dropped with RESOURCE_EXHAUSTED.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import grpc

from knowledge.entries import (
    Entry,
    FailedPrecondition,
    InvalidRequest,
    KnowledgeError,
    Lagged,
    NotFound,
    PermissionDenied,
    check_id,
    check_name,
    query,
)
from knowledge.messages import (
    change_to_proto,
    draft_from_proto,
    entry_to_proto,
    page_cursor,
    page_token,
)
from knowledge.replica import Replica
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc

#: The requests that name one of the trainer's entries (id and trainer).
EntryRequest = (
    knowledge_pb2.ShareRequest | knowledge_pb2.RevokeRequest | knowledge_pb2.DeleteRequest
)

_CODES: dict[type[KnowledgeError], grpc.StatusCode] = {
    InvalidRequest: grpc.StatusCode.INVALID_ARGUMENT,
    NotFound: grpc.StatusCode.NOT_FOUND,
    PermissionDenied: grpc.StatusCode.PERMISSION_DENIED,
    FailedPrecondition: grpc.StatusCode.FAILED_PRECONDITION,
    Lagged: grpc.StatusCode.RESOURCE_EXHAUSTED,
}


@contextmanager
def _status(context: grpc.ServicerContext) -> Iterator[None]:
    """Turn a domain error into the call's status."""
    try:
        yield
    except KnowledgeError as exc:
        context.abort(_CODES[type(exc)], str(exc))


class KnowledgeServicer(knowledge_pb2_grpc.KnowledgeServiceServicer):
    def __init__(self, replica: Replica) -> None:
        self.replica = replica

    def Put(
        self, request: knowledge_pb2.PutRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.PutResponse:
        with _status(context):
            entry, created = self.replica.put(draft_from_proto(request.entry))
        return knowledge_pb2.PutResponse(entry=entry_to_proto(entry), created=created)

    def Lookup(
        self, request: knowledge_pb2.LookupRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.LookupResponse:
        with _status(context):
            matches = self.replica.lookup(
                query(
                    request.command, request.trainer, request.fleet, request.environment, request.k
                )
            )
        return knowledge_pb2.LookupResponse(
            matches=[
                knowledge_pb2.LookupMatch(entry=entry_to_proto(m.entry), score=m.score)
                for m in matches
            ]
        )

    def List(
        self, request: knowledge_pb2.ListRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.ListResponse:
        with _status(context):
            trainer = check_name("trainer", request.trainer, required=True)
            if request.page_size < 0:
                raise InvalidRequest(f"page_size must not be negative, not {request.page_size}")
            after = page_cursor(request.page_token)
            entries, last = self.replica.store.list_entries(
                trainer, request.fleet, request.page_size, after
            )
        return knowledge_pb2.ListResponse(
            entries=[entry_to_proto(e) for e in entries], next_page_token=page_token(last)
        )

    def Share(
        self, request: knowledge_pb2.ShareRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.ShareResponse:
        entry = self._on_entry(self.replica.share, request, context)
        return knowledge_pb2.ShareResponse(entry=entry)

    def Revoke(
        self, request: knowledge_pb2.RevokeRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.RevokeResponse:
        entry = self._on_entry(self.replica.revoke, request, context)
        return knowledge_pb2.RevokeResponse(entry=entry)

    def Delete(
        self, request: knowledge_pb2.DeleteRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.DeleteResponse:
        entry = self._on_entry(self.replica.delete, request, context)
        return knowledge_pb2.DeleteResponse(entry=entry)

    @staticmethod
    def _on_entry(
        action: Callable[[str, str], Entry],
        request: EntryRequest,
        context: grpc.ServicerContext,
    ) -> knowledge_pb2.KnowledgeEntry:
        """Share, Revoke and Delete: one of the trainer's entries, by id."""
        with _status(context):
            entry_id = check_id(request.id)
            entry = action(entry_id, check_name("trainer", request.trainer, required=True))
        return entry_to_proto(entry)

    def Watch(
        self, request: knowledge_pb2.WatchRequest, context: grpc.ServicerContext
    ) -> Iterator[knowledge_pb2.WatchResponse]:
        """Changes from now on; the initial metadata says the subscription is in place.

        Ends when the client cancels (the RPC's callback closes the subscription) or the server
        stops (``Replica.end_watches``).
        """
        subscription = self.replica.subscribe(request.fleet)
        if not context.add_callback(lambda: self.replica.unsubscribe(subscription)):
            self.replica.unsubscribe(subscription)  # the call has ended already
            return
        context.send_initial_metadata(())
        with _status(context):
            for change in subscription:
                yield knowledge_pb2.WatchResponse(change=change_to_proto(change))
