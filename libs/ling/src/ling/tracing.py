"""OpenTelemetry traces across both transports, so that one teaching step is one trace.

The trace context travels as W3C ``traceparent`` (no baggage): in gRPC metadata (the client
interceptor of ``ling_client.channel`` injects it, ``ling.status``'s server interceptor
continues it in a SERVER span) and as the attachment of a Zenoh message (``ling.bus``'s put,
publish, ask and reply attach it; ``ling.bus.serve_channel`` handles the message in that
context). A learner's step is a span; the robot executes its action in a span whose parent
that is, and its result and state carry that span back; so decision, action and result share
a trace, in two spans. No span is made where none would be recorded (``span``).

Off by default: ``setup_tracing`` reads the standard ``OTEL_*`` variables and installs a tracer
provider only when ``OTEL_TRACES_EXPORTER`` names an exporter (``otlp``: OTLP over gRPC to
``OTEL_EXPORTER_OTLP_ENDPOINT``; ``console``); the sampler is ``OTEL_TRACES_SAMPLER`` (for
example ``parentbased_traceidratio`` with ``OTEL_TRACES_SAMPLER_ARG=0.1``), the service's name
``OTEL_SERVICE_NAME`` or the service's own. Without a provider no span is made, and a context
that came in still goes out, so a process that does not trace does not break a trace.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import grpc
from opentelemetry import context, trace
from opentelemetry.trace import SpanKind, Status, StatusCode
from opentelemetry.trace.propagation.tracecontext import TraceContextTextMapPropagator

if TYPE_CHECKING:  # the SDK is imported only where a process turns tracing on
    from opentelemetry.sdk.trace import TracerProvider
    from opentelemetry.sdk.trace.export import SpanExporter

EXPORTERS = ("otlp", "console", "none")
TRACER = trace.get_tracer("ling")
#: W3C trace context only: no baggage, so that what a caller attaches does not travel on.
PROPAGATOR = TraceContextTextMapPropagator()
#: An attachment longer than this is not ours (a traceparent is 55 bytes).
MAX_ATTACHMENT = 256
#: Server-side codes that mark a SERVER span failed (OpenTelemetry's gRPC conventions: the
#: others are the caller's mistake, not the server's).
SERVER_ERRORS = frozenset(
    {
        grpc.StatusCode.UNKNOWN,
        grpc.StatusCode.DEADLINE_EXCEEDED,
        grpc.StatusCode.UNIMPLEMENTED,
        grpc.StatusCode.INTERNAL,
        grpc.StatusCode.UNAVAILABLE,
        grpc.StatusCode.DATA_LOSS,
    }
)
_recording = False  # a tracer provider is installed (``setup_tracing``)
_parent_decides = False  # its sampler follows the parent's decision (``parentbased_*``)


class TracingError(ValueError):
    """An ``OTEL_*`` variable has a value this fleet cannot use; the message names it."""


def _exporter(name: str) -> SpanExporter:
    from opentelemetry.sdk.trace.export import ConsoleSpanExporter

    if name == "console":
        return ConsoleSpanExporter()
    protocol = (
        os.environ.get("OTEL_EXPORTER_OTLP_TRACES_PROTOCOL")
        or os.environ.get("OTEL_EXPORTER_OTLP_PROTOCOL")
        or "grpc"
    )
    if protocol != "grpc":
        raise TracingError(f"OTEL_EXPORTER_OTLP_PROTOCOL={protocol!r}: only grpc is supported")
    from opentelemetry.exporter.otlp.proto.grpc.trace_exporter import OTLPSpanExporter

    return OTLPSpanExporter()  # endpoint, headers, TLS: the OTEL_EXPORTER_OTLP_* variables


def exporters_from_env() -> list[SpanExporter]:
    """The exporters ``OTEL_TRACES_EXPORTER`` names (comma-separated); none when it is unset,
    ``none``, or ``OTEL_SDK_DISABLED=true``."""
    if os.environ.get("OTEL_SDK_DISABLED", "").strip().lower() == "true":
        return []
    names = [n.strip() for n in os.environ.get("OTEL_TRACES_EXPORTER", "none").split(",")]
    unknown = [n for n in names if n not in EXPORTERS]
    if unknown:
        raise TracingError(
            f"OTEL_TRACES_EXPORTER: {', '.join(unknown)} is not one of {', '.join(EXPORTERS)}"
        )
    return [_exporter(n) for n in names if n != "none"]


def setup_tracing(
    service: str, exporters: Sequence[SpanExporter] | None = None
) -> TracerProvider | None:
    """Install the process's tracer provider, exporting to ``exporters`` (by default those of
    ``OTEL_TRACES_EXPORTER``); None, and tracing stays off, when there are none. The caller
    shuts the provider down at the end, which exports what is left."""
    global _recording, _parent_decides
    chosen = exporters_from_env() if exporters is None else list(exporters)
    if not chosen:
        return None
    from opentelemetry.sdk.resources import SERVICE_NAME, Resource
    from opentelemetry.sdk.trace import TracerProvider
    from opentelemetry.sdk.trace.export import BatchSpanProcessor
    from opentelemetry.sdk.trace.sampling import ParentBased

    named = {} if os.environ.get("OTEL_SERVICE_NAME") else {SERVICE_NAME: service}
    provider = TracerProvider(resource=Resource.create(named), shutdown_on_exit=False)
    for exporter in chosen:
        provider.add_span_processor(BatchSpanProcessor(exporter))
    trace.set_tracer_provider(provider)
    _recording = True
    _parent_decides = isinstance(provider.sampler, ParentBased)
    return provider


def shut_down(provider: TracerProvider, flush_s: float = 2.0) -> None:
    """Export what is left, giving an unreachable collector ``flush_s`` seconds, not the
    exporter's own timeouts and retries (a stopping container has a few seconds in all)."""
    provider.force_flush(int(flush_s * 1000))
    provider.shutdown()


