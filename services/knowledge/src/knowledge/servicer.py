"""gRPC ``KnowledgeService`` (proto/ling/knowledge/v1/knowledge.proto) over one replica.

Who calls is the verified principal (``ling.security.principal``): a trainer's calls act for
them and their fleet whatever the request's trainer and fleet say, and they see their own
entries and their fleet's shared ones, in List, Lookup and Watch alike; a service (the learner)
acts for the trainer its request names, and services alone may list every fleet's trusted
entries (ListTrusted). Requests are checked against ``ling.limits`` (here and
in ``entries``); what is refused raises
a ``ling.errors`` class and the server's interceptor gives its code: a bad request (empty or
too long command, a formula that does not parse, k out of range, an empty trainer, an id with
'/', a negative page size, a page
token the server did not make) is INVALID_ARGUMENT naming the field; an unknown id NOT_FOUND
(Get, Share, Revoke, Delete, Confirm); a call without a credential UNAUTHENTICATED (the
interceptor); a trainer acting for another (unless an admin of that fleet) PERMISSION_DENIED, an
entry they may not see NOT_FOUND, as if it did not exist; sharing, revoking or deleting another
trainer's entry, or confirming an entry of another fleet, PERMISSION_DENIED; sharing an entry
that has no fleet, confirming one's own or a private entry FAILED_PRECONDITION; a put of a new
entry beyond its trainer's quota (the store's, LING_KNOWLEDGE_TRAINER_ENTRIES) and a watcher too
slow to keep up (dropped) RESOURCE_EXHAUSTED.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import grpc

from knowledge.entries import ChangeKind, Entry, Scope, query, trusted
from knowledge.messages import (
    change_to_proto,
    draft_from_proto,
    entry_to_proto,
    match_to_proto,
    page_cursor,
    page_token,
)
from knowledge.replica import Replica
from knowledge.store import page
from ling.errors import InvalidArgument, NotFound, quote, within
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling.limits import check_id, check_name
from ling.security.principal import (
    authorize,
    authorize_service,
    current,
    in_person,
    on_behalf,
    sees,
)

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
        given = knowledge_pb2.KnowledgeEntry()
        given.CopyFrom(request.entry)
        given.trainer, given.fleet = on_behalf(given.trainer, given.fleet, "put an entry")
        with within("entry"):
            teaching = draft_from_proto(given)
        entry, created = self.replica.put(teaching)
        return knowledge_pb2.PutResponse(entry=entry_to_proto(entry), created=created)

    def Get(
        self, request: knowledge_pb2.GetRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.GetResponse:
        entry = self._visible(check_id(request.id))
        vouched = trusted(entry, "", "", self.confirmations)  # by others, whoever asks
        return knowledge_pb2.GetResponse(entry=entry_to_proto(entry), trusted=vouched)

    def _visible(self, entry_id: str) -> Entry:
        """The entry if the caller may see it; NotFound, as if there were none, if not."""
        entry = self.replica.get(entry_id)
        if not sees(current(), entry.trainer, entry.fleet, entry.scope is Scope.FLEET):
            raise NotFound(f"no entry {quote(entry_id)}")
        return entry

    def Lookup(
        self, request: knowledge_pb2.LookupRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.LookupResponse:
        trainer, fleet = on_behalf(request.trainer, request.fleet, "look up the knowledge")
        asked = query(request.command, trainer, fleet, request.environment, request.k)
        return knowledge_pb2.LookupResponse(
            matches=[
                match_to_proto(m, trusted(m.entry, asked.trainer, asked.fleet, self.confirmations))
                for m in self.replica.lookup(asked)
            ]
        )

    def List(
        self, request: knowledge_pb2.ListRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.ListResponse:
        trainer, fleet = on_behalf(request.trainer, request.fleet, "list the entries")
        trainer = check_name("trainer", trainer, required=True)
        if request.page_size < 0:
            raise InvalidArgument("page_size", f"must not be negative, not {request.page_size}")
        fleet = check_name("fleet", fleet, required=False)
        entries, last = self.replica.store.list_entries(
            trainer, fleet, request.page_size, page_cursor(request.page_token)
        )
        return knowledge_pb2.ListResponse(
            entries=[entry_to_proto(e) for e in entries], next_page_token=page_token(last)
        )

    def ListTrusted(
        self, request: knowledge_pb2.ListTrustedRequest, context: grpc.ServicerContext
    ) -> knowledge_pb2.ListTrustedResponse:
        authorize_service("list every fleet's trusted entries")
        if request.page_size < 0:
            raise InvalidArgument("page_size", f"must not be negative, not {request.page_size}")
        after = page_cursor(request.page_token)
        entries, last = page(
            lambda limit: self.replica.trusted(after, limit, self.confirmations),
            request.page_size,
        )
        return knowledge_pb2.ListTrustedResponse(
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
        trainer, fleet = in_person(request.trainer, request.fleet, "confirm an entry")
        entry_id = check_id(request.id)
        self._visible(entry_id)  # what one may not see, one cannot learn exists by confirming
        entry = self.replica.confirm(
            entry_id,
            check_name("trainer", trainer, required=True),
            check_name("fleet", fleet, required=True),
        )
        return knowledge_pb2.ConfirmResponse(entry=entry_to_proto(entry))

    def _on_entry(
        self,
        action: Callable[[str, str], Entry],
        request: EntryRequest,
    ) -> knowledge_pb2.KnowledgeEntry:
        """Share, Revoke and Delete: one of the trainer's entries, by id. A trainer acts on
        their own (an admin on their fleet's); a service for the trainer the request names."""
        entry_id = check_id(request.id)
        caller = current()
        on_behalf(request.trainer, "", "change the entries")  # naming another: denied
        if caller is None or caller.is_service:  # the store checks the trainer named is the owner
            trainer = check_name("trainer", request.trainer, required=True)
        else:
            found = self._visible(entry_id)
            authorize(found.trainer, found.fleet, f"change entry {entry_id}")
            trainer = found.trainer
        return entry_to_proto(action(entry_id, trainer))

    def Watch(
        self, request: knowledge_pb2.WatchRequest, context: grpc.ServicerContext
    ) -> Iterator[knowledge_pb2.WatchResponse]:
        """Changes from now on; the initial metadata says the subscription is in place.

        Ends when the client cancels (the RPC's callback closes the subscription) or the server
        stops (``Replica.end_watches``).
        """
        caller = current()
        fleet = check_name("fleet", request.fleet, required=False)
        if caller is not None and not caller.is_service:  # a trainer follows their own fleet
            _, fleet = on_behalf("", fleet, f"watch fleet {fleet}")
        subscription = self.replica.subscribe(fleet)
        if not context.add_callback(lambda: self.replica.unsubscribe(subscription)):
            self.replica.unsubscribe(subscription)  # the call has ended already
            return
        context.send_initial_metadata(())
        for change in subscription:  # Lagged ends the stream with RESOURCE_EXHAUSTED
            entry = change.entry  # a scope change concerns all who saw the entry shared
            shared = entry.scope is Scope.FLEET or change.kind is ChangeKind.SCOPE
            if sees(caller, entry.trainer, entry.fleet, shared):
                yield knowledge_pb2.WatchResponse(change=change_to_proto(change))
