"""Traces and metrics across the real transports, in one process: a gRPC server with the
fleet's interceptor and a client through ``open_channel``, Zenoh sessions through a router;
the spans land in the SDK's in-memory exporter, the counts in prometheus-client's registry."""

from __future__ import annotations

import logging
import threading
import urllib.request
from collections.abc import Iterator
from concurrent import futures
from typing import Any

import grpc
import pytest
import zenoh
from opentelemetry import trace
from opentelemetry.sdk.trace import ReadableSpan, TracerProvider
from opentelemetry.sdk.trace.export.in_memory_span_exporter import InMemorySpanExporter
from opentelemetry.trace import SpanKind, StatusCode
from prometheus_client import REGISTRY

from ling import tracing
from ling.bus import put, robot_key, serve_channel
from ling.errors import InvalidArgument
from ling.logs import JsonFormatter, _Fields
from ling.metrics import MetricsServer
from ling.status import ErrorInterceptor
from ling.waiting import poll, wait_until
from ling_client.channel import open_channel

SERVICE = "ling.test.v1.Probe"


@pytest.fixture(scope="module")
def exported() -> Iterator[tuple[TracerProvider, InMemorySpanExporter]]:
    """The process's tracer provider, exporting to memory (set once: OpenTelemetry allows one
    per process)."""
    memory = InMemorySpanExporter()
    provider = tracing.setup_tracing("test", exporters=[memory])
    assert provider is not None and trace.get_tracer_provider() is provider
    yield provider, memory


def finished(exported: tuple[TracerProvider, InMemorySpanExporter]) -> list[ReadableSpan]:
    provider, memory = exported
    provider.force_flush()
    spans = list(memory.get_finished_spans())
    memory.clear()
    return spans


def one(spans: list[ReadableSpan], kind: SpanKind) -> ReadableSpan:
    found = [s for s in spans if s.kind is kind]
    assert len(found) == 1, f"{kind}: {[s.name for s in spans]}"
    return found[0]


def parent_of(span: ReadableSpan) -> int | None:
    return span.parent.span_id if span.parent is not None else None


class Probe(grpc.GenericRpcHandler):  # type: ignore[type-arg]
    """``Echo`` answers its request, remembering the trace ids it ran under and what a log
    line said; ``Refuse`` raises InvalidArgument, as a servicer does on a bad request."""

    def __init__(self) -> None:
        self.ids: tuple[str, str] | None = None
        self.logged: str = ""

    def service(self, details: grpc.HandlerCallDetails) -> Any:
        if details.method == f"/{SERVICE}/Echo":
            return grpc.unary_unary_rpc_method_handler(self._echo)
        if details.method == f"/{SERVICE}/Refuse":
            return grpc.unary_unary_rpc_method_handler(self._refuse)
        if details.method == f"/{SERVICE}/Follow":
            return grpc.unary_stream_rpc_method_handler(self._follow)
        if details.method == f"/{SERVICE}/Dawdle":
            return grpc.unary_unary_rpc_method_handler(self._dawdle)
        return None

    def _follow(self, request: bytes, context: grpc.ServicerContext) -> Iterator[bytes]:
        ended = threading.Event()
        context.add_callback(ended.set)
        yield b"first"
        ended.wait(30)  # until the client cancels

    def _dawdle(self, request: bytes, context: grpc.ServicerContext) -> bytes:
        wait_until(lambda: not context.is_active(), 30)  # past the caller's deadline
        return request

    def _echo(self, request: bytes, context: grpc.ServicerContext) -> bytes:
        self.ids = tracing.ids()
        record = logging.LogRecord("probe", logging.INFO, __file__, 1, "echo", None, None)
        _Fields("probe", {}).filter(record)
        self.logged = JsonFormatter().format(record)
        return request

    def _refuse(self, request: bytes, context: grpc.ServicerContext) -> bytes:
        raise InvalidArgument("text", "must not be empty")


@pytest.fixture
def probe() -> Iterator[tuple[Probe, grpc.Channel]]:
    handler = Probe()
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=2), interceptors=[ErrorInterceptor()]
    )
    server.add_generic_rpc_handlers((handler,))
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    channel = open_channel(f"127.0.0.1:{port}")
    try:
        yield handler, channel
    finally:
        channel.close()
        server.stop(grace=None)


def handled(method: str, code: str) -> float:
    labels = {"grpc_service": SERVICE, "grpc_method": method, "grpc_code": code}
    return REGISTRY.get_sample_value("grpc_server_handled_total", labels) or 0.0


def test_a_grpc_call_is_one_trace_from_the_client_to_the_handler_and_its_log_line(
    exported: tuple[TracerProvider, InMemorySpanExporter], probe: tuple[Probe, grpc.Channel]
) -> None:
    handler, channel = probe
    before = handled("Echo", "OK")
    with tracing.span("caller") as caller:
        assert channel.unary_unary(f"/{SERVICE}/Echo", None, None)(b"hi", timeout=10) == b"hi"
    spans = finished(exported)
    client = one(spans, SpanKind.CLIENT)
    server = one(spans, SpanKind.SERVER)
    assert client.name == server.name == f"{SERVICE}/Echo"
    assert parent_of(client) == caller.get_span_context().span_id
    assert parent_of(server) == client.context.span_id
    assert {s.context.trace_id for s in spans} == {caller.get_span_context().trace_id}
    assert server.attributes is not None and server.attributes["rpc.method"] == "Echo"
    trace_id, span_id = handler.ids or ("", "")
    assert (int(trace_id, 16), int(span_id, 16)) == (
        server.context.trace_id,
        server.context.span_id,
    )
    assert f'"trace_id": "{trace_id}"' in handler.logged
    assert f'"span_id": "{span_id}"' in handler.logged
    assert handled("Echo", "OK") == before + 1