# --- carrying the context ---------------------------------------------------------------------


def injected() -> dict[str, str]:
    """The current trace context as W3C headers; empty when there is none to carry."""
    carrier: dict[str, str] = {}
    PROPAGATOR.inject(carrier)
    return carrier


def in_trace() -> bool:
    """Whether the current context belongs to a trace (recorded here, or carried through)."""
    return trace.get_current_span().get_span_context().is_valid


def attachment() -> bytes | None:
    """The current trace context as a Zenoh attachment: the W3C ``traceparent`` value itself
    (``00-<trace id>-<span id>-<flags>``, 55 bytes), written here rather than through the
    propagator's carrier (a few microseconds on every message); None without one."""
    found = trace.get_current_span().get_span_context()
    if not found.is_valid:
        return None
    return b"00-%032x-%016x-%02x" % (found.trace_id, found.span_id, found.trace_flags)


def extracted(carrier: Mapping[str, str] | None) -> context.Context | None:
    """The context that ``carrier`` (headers) carries; None when it carries none."""
    if not carrier or "traceparent" not in carrier:
        return None
    return PROPAGATOR.extract(carrier)


def from_attachment(raw: bytes | None) -> context.Context | None:
    """The context a Zenoh attachment carries; None for none, or for one that is not a
    ``traceparent`` (a peer's junk is ignored, never raised)."""
    if not raw or len(raw) > MAX_ATTACHMENT:
        return None
    try:
        parent = raw.decode("ascii")
    except UnicodeDecodeError:
        return None
    found = PROPAGATOR.extract({"traceparent": parent})
    return found if trace.get_current_span(found).get_span_context().is_valid else None


@contextmanager
def continued(parent: context.Context | None) -> Iterator[None]:
    """Make ``parent`` (a context taken on another thread) the current one, without a span."""
    token = None if parent is None else context.attach(parent)
    try:
        yield
    finally:
        if token is not None:
            context.detach(token)


