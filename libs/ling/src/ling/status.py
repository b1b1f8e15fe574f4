"""Domain errors as gRPC statuses: the one mapping, applied by a server interceptor.

Every gRPC server that ``ling.service.run`` starts installs ``ErrorInterceptor``: it first names
the caller (``ling.security.transport.Authenticator``, when the fleet runs secure) and binds it
for the handler (``ling.security.principal.current``); a handler
raises a ``ling.errors.DomainError`` and the client gets its class's code (``CODES``) with the
error's message; INVALID_ARGUMENT also carries a ``google.rpc.BadRequest`` naming the field, which
``field_violations`` reads back on the client; a request whose bytes do not parse is
INVALID_ARGUMENT on ``request`` (not grpc's INTERNAL and traceback). Any other exception is a
bug: the client gets INTERNAL with a short message, the log one record with the traceback. With
an ``Admission``, a streaming call runs only in a free stream slot (``ling.admission``), else
RESOURCE_EXHAUSTED.

Every call is also observed here, once for every service: counted and timed by method and code
(``ling.metrics``), and run in a SERVER span that continues the trace its metadata carries
(``ling.tracing``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from typing import Any

import grpc
from google.protobuf import any_pb2
from google.rpc import error_details_pb2, status_pb2
from grpc_health.v1 import health
from grpc_status import rpc_status
from opentelemetry.trace import Span, SpanKind

from ling import tracing
from ling.admission import Admission, caller_of
from ling.errors import (
    QUOTE_LENGTH,
    Aborted,
    DeadlineExceeded,
    DomainError,
    FailedPrecondition,
    InvalidArgument,
    NotFound,
    PermissionDenied,
    ResourceExhausted,
    Unauthenticated,
    Unavailable,
)
from ling.metrics import GRPC_HANDLED, GRPC_SECONDS
from ling.security.principal import Principal, bind
from ling.tracing import rpc_attributes, split_method

log = logging.getLogger(__name__)

CODES: dict[type[DomainError], grpc.StatusCode] = {
    InvalidArgument: grpc.StatusCode.INVALID_ARGUMENT,
    NotFound: grpc.StatusCode.NOT_FOUND,
    Unauthenticated: grpc.StatusCode.UNAUTHENTICATED,
    PermissionDenied: grpc.StatusCode.PERMISSION_DENIED,
    FailedPrecondition: grpc.StatusCode.FAILED_PRECONDITION,
    Aborted: grpc.StatusCode.ABORTED,
    ResourceExhausted: grpc.StatusCode.RESOURCE_EXHAUSTED,
    Unavailable: grpc.StatusCode.UNAVAILABLE,
    DeadlineExceeded: grpc.StatusCode.DEADLINE_EXCEEDED,
}

Unary = Callable[[Any, grpc.ServicerContext], Any]
Streaming = Callable[[Any, grpc.ServicerContext], Iterator[Any]]


def code_of(error: DomainError) -> grpc.StatusCode:
    """The code of the error's nearest class in CODES (a service's own subclasses inherit it)."""
    for cls in type(error).__mro__:
        if cls in CODES:
            return CODES[cls]
    return grpc.StatusCode.INTERNAL  # DomainError itself: a bug of the raiser


def status_of(error: DomainError) -> grpc.Status:
    """The status a client gets for ``error``: code, message, and BadRequest details."""
    code = code_of(error)
    details = []
    if isinstance(error, InvalidArgument):
        detail = any_pb2.Any()
        detail.Pack(
            error_details_pb2.BadRequest(
                field_violations=[
                    error_details_pb2.BadRequest.FieldViolation(
                        field=error.field, description=error.description
                    )
                ]
            )
        )
        details.append(detail)
    message = status_pb2.Status(code=code.value[0], message=str(error), details=details)
    return rpc_status.to_status(message)


def field_violations(error: grpc.RpcError) -> dict[str, str]:
    """The BadRequest field violations of a failed call: field path to description; empty
    when the call carries none."""
    if not isinstance(error, grpc.Call):
        return {}
    status = rpc_status.from_call(error)
    if status is None:
        return {}
    violations: dict[str, str] = {}
    for detail in status.details:
        if detail.Is(error_details_pb2.BadRequest.DESCRIPTOR):
            bad = error_details_pb2.BadRequest()
            detail.Unpack(bad)
            violations.update((v.field, v.description) for v in bad.field_violations)
    return violations


def passed_on(error: grpc.RpcError) -> DomainError:
    """A peer's refusal as the domain error that gives our caller the same code, message and
    field (a call passed on to another replica); a code no domain error has (a bug of the peer,
    say) is Unavailable."""
    code = error.code() if isinstance(error, grpc.Call) else grpc.StatusCode.UNKNOWN
    message = (error.details() if isinstance(error, grpc.Call) else None) or str(error)
    if code == grpc.StatusCode.INVALID_ARGUMENT:
        field, description = next(iter(field_violations(error).items()), ("request", message))
        return InvalidArgument(field, description)
    cls = next((cls for cls, known in CODES.items() if known == code), None)
    return cls(message) if cls is not None else Unavailable(f"{code.name}: {message}")


def _internal(method: str, current: Span | None, exc: Exception) -> grpc.Status:
    """A bug: the traceback in the log and the span, and a short INTERNAL for the client."""
    log.exception("%s failed", method)
    if current is not None:
        current.record_exception(exc)
    message = f"internal error in {method}; see the server's log"
    return rpc_status.to_status(
        status_pb2.Status(code=grpc.StatusCode.INTERNAL.value[0], message=message)
    )


#: Names the caller of a call (method, context); raises Unauthenticated when it cannot.
Authenticate = Callable[[str, grpc.ServicerContext], Principal]


@contextmanager
def _answering(
    method: str,
    context: grpc.ServicerContext,
    authenticate: Authenticate | None,
    streams: Admission | None = None,
) -> Iterator[None]:
    """One call of ``method``: its caller named and bound (or UNAUTHENTICATED), a stream slot
    held while it lasts when ``streams`` are counted (or RESOURCE_EXHAUSTED), what it raises
    said as its status, nothing after it run as its caller; counted, timed and traced."""
    service, name = split_method(method)
    metadata = context.invocation_metadata() or ()
    parent = tracing.extracted({k: v for k, v in metadata if isinstance(v, str)})
    started = time.perf_counter()
    code, answer = grpc.StatusCode.OK, None
    attributes = rpc_attributes(service, name)
    traced: AbstractContextManager[Span | None] = nullcontext()
    if service != health.SERVICE_NAME:  # probes every few seconds: counted, never traced
        traced = tracing.span(method.lstrip("/"), SpanKind.SERVER, parent, attributes)
    with traced as current:
        try:
            caller = authenticate(method, context) if authenticate else None
            bind(caller)
            slot: AbstractContextManager[None] = nullcontext()
            if streams is not None:
                slot = streams.stream(caller_of(caller, context.peer()))
            with slot:
                yield
        except DomainError as exc:
            code, answer = code_of(exc), status_of(exc)
        except grpc.RpcError as exc:
            if context.is_active():  # a handler's own call failed: a bug of the handler
                code, answer = grpc.StatusCode.INTERNAL, _internal(method, current, exc)
            else:  # the client's requests ended with the call: cancelled, nobody to answer
                log.debug("%s: the call ended while its requests were read", method)
        except Exception as exc:
            code, answer = grpc.StatusCode.INTERNAL, _internal(method, current, exc)
        finally:
            bind(None)
            code = _outcome(code, context)
            GRPC_HANDLED.labels(service, name, code.name).inc()
            GRPC_SECONDS.labels(service, name).observe(time.perf_counter() - started)
            if current is not None:
                current.set_attribute("rpc.grpc.status_code", code.value[0])
                if code in tracing.SERVER_ERRORS:
                    tracing.failed(current, answer.details if answer else code.name)
    if answer is not None:  # outside the span: aborting raises, which is no failure of it
        context.abort_with_status(answer)


def _outcome(code: grpc.StatusCode, context: grpc.ServicerContext) -> grpc.StatusCode:
    """The code the caller got: ``code``, unless the call ended without an answer (the client
    cancelled it, or its deadline passed) or a handler set one itself (grpc's health does)."""
    if code != grpc.StatusCode.OK:
        return code
    if not context.is_active():
        remaining = context.time_remaining()
        late = remaining is not None and remaining <= 0
        return grpc.StatusCode.DEADLINE_EXCEEDED if late else grpc.StatusCode.CANCELLED
    return context.code() or code  # type: ignore[attr-defined]


class _Undecodable:
    """A request whose bytes did not parse: its handler is not run, the caller is told."""

    def __init__(self, message: str, reason: str) -> None:
        self.message, self.reason = message, reason


def _decoding(deserialize: Callable[[bytes], Any] | None) -> Callable[[bytes], Any] | None:
    """``deserialize``, but bytes that are not its message give an ``_Undecodable`` instead of
    raising, which grpc would answer INTERNAL with a traceback in the log."""
    if deserialize is None:
        return None
    message = getattr(getattr(deserialize, "__self__", None), "DESCRIPTOR", None)
    name = message.full_name if message is not None else "protobuf"

    def decode(data: bytes) -> Any:
        try:
            return deserialize(data)
        except Exception as exc:  # DecodeError, or anything a damaged message makes it raise
            return _Undecodable(name, " ".join(str(exc).split()) or type(exc).__name__)

    return decode


def _decoded(request: Any) -> Any:
    """``request``, or InvalidArgument when its bytes did not parse (after the caller is named:
    a stranger learns nothing but UNAUTHENTICATED)."""
    if isinstance(request, _Undecodable):
        raise InvalidArgument(
            "request", f"is not a {request.message} message: {request.reason[:QUOTE_LENGTH]}"
        )
    return request


def _unary(behavior: Unary, method: str, authenticate: Authenticate | None) -> Unary:
    def handle(request: Any, context: grpc.ServicerContext) -> Any:
        with _answering(method, context, authenticate):
            return behavior(_decoded(request), context)

    return handle


def _streaming(
    behavior: Streaming, method: str, authenticate: Authenticate | None, streams: Admission | None
) -> Streaming:
    def handle(request: Any, context: grpc.ServicerContext) -> Iterator[Any]:
        with _answering(method, context, authenticate, streams):
            yield from behavior(_decoded(request), context)

    return handle


def _streamed_requests(
    handler: grpc.RpcMethodHandler,  # type: ignore[type-arg]
    method: str,
    authenticate: Authenticate | None,
    streams: Admission | None,
) -> grpc.RpcMethodHandler:  # type: ignore[type-arg]
    """A client-streaming handler (none of ours; reflection's) that runs only for a caller
    ``authenticate`` names, so that no method is open by omission, and in a stream slot."""
    if handler.stream_stream is not None:
        behavior = handler.stream_stream

        def both(requests: Iterator[Any], context: grpc.ServicerContext) -> Iterator[Any]:
            with _answering(method, context, authenticate, streams):
                yield from behavior(requests, context)

        return grpc.stream_stream_rpc_method_handler(
            both, handler.request_deserializer, handler.response_serializer
        )
    unary_reply = handler.stream_unary
    assert unary_reply is not None  # a handler has one behaviour; the other three are None

    def one(requests: Iterator[Any], context: grpc.ServicerContext) -> Any:
        with _answering(method, context, authenticate, streams):
            return unary_reply(requests, context)

    return grpc.stream_unary_rpc_method_handler(
        one, handler.request_deserializer, handler.response_serializer
    )


class ErrorInterceptor(grpc.ServerInterceptor):  # type: ignore[type-arg]
    """Maps what unary and server-streaming handlers raise to statuses; handlers never abort.

    With ``authenticate``, every call is refused UNAUTHENTICATED before its handler unless the
    caller can be named, and the handler runs with that principal bound. With ``streams``, every
    call but a unary one holds one of its slots while it lasts.
    """

    def __init__(
        self, authenticate: Authenticate | None = None, streams: Admission | None = None
    ) -> None:
        self.authenticate = authenticate
        self.streams = streams

    def intercept_service(
        self,
        continuation: Callable[[grpc.HandlerCallDetails], grpc.RpcMethodHandler | None],  # type: ignore[type-arg]
        handler_call_details: grpc.HandlerCallDetails,
    ) -> grpc.RpcMethodHandler | None:  # type: ignore[type-arg]
        handler = continuation(handler_call_details)
        if handler is None:
            return None
        method = handler_call_details.method
        if handler.unary_unary is not None:
            return grpc.unary_unary_rpc_method_handler(
                _unary(handler.unary_unary, method, self.authenticate),
                request_deserializer=_decoding(handler.request_deserializer),
                response_serializer=handler.response_serializer,
            )
        if handler.unary_stream is not None:
            return grpc.unary_stream_rpc_method_handler(
                _streaming(handler.unary_stream, method, self.authenticate, self.streams),
                request_deserializer=_decoding(handler.request_deserializer),
                response_serializer=handler.response_serializer,
            )
        # client streaming (reflection's): authenticated and counted too
        return _streamed_requests(handler, method, self.authenticate, self.streams)
