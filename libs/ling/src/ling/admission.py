"""How many gRPC streams one server holds open, and one caller: streams never starve unary calls.

A streaming call (Knowledge ``Watch``, Learner ``WatchSession``, health ``Watch``, reflection)
holds a worker thread for as long as it lasts. ``ling.service`` gives its server
``workers + streams`` threads, and ``ling.status.ErrorInterceptor`` runs a stream only while it
is ``Admission.stream``'s: while fewer than ``streams`` are open, and fewer than ``per_caller``
of its caller's. So streams hold at most ``streams`` threads and the ``workers`` others stay the
unary calls'. A stream refused is RESOURCE_EXHAUSTED at once; a slot is given back when its
handler ends (the client cancelled, the server stopped, the stream ended).
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager

from ling.errors import ResourceExhausted
from ling.security.principal import Principal


class Admission:
    """The stream slots of one server: ``streams`` in all, ``per_caller`` for each caller."""

    def __init__(self, streams: int, per_caller: int) -> None:
        self.streams, self.per_caller = streams, per_caller
        self._lock = threading.Lock()
        self._held: Counter[str] = Counter()

    @property
    def open(self) -> int:
        """Streams open now."""
        with self._lock:
            return self._held.total()

    @contextmanager
    def stream(self, caller: str) -> Iterator[None]:
        """A slot for one stream of ``caller`` while the context lasts; ResourceExhausted, naming
        the limit, when none is free."""
        with self._lock:
            if self._held[caller] >= self.per_caller:  # first: the caller can do something
                raise ResourceExhausted(
                    f"{caller} holds {self.per_caller} streams open, as many as one caller may "
                    "(LING_GRPC_STREAMS_PER_CALLER); end one first"
                )
            if self._held.total() >= self.streams:
                raise ResourceExhausted(
                    f"the server holds {self.streams} streams open, as many as it may at once "
                    "(LING_GRPC_STREAMS); try again when one has ended"
                )
            self._held[caller] += 1
        try:
            yield
        finally:
            with self._lock:
                self._held[caller] -= 1
                if not self._held[caller]:
                    del self._held[caller]


def caller_of(principal: Principal | None, peer: str) -> str:
    """Whom a stream counts against: its principal; on an insecure fleet the host of ``peer``
    (grpc's ``ipv4:127.0.0.1:5000``), so that every connection of one machine is one caller."""
    if principal is not None:
        return str(principal)
    family, _, address = peer.partition(":")
    if family in ("ipv4", "ipv6"):
        return address.rpartition(":")[0] or address
    return peer