@contextmanager
def span(
    name: str,
    kind: SpanKind = SpanKind.INTERNAL,
    parent: context.Context | None = None,
    attributes: Mapping[str, str | int] | None = None,
) -> Iterator[trace.Span]:
    """A current span ``name``, child of ``parent`` (default: the current span); an exception
    out of it marks the span an error. No span is made where none would be recorded: without a
    tracer provider, or under a parent sampled out when the sampler follows the parent (the
    SDK's span costs tens of microseconds even then, nine steps in ten at 10 %); only ``parent``
    becomes the current context, so that a context received is passed on."""
    if not _recording or (_parent_decides and _sampled_out(parent)):
        with continued(parent):
            yield trace.get_current_span()
        return
    with TRACER.start_as_current_span(
        name, context=parent, kind=kind, attributes=attributes, record_exception=True
    ) as current:
        yield current


def _sampled_out(parent: context.Context | None) -> bool:
    """Whether the span that would be the parent belongs to a trace that is not sampled."""
    found = trace.get_current_span(parent).get_span_context()
    return found.is_valid and not found.trace_flags.sampled


def failed(current: trace.Span, description: str) -> None:
    """Mark ``current`` as failed with ``description`` (an answered error, not an exception)."""
    current.set_status(Status(StatusCode.ERROR, description))


def ids() -> tuple[str, str] | None:
    """The current trace id and span id as hex (what a log line carries); None outside a span
    that is recorded or carried."""
    found = trace.get_current_span().get_span_context()
    if not found.is_valid:
        return None
    return format(found.trace_id, "032x"), format(found.span_id, "016x")


# --- gRPC ------------------------------------------------------------------------------------


def split_method(method: str) -> tuple[str, str]:
    """``/ling.learner.v1.LearnerService/StartTask`` -> (its service, ``StartTask``)."""
    service, _, name = method.lstrip("/").rpartition("/")
    return service or "unknown", name


def rpc_attributes(service: str, name: str) -> dict[str, str]:
    """OpenTelemetry's attributes of a gRPC call's span, client or server."""
    return {"rpc.system": "grpc", "rpc.service": service, "rpc.method": name}


class ClientTracing(
    grpc.UnaryUnaryClientInterceptor,  # type: ignore[type-arg]
    grpc.UnaryStreamClientInterceptor,  # type: ignore[type-arg]
):
    """A CLIENT span for every call, its context in the call's metadata (``traceparent``), so
    that the server's span (``ling.status``) continues the caller's trace; where no span would
    be recorded (as in ``span``) none is made, and only a context being carried goes on."""

    def _start(
        self, details: grpc.ClientCallDetails
    ) -> tuple[trace.Span | None, grpc.ClientCallDetails]:
        started = None
        if _recording and not (_parent_decides and _sampled_out(None)):
            method = (
                details.method.decode() if isinstance(details.method, bytes) else details.method
            )
            started = TRACER.start_span(
                method.lstrip("/"),
                kind=SpanKind.CLIENT,
                attributes=rpc_attributes(*split_method(method)),
            )
        with trace.use_span(started, end_on_exit=False) if started else nullcontext():
            carrier = injected()
        if not carrier:
            return started, details
        metadata = (*(details.metadata or ()), *carrier.items())
        return started, _Details(
            details.method,
            details.timeout,
            metadata,
            details.credentials,
            details.wait_for_ready,
            details.compression,
        )

    def _call(self, continuation: Any, details: Any, request: Any) -> Any:
        started, details = self._start(details)
        call = continuation(details, request)
        if started is not None:
            call.add_done_callback(lambda done: _end(started, done))
        return call

    def intercept_unary_unary(self, continuation: Any, details: Any, request: Any) -> Any:
        return self._call(continuation, details, request)

    def intercept_unary_stream(self, continuation: Any, details: Any, request: Any) -> Any:
        return self._call(continuation, details, request)


def _end(started: trace.Span, call: Any) -> None:
    code = call.code()
    if code is not None:
        started.set_attribute("rpc.grpc.status_code", code.value[0])
        if code != grpc.StatusCode.OK:
            failed(started, f"{code.name}: {call.details()}")
    started.end()


@dataclass(frozen=True)
class _Details(grpc.ClientCallDetails):
    """A call's details with the trace context added to its metadata."""

    method: str
    timeout: float | None
    metadata: tuple[tuple[str, str | bytes], ...] | None
    credentials: grpc.CallCredentials | None
    wait_for_ready: bool | None
    compression: grpc.Compression | None
