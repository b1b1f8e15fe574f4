"""Stream slots (``ling.admission``): a server's and a caller's limits, each slot given back when
its stream ends however it ends; and through the error interceptor on a real gRPC server, a
stream past a limit is RESOURCE_EXHAUSTED at once and a cancelled one frees its slot."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from concurrent import futures

import grpc
import pytest

from ling.admission import Admission, caller_of
from ling.errors import ResourceExhausted
from ling.security.principal import Kind, Principal
from ling.status import ErrorInterceptor
from ling.waiting import wait_until

SERVICE = "test.Streams"


def test_a_server_holds_at_most_its_streams_and_a_caller_at_most_its_share() -> None:
    admission = Admission(streams=3, per_caller=2)
    with admission.stream("ann"), admission.stream("ann"):
        mine = r"ann holds 2 streams open.*PER_CALLER"
        with pytest.raises(ResourceExhausted, match=mine), admission.stream("ann"):
            pass
        with admission.stream("bob"):
            assert admission.open == 3
            full = r"server holds 3 streams.*\(LING_GRPC_STREAMS\)"
            with pytest.raises(ResourceExhausted, match=full), admission.stream("cy"):
                pass
        with admission.stream("cy"):  # bob's slot is free again
            assert admission.open == 3
    assert admission.open == 0


def test_a_stream_that_fails_gives_its_slot_back() -> None:
    admission = Admission(streams=1, per_caller=1)
    with pytest.raises(RuntimeError), admission.stream("ann"):
        raise RuntimeError("the handler broke")
    with admission.stream("ann"):
        assert admission.open == 1


def test_no_stream_slots_refuse_every_stream() -> None:
    with pytest.raises(ResourceExhausted), Admission(streams=0, per_caller=1).stream("ann"):
        pass


@pytest.mark.parametrize(
    ("principal", "peer", "caller"),
    [
        (Principal(Kind.TRAINER, "ann", "home"), "ipv4:10.0.0.1:5000", "trainer ann of fleet home"),
        (Principal(Kind.SERVICE, "learner"), "ipv4:10.0.0.2:5000", "service learner"),
        (None, "ipv4:127.0.0.1:41234", "127.0.0.1"),
        (None, "ipv6:[::1]:41234", "[::1]"),
        (None, "unix:/tmp/socket", "unix:/tmp/socket"),
    ],
)
def test_a_stream_counts_against_its_principal_else_its_host(
    principal: Principal | None, peer: str, caller: str
) -> None:
    assert caller_of(principal, peer) == caller


class Streams(grpc.GenericRpcHandler):  # type: ignore[type-arg]
    """``Follow`` says hello, then streams until the client cancels; ``Call`` answers."""

    def __init__(self) -> None:
        self.ended = 0
        self._lock = threading.Lock()

    def service(
        self, handler_call_details: grpc.HandlerCallDetails
    ) -> grpc.RpcMethodHandler | None:  # type: ignore[type-arg]
        if handler_call_details.method == f"/{SERVICE}/Follow":
            return grpc.unary_stream_rpc_method_handler(self._follow)
        if handler_call_details.method == f"/{SERVICE}/Call":
            return grpc.unary_unary_rpc_method_handler(lambda request, context: request)
        return None

    def _follow(self, request: bytes, context: grpc.ServicerContext) -> Iterator[bytes]:
        cancelled = threading.Event()
        context.add_callback(cancelled.set)
        yield b"hello"
        cancelled.wait()
        with self._lock:
            self.ended += 1


@pytest.fixture
def served() -> Iterator[tuple[Streams, Admission, grpc.Channel]]:
    """A server of one unary worker and two stream slots, one per caller, as ``ling.service``
    builds it (the insecure fleet's caller is the peer's host: this test, always)."""
    streams, admission = Streams(), Admission(streams=2, per_caller=1)
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=1 + admission.streams),
        interceptors=[ErrorInterceptor(streams=admission)],
    )
    server.add_generic_rpc_handlers((streams,))
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    try:
        yield streams, admission, channel
    finally:
        channel.close()
        server.stop(grace=None)


def test_the_next_stream_is_refused_at_once_and_a_cancelled_one_frees_its_slot(
    served: tuple[Streams, Admission, grpc.Channel],
) -> None:
    streams, admission, channel = served
    follow = channel.unary_stream(f"/{SERVICE}/Follow", None, None)
    first = follow(b"", timeout=30)
    assert next(iter(first)) == b"hello"
    with pytest.raises(grpc.RpcError) as refused:
        next(iter(follow(b"", timeout=5)))
    assert isinstance(refused.value, grpc.Call)
    assert refused.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert "127.0.0.1 holds 1 streams open" in (refused.value.details() or "")
    # the one unary worker is free for calls while the stream holds its own
    assert channel.unary_unary(f"/{SERVICE}/Call", None, None)(b"ping", timeout=5) == b"ping"
    first.cancel()
    assert wait_until(lambda: streams.ended == 1 and admission.open == 0, 10)
    again = follow(b"", timeout=30)
    assert next(iter(again)) == b"hello"
    again.cancel()