def test_a_refused_call_is_counted_by_its_code_and_its_span_failed_without_an_exception(
    exported: tuple[TracerProvider, InMemorySpanExporter], probe: tuple[Probe, grpc.Channel]
) -> None:
    _, channel = probe
    before = handled("Refuse", "INVALID_ARGUMENT")
    with pytest.raises(grpc.RpcError) as refused:
        channel.unary_unary(f"/{SERVICE}/Refuse", None, None)(b"", timeout=10)
    assert isinstance(refused.value, grpc.Call)
    assert refused.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    spans = finished(exported)
    server, client = one(spans, SpanKind.SERVER), one(spans, SpanKind.CLIENT)
    # the caller's mistake: the server did its part (OpenTelemetry's gRPC conventions)
    assert server.status.status_code is StatusCode.UNSET and not server.events
    assert server.attributes is not None and server.attributes["rpc.grpc.status_code"] == 3
    assert client.status.status_code is StatusCode.ERROR
    assert "text: must not be empty" in (client.status.description or "")
    assert handled("Refuse", "INVALID_ARGUMENT") == before + 1
    seconds = REGISTRY.get_sample_value(
        "grpc_server_handling_seconds_count", {"grpc_service": SERVICE, "grpc_method": "Refuse"}
    )
    assert seconds is not None and seconds >= 1


def test_a_call_that_ends_unanswered_is_counted_cancelled_or_past_its_deadline(
    probe: tuple[Probe, grpc.Channel],
) -> None:
    _, channel = probe
    cancelled, late = handled("Follow", "CANCELLED"), handled("Dawdle", "DEADLINE_EXCEEDED")
    stream: Any = channel.unary_stream(f"/{SERVICE}/Follow", None, None)(b"", timeout=30)
    assert next(stream) == b"first"
    stream.cancel()
    with pytest.raises(grpc.RpcError):
        channel.unary_unary(f"/{SERVICE}/Dawdle", None, None)(b"", timeout=0.3)
    assert wait_until(lambda: handled("Follow", "CANCELLED") == cancelled + 1, 10)
    assert wait_until(lambda: handled("Dawdle", "DEADLINE_EXCEEDED") == late + 1, 10)
    assert handled("Follow", "OK") == handled("Dawdle", "OK") == 0


def messages(direction: str, kind: str) -> float:
    labels = {"direction": direction, "kind": kind}
    return REGISTRY.get_sample_value("ling_zenoh_messages_total", labels) or 0.0


def test_a_zenoh_message_carries_its_trace_to_the_handler_on_the_other_side(
    exported: tuple[TracerProvider, InMemorySpanExporter],
    server_session: zenoh.Session,
    client_session: zenoh.Session,
) -> None:
    finished(exported)  # what earlier tests left
    key = robot_key("kuri-9", "state")
    subscriber = server_session.declare_subscriber(key)
    got: list[tuple[str, str] | None] = []
    done = threading.Event()

    def handle(sample: zenoh.Sample) -> None:
        got.append(tracing.ids())
        done.set()

    serve_channel(subscriber.handler, handle, key, logging.getLogger(__name__))
    before_out, before_in = messages("out", "state"), messages("in", "state")
    try:

        def delivered(_: float) -> bool:  # the route may need a moment: put until heard
            with tracing.span("step"):
                put(client_session, key, b"state")
            return done.wait(0.2)

        assert poll(delivered, 10, interval=0.05)
    finally:
        subscriber.undeclare()
    spans = finished(exported)
    steps = [s for s in spans if s.name == "step"]
    assert [s.name for s in spans] == ["step"] * len(steps)  # the message is no span of its own
    heard = next(
        s
        for s in steps
        if got[0] == (format(s.context.trace_id, "032x"), format(s.context.span_id, "016x"))
    )
    assert heard.kind is SpanKind.INTERNAL  # the handler ran in the sender's span
    assert messages("out", "state") >= before_out + 1
    assert messages("in", "state") == before_in + 1


def test_without_a_trace_a_message_goes_without_an_attachment_and_junk_is_ignored() -> None:
    assert tracing.attachment() is None
    for junk in (b"not json", b"[1]", b"[" * 1000, b"[" * 200_000, b'{"traceparent": 7}'):
        assert tracing.from_attachment(junk) is None


def test_the_metrics_endpoint_serves_the_registry_in_prometheus_text_format() -> None:
    server = MetricsServer("127.0.0.1:0")
    try:
        with urllib.request.urlopen(server.url, timeout=10) as answer:
            body = answer.read().decode()
            kind = answer.headers["Content-Type"]
    finally:
        server.close()
    assert kind.startswith("text/plain")
    assert "# TYPE ling_zenoh_messages_total counter" in body
    assert "# TYPE grpc_server_handling_seconds histogram" in body
