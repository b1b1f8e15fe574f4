"""A session's calls reach the learner that drives it, wherever they land.

Any learner takes any call: a learner drives the sessions whose robots it holds a lease on
(``learner.store.Lease``), and a call about a session another learner drives is passed on to
the address that learner advertises (LING_LEARNER_ADVERTISED_ADDRESS), made as this learner (a
service: the caller was checked here, against the session's trainer in the shared store). Its
answer, or its refusal with the same code, comes back to the caller, so a client needs no
address but one. A session that nobody drives (its learner stopped and gave it up, or its lease
ran out) is taken up by the learner the call lands on (``SessionManager.owner``). While the
learner that holds it cannot be reached (it died and its lease has not run out; the lease of a
learner restarted at this address), the call waits for the learner that takes it up, at most a
lease and two ticks, and then is UNAVAILABLE. A call is passed on again only when it never
reached the other learner (no connection): one that may have been applied is not sent twice.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

import grpc
from grpc_status import rpc_status

from learner.manager import SessionManager
from learner.store import Lease
from ling.errors import DomainError, Unavailable
from ling.learner.v1 import learner_pb2
from ling.status import passed_on
from ling.waiting import poll
from ling_client import ChannelSettings, LearnerClient

R = TypeVar("R")
Event = learner_pb2.WatchSessionResponse
WAIT_SECONDS = 0.1  # between two looks for the learner that drives a session


class Forwarder:
    """Calls passed on to other learners, over one channel per learner (as this learner)."""

    def __init__(self, manager: SessionManager, channel: ChannelSettings | None = None) -> None:
        self.manager = manager
        self._channel = channel
        self._clients: dict[str, LearnerClient] = {}
        self._lock = threading.Lock()

    def close(self) -> None:
        with self._lock:
            clients, self._clients = list(self._clients.values()), {}
        for client in clients:
            client.close()

    def call(
        self, session_id: str, here: Callable[[], R], there: Callable[[LearnerClient], R]
    ) -> R:
        """``here()`` when this learner answers for the session, else ``there`` with a client
        of the learner that drives it."""
        leasing = self.manager.leasing
        tried: list[Lease] = []  # the latest lease looked at

        def attempt(_: float) -> tuple[R] | None:
            lease = self.manager.owner(session_id)
            if lease is None:
                return (here(),)
            tried[:] = [lease]
            if self._reachable(lease):
                try:
                    return (there(self._client(lease.address)),)
                except grpc.RpcError as exc:
                    if not never_reached(exc):
                        raise answered(exc, lease) from None
            return None  # its learner is gone: wait for the one that takes the session up

        found = poll(attempt, leasing.seconds + 2 * leasing.tick, interval=WAIT_SECONDS)
        if found is None:
            address = tried[0].address if tried else ""
            raise Unavailable(
                f"no learner drives session {session_id} now: the one at "
                f"{address or '(none)'} does not answer and has not given it up"
            )
        return found[0]

    def watch(
        self,
        session_id: str,
        here: Callable[[], Iterator[Event]],
        cancelled: threading.Event,
        on_cancel: Callable[[Callable[[], None]], object],
    ) -> Iterator[Event]:
        """The session's events from this learner, or passed on from the one that drives it
        (the passed-on stream cancelled through ``on_cancel`` once ``cancelled``: our caller
        went); a learner that stops on the way ends them UNAVAILABLE, and the watcher asks
        again."""

        def there(client: LearnerClient) -> Iterator[Event]:
            events = client.watch_session(session_id)
            on_cancel(events.cancel)
            stream = iter(events)
            first = next(stream, None)  # an unreachable learner fails here, within ``call``
            return iter(()) if first is None else _chained(first, stream)

        try:
            yield from self.call(session_id, here, there)
        except grpc.RpcError as exc:
            if not cancelled.is_set():
                raise answered(exc, None) from None

    def _reachable(self, lease: Lease) -> bool:
        """Whether calls may go to the lease's learner: one with an address other than ours
        (a learner restarted here holds none of its predecessor's leases until they end)."""
        return bool(lease.address) and lease.address != self.manager.leasing.address

    def _client(self, address: str) -> LearnerClient:
        with self._lock:
            client = self._clients.get(address)
            if client is None:
                client = self._clients[address] = LearnerClient(address, self._channel)
            return client


def never_reached(error: grpc.RpcError) -> bool:
    """Whether a call failed before it reached the other learner: UNAVAILABLE with no status
    of the learner's own (its refusals carry one, ``ling.status``), connecting."""
    if error.code() != grpc.StatusCode.UNAVAILABLE or not isinstance(error, grpc.Call):
        return False
    return rpc_status.from_call(error) is None and "connect" in (error.details() or "").lower()


def answered(error: grpc.RpcError, lease: Lease | None) -> DomainError:
    """What our caller is told of a passed-on call that failed: the driver's refusal as its
    own; a refusal of this learner's identity, or a call lost on the way, as Unavailable."""
    where = lease.address if lease is not None and lease.address else "another learner"
    if not isinstance(error, grpc.Call):
        return passed_on(error)
    code = error.code()
    if code in (grpc.StatusCode.UNAUTHENTICATED, grpc.StatusCode.PERMISSION_DENIED):
        return Unavailable(f"the learner at {where} refused this one: {error.details()}")
    lost = code == grpc.StatusCode.UNAVAILABLE and rpc_status.from_call(error) is None
    if lost:  # the connection failed, not the learner: it did not say why
        return Unavailable(
            f"the learner at {where} went away during the call, which it may have "
            "applied: read the session before trying again"
        )
    return passed_on(error)


def _chained(first: R, rest: Iterator[R]) -> Iterator[R]:
    yield first
    yield from rest
