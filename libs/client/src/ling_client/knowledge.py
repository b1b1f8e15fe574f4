"""The knowledge store's gRPC API: the Learned Knowledge a trainer and a fleet can see.

A trainer's calls act for the trainer of the channel's token: leave ``trainer`` and ``fleet``
empty. A service (or an admin) names the trainer it acts for.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import grpc

from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling_client.channel import ChannelSettings, Client


class KnowledgeClient(Client):
    SERVICE = knowledge_pb2.DESCRIPTOR.services_by_name["KnowledgeService"].full_name
    RETRYABLE = (
        "Get",
        "Lookup",
        "List",
        "ListTrusted",
        "Share",
        "Revoke",
        "Confirm",
        "Watch",
    )

    def __init__(self, address: str, settings: ChannelSettings | None = None) -> None:
        super().__init__(address, settings)
        self.stub = knowledge_pb2_grpc.KnowledgeServiceStub(self.channel)

    def put(
        self, entry: knowledge_pb2.KnowledgeEntry, timeout: float | None = None
    ) -> knowledge_pb2.PutResponse:
        """Store a teaching; taught again, the existing entry counts it."""
        request = knowledge_pb2.PutRequest(entry=entry)
        return self.stub.Put(request, timeout=self.deadline(timeout))

    def get(self, entry_id: str, timeout: float | None = None) -> knowledge_pb2.GetResponse:
        """One entry as stored, and whether others vouched for it; NOT_FOUND when there is none
        (or the caller may not see it)."""
        request = knowledge_pb2.GetRequest(id=entry_id)
        return self.stub.Get(request, timeout=self.deadline(timeout))

    def lookup(
        self, request: knowledge_pb2.LookupRequest, timeout: float | None = None
    ) -> knowledge_pb2.LookupResponse:
        return self.stub.Lookup(request, timeout=self.deadline(timeout))

    def list(
        self, request: knowledge_pb2.ListRequest, timeout: float | None = None
    ) -> knowledge_pb2.ListResponse:
        """One page; ``entries`` reads them all."""
        return self.stub.List(request, timeout=self.deadline(timeout))

    def entries(
        self, trainer: str = "", fleet: str = "", timeout: float | None = None
    ) -> Iterator[knowledge_pb2.KnowledgeEntry]:
        """Every entry ``trainer`` may see in ``fleet`` (empty: the caller's token's), page
        after page (each its own call)."""
        return _pages(
            lambda token: self.list(
                knowledge_pb2.ListRequest(trainer=trainer, fleet=fleet, page_token=token), timeout
            )
        )

    def trusted_entries(
        self, page_size: int = 0, timeout: float | None = None
    ) -> Iterator[knowledge_pb2.KnowledgeEntry]:
        """Every fleet's entries shared and vouched for (services only), by id, page after
        page (each its own call)."""
        return _pages(
            lambda token: self.stub.ListTrusted(
                knowledge_pb2.ListTrustedRequest(page_size=page_size, page_token=token),
                timeout=self.deadline(timeout),
            )
        )

    def share(
        self, entry_id: str, trainer: str = "", timeout: float | None = None
    ) -> knowledge_pb2.KnowledgeEntry:
        """Share the trainer's entry with the fleet; the entry as it is now."""
        request = knowledge_pb2.ShareRequest(id=entry_id, trainer=trainer)
        return self.stub.Share(request, timeout=self.deadline(timeout)).entry

    def revoke(
        self, entry_id: str, trainer: str = "", timeout: float | None = None
    ) -> knowledge_pb2.KnowledgeEntry:
        """Make the trainer's entry private again; the entry as it is now."""
        request = knowledge_pb2.RevokeRequest(id=entry_id, trainer=trainer)
        return self.stub.Revoke(request, timeout=self.deadline(timeout)).entry

    def confirm(
        self, entry_id: str, trainer: str = "", fleet: str = "", timeout: float | None = None
    ) -> knowledge_pb2.KnowledgeEntry:
        """Vouch for another trainer's entry shared with ``fleet`` (empty: the token's); the
        entry as it is now (confirming again changes nothing)."""
        request = knowledge_pb2.ConfirmRequest(id=entry_id, trainer=trainer, fleet=fleet)
        return self.stub.Confirm(request, timeout=self.deadline(timeout)).entry

    def delete(
        self, entry_id: str, trainer: str = "", timeout: float | None = None
    ) -> knowledge_pb2.KnowledgeEntry:
        """Delete the trainer's entry; the entry as it was."""
        request = knowledge_pb2.DeleteRequest(id=entry_id, trainer=trainer)
        return self.stub.Delete(request, timeout=self.deadline(timeout)).entry

    def watch(self, fleet: str = "") -> grpc.CallIterator[knowledge_pb2.WatchResponse]:
        """The changes of ``fleet``'s entries ("" every fleet's) as they happen, without a
        deadline; ``cancel()`` ends the stream."""
        return self.stub.Watch(knowledge_pb2.WatchRequest(fleet=fleet))


def _pages(
    call: Callable[[str], knowledge_pb2.ListResponse | knowledge_pb2.ListTrustedResponse],
) -> Iterator[knowledge_pb2.KnowledgeEntry]:
    """The entries of ``call(page_token)``, page after page until the last."""
    token = ""
    while True:
        page = call(token)
        yield from page.entries
        token = page.next_page_token
        if not token:
            return
