"""A real OTLP/gRPC trace receiver in the process, for the tests and the benchmarks.

There is no OpenTelemetry Collector on a development machine or in CI, and a fake exporter in
the process would not show what the services really send: ``TraceSink`` is a gRPC server on
loopback implementing the collector's ``TraceService/Export``, so that the services' own OTLP
exporters (``OTEL_TRACES_EXPORTER=otlp``, ``environ``) send it what they would send a collector.
It keeps every span it receives as a plain ``ReceivedSpan``, in arrival order.

    with TraceSink() as sink:
        ... start a service with ``sink.environ`` in its environment ...
        sink.wait_for(lambda spans: any(s.name == "learner step" for s in spans), timeout=10)
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from concurrent import futures
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import grpc
from opentelemetry.proto.collector.trace.v1 import trace_service_pb2, trace_service_pb2_grpc
from opentelemetry.proto.common.v1 import common_pb2
from opentelemetry.proto.trace.v1 import trace_pb2

from ling.waiting import poll

Value = str | bool | int | float | bytes | list[Any] | dict[str, Any] | None


@dataclass(frozen=True)
class ReceivedSpan:
    """One span as received: ids in hex, the kind and status without their proto prefixes
    (``SERVER``, ``ERROR``), ``service`` the resource's ``service.name``."""

    trace_id: str
    span_id: str
    parent_span_id: str | None  # None: a root span
    name: str
    kind: str
    service: str
    attributes: Mapping[str, Value]
    status: str
    status_message: str


def value(given: common_pb2.AnyValue) -> Value:
    """An OTLP attribute value as the Python value it was set from."""
    which = given.WhichOneof("value")
    if which == "array_value":
        return [value(v) for v in given.array_value.values]
    if which == "kvlist_value":
        return {kv.key: value(kv.value) for kv in given.kvlist_value.values}
    return None if which is None else getattr(given, which)


def attributes(pairs: Any) -> dict[str, Value]:
    return {kv.key: value(kv.value) for kv in pairs}


def received(span: trace_pb2.Span, service: str) -> ReceivedSpan:
    return ReceivedSpan(
        trace_id=span.trace_id.hex(),
        span_id=span.span_id.hex(),
        parent_span_id=span.parent_span_id.hex() or None,
        name=span.name,
        kind=trace_pb2.Span.SpanKind.Name(span.kind).removeprefix("SPAN_KIND_"),
        service=service,
        attributes=attributes(span.attributes),
        status=trace_pb2.Status.StatusCode.Name(span.status.code).removeprefix("STATUS_CODE_"),
        status_message=span.status.message,
    )


class TraceSink(trace_service_pb2_grpc.TraceServiceServicer):
    """An OTLP/gRPC trace receiver on 127.0.0.1 (a free port), plaintext; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._spans: list[ReceivedSpan] = []
        self._server = grpc.server(futures.ThreadPoolExecutor(4, thread_name_prefix="trace-sink"))
        add = trace_service_pb2_grpc.add_TraceServiceServicer_to_server
        add(self, self._server)  # type: ignore[no-untyped-call]  # generated without types
        self.port = self._server.add_insecure_port("127.0.0.1:0")
        self._server.start()

    @property
    def endpoint(self) -> str:
        """What ``OTEL_EXPORTER_OTLP_ENDPOINT`` says (with ``OTEL_EXPORTER_OTLP_INSECURE``)."""
        return f"http://127.0.0.1:{self.port}"

    @property
    def environ(self) -> dict[str, str]:
        """The variables that make a service export its traces here."""
        return {
            "OTEL_TRACES_EXPORTER": "otlp",
            "OTEL_EXPORTER_OTLP_ENDPOINT": self.endpoint,
            "OTEL_EXPORTER_OTLP_INSECURE": "true",
        }

    def Export(
        self, request: trace_service_pb2.ExportTraceServiceRequest, context: grpc.ServicerContext
    ) -> trace_service_pb2.ExportTraceServiceResponse:
        batch = []
        for resource in request.resource_spans:
            service = attributes(resource.resource.attributes).get("service.name", "")
            for scope in resource.scope_spans:
                batch += [received(span, str(service)) for span in scope.spans]
        with self._lock:
            self._spans += batch
        return trace_service_pb2.ExportTraceServiceResponse()

    @property
    def spans(self) -> list[ReceivedSpan]:
        """Every span received so far (a copy)."""
        with self._lock:
            return list(self._spans)

    def wait_for(
        self, predicate: Callable[[list[ReceivedSpan]], bool], timeout: float
    ) -> list[ReceivedSpan]:
        """The spans received, once ``predicate`` holds of them; TimeoutError after
        ``timeout`` s (the message says how many came)."""

        def holds(_: float) -> list[ReceivedSpan] | None:
            spans = self.spans
            return spans if predicate(spans) else None

        found = poll(holds, timeout, interval=0.05)
        if found is None:
            raise TimeoutError(
                f"the trace sink received {len(self.spans)} spans in {timeout:g} s, "
                "and the condition still does not hold"
            )
        return found

    def close(self) -> None:
        self._server.stop(grace=None).wait()

    def __enter__(self) -> TraceSink:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
