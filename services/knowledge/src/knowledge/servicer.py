"""gRPC ``Knowledge`` (proto/ling/v1/knowledge.proto) over one replica.

Requests are checked against ``ling.limits`` (here and in ``entries``); what is refused raises
a ``ling.errors`` class and the server's interceptor gives its code: a bad request (empty or
too long command, a formula that does not parse, k out of range, an empty trainer, an id with
'/', a negative page size) is INVALID_ARGUMENT naming the field; an unknown id NOT_FOUND;
sharing, revoking or deleting another trainer's entry PERMISSION_DENIED; sharing an entry that
has no fleet FAILED_PRECONDITION; a watcher too slow to keep up is dropped with
RESOURCE_EXHAUSTED.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import grpc

from knowledge.entries import Entry, query
from knowledge.messages import change_to_proto, draft_from_proto, entry_to_proto
from knowledge.replica import Replica
from ling.errors import InvalidArgument, within
from ling.limits import check_id, check_name
from ling.v1 import knowledge_pb2, knowledge_pb2_grpc


class KnowledgeServicer(knowledge_pb2_grpc.KnowledgeServicer):
    def __init__(self, replica: Replica) -> None:
        self.replica = replica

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
        matches = self.replica.lookup(
            query(request.command, request.trainer, request.fleet, request.environment, request.k)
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
        trainer = check_name("trainer", request.trainer, required=True)
        if request.page_size < 0:
            raise InvalidArgument("page_size", f"must not be negative, not {request.page_size}")
        if request.page_token:
            check_id(request.page_token, "page_token")
        fleet = check_name("fleet", request.fleet, required=False)
        entries, token = self.replica.store.list_entries(
            trainer, fleet, request.page_size, request.page_token
        )
        return knowledge_pb2.ListResponse(
            entries=[entry_to_proto(e) for e in entries], next_page_token=token
        )

    def Share(
        self, request: knowledge_pb2.EntryRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.EntryResponse:
        return self._on_entry(self.replica.share, request)

    def Revoke(
        self, request: knowledge_pb2.EntryRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.EntryResponse:
        return self._on_entry(self.replica.revoke, request)

    def Delete(
        self, request: knowledge_pb2.EntryRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.EntryResponse:
        return self._on_entry(self.replica.delete, request)

    @staticmethod
    def _on_entry(
        action: Callable[[str, str], Entry],
        request: knowledge_pb2.EntryRequest,
    ) -> knowledge_pb2.EntryResponse:
        """Share, Revoke and Delete: one of the trainer's entries, by id."""
        entry_id = check_id(request.id)
        entry = action(entry_id, check_name("trainer", request.trainer, required=True))
        return knowledge_pb2.EntryResponse(entry=entry_to_proto(entry))

    def Watch(
        self, request: knowledge_pb2.WatchRequest, context: grpc.ServicerContext
    ) -> Iterator[knowledge_pb2.KnowledgeChange]:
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
            yield change_to_proto(change)
