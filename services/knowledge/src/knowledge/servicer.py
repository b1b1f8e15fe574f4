"""gRPC ``KnowledgeService`` (proto/ling/knowledge/v1/knowledge.proto) over one replica.

Requests are checked against ``ling.limits`` (here and in ``entries``); what is refused raises
a ``ling.errors`` class and the server's interceptor gives its code: a bad request (empty or
too long command, a formula that does not parse, k out of range, an empty trainer, an id with
'/', a negative page size, a page
token the server did not make) is INVALID_ARGUMENT naming the field; an unknown id NOT_FOUND;
sharing, revoking or deleting another trainer's entry, or confirming an entry of another fleet,
PERMISSION_DENIED; sharing an entry that has no fleet, confirming one's own or a private entry
FAILED_PRECONDITION; a watcher too slow to keep up is dropped with
RESOURCE_EXHAUSTED.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import grpc

from knowledge.entries import Entry, query, trusted
from knowledge.messages import (
    change_to_proto,
    draft_from_proto,
    entry_to_proto,
    match_to_proto,
    page_cursor,
    page_token,
)
from knowledge.replica import Replica
from ling.errors import InvalidArgument, within
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling.limits import check_id, check_name

#: The requests that name one of the trainer's entries (id and trainer).
EntryRequest = (
    knowledge_pb2.ShareRequest | knowledge_pb2.RevokeRequest | knowledge_pb2.DeleteRequest
)


class KnowledgeServicer(knowledge_pb2_grpc.KnowledgeServiceServicer):
    def __init__(self, replica: Replica, confirmations: int) -> None:
        self.replica = replica
        #: Other trainers' confirmations a shared entry needs to be trusted (``trusted``).
        self.confirmations = confirmations

    def Put(
        self, request: knowledge_pb2.PutRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.PutResponse:
        with within("entry"):
            teaching = draft_from_proto(request.entry)
        entry, created = self.replica.put(teaching)
        return knowledge_pb2.PutResponse(entry=entry_to_proto(entry), created=created)

    def Lookup(
        self, request: knowledge_pb2.LookupRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.LookupResponse:
        asked = query(
            request.command, request.trainer, request.fleet, request.environment, request.k
        )
        return knowledge_pb2.LookupResponse(
            matches=[
                match_to_proto(m, trusted(m.entry, asked.trainer, self.confirmations))
                for m in self.replica.lookup(asked)
            ]
        )

    def List(
        self, request: knowledge_pb2.ListRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.ListResponse:
        trainer = check_name("trainer", request.trainer, required=True)
        if request.page_size < 0:
            raise InvalidArgument("page_size", f"must not be negative, not {request.page_size}")
        fleet = check_name("fleet", request.fleet, required=False)
        entries, last = self.replica.store.list_entries(
            trainer, fleet, request.page_size, page_cursor(request.page_token)
        )
        return knowledge_pb2.ListResponse(
            entries=[entry_to_proto(e) for e in entries], next_page_token=page_token(last)
        )

    def Share(
        self, request: knowledge_pb2.ShareRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.ShareResponse:
        entry = self._on_entry(self.replica.share, request)
        return knowledge_pb2.ShareResponse(entry=entry)

    def Revoke(
        self, request: knowledge_pb2.RevokeRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.RevokeResponse:
        entry = self._on_entry(self.replica.revoke, request)
        return knowledge_pb2.RevokeResponse(entry=entry)

    def Delete(
        self, request: knowledge_pb2.DeleteRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.DeleteResponse:
        entry = self._on_entry(self.replica.delete, request)
        return knowledge_pb2.DeleteResponse(entry=entry)

    def Confirm(
        self, request: knowledge_pb2.ConfirmRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.ConfirmResponse:
        entry = self.replica.confirm(
            check_id(request.id),
            check_name("trainer", request.trainer, required=True),
            check_name("fleet", request.fleet, required=True),
        )
        return knowledge_pb2.ConfirmResponse(entry=entry_to_proto(entry))

    @staticmethod
    def _on_entry(
        action: Callable[[str, str], Entry],
        request: EntryRequest,
    ) -> knowledge_pb2.KnowledgeEntry:
        """Share, Revoke and Delete: one of the trainer's entries, by id."""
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
        subscription = self.replica.subscribe(check_name("fleet", request.fleet, required=False))
        if not context.add_callback(lambda: self.replica.unsubscribe(subscription)):
            self.replica.unsubscribe(subscription)  # the call has ended already
            return
        context.send_initial_metadata(())
        for change in subscription:  # Lagged ends the stream with RESOURCE_EXHAUSTED
            yield knowledge_pb2.WatchResponse(change=change_to_proto(change))
