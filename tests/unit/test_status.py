"""The error interceptor on a real gRPC server on loopback: domain errors become their codes
with BadRequest details, anything else INTERNAL without a traceback, streams included."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from concurrent import futures

import grpc
import pytest
from grpc_health.v1 import health_pb2

from ling.errors import (
    DomainError,
    FailedPrecondition,
    InvalidArgument,
    NotFound,
    quote,
    within,
)
from ling.limits import MAX_TEXT, check_id, check_range, check_text
from ling.status import CODES, ErrorInterceptor, field_violations

SERVICE = "test.Errors"
Raise = Callable[[], object]


class Handlers(grpc.GenericRpcHandler):  # type: ignore[type-arg]
    """``Call`` runs the test's ``fail`` and echoes the request; ``Stream`` yields two
    messages first."""

    def __init__(self) -> None:
        self.fail: Raise = lambda: None

    def service(
        self, handler_call_details: grpc.HandlerCallDetails
    ) -> grpc.RpcMethodHandler | None:  # type: ignore[type-arg]
        if handler_call_details.method == f"/{SERVICE}/Call":
            return grpc.unary_unary_rpc_method_handler(self._call)
        if handler_call_details.method == f"/{SERVICE}/Stream":
            return grpc.unary_stream_rpc_method_handler(self._stream)
        if handler_call_details.method == f"/{SERVICE}/Parse":  # a protobuf request
            return grpc.unary_unary_rpc_method_handler(
                lambda request, context: request,
                request_deserializer=health_pb2.HealthCheckRequest.FromString,
                response_serializer=health_pb2.HealthCheckRequest.SerializeToString,
            )
        return None

    def _call(self, request: bytes, context: grpc.ServicerContext) -> bytes:
        self.fail()
        return request

    def _stream(self, request: bytes, context: grpc.ServicerContext) -> Iterator[bytes]:
        yield b"one"
        yield b"two"
        self.fail()


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[Handlers, grpc.Channel]]:
    handlers = Handlers()
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=2), interceptors=[ErrorInterceptor()]
    )
    server.add_generic_rpc_handlers((handlers,))
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    grpc.channel_ready_future(channel).result(timeout=10)
    try:
        yield handlers, channel
    finally:
        channel.close()
        server.stop(grace=None)


def call(served: tuple[Handlers, grpc.Channel], fail: Raise) -> grpc.RpcError:
    handlers, channel = served
    handlers.fail = fail
    with pytest.raises(grpc.RpcError) as caught:
        channel.unary_unary(f"/{SERVICE}/Call", None, None)(b"ping", timeout=10)
    return caught.value


def raising(error: Exception) -> Raise:
    def fail() -> None:
        raise error

    return fail


def code(error: grpc.RpcError) -> grpc.StatusCode:
    assert isinstance(error, grpc.Call)
    return error.code()


def details(error: grpc.RpcError) -> str:
    assert isinstance(error, grpc.Call)
    return error.details()


def test_a_call_that_succeeds_is_untouched(served: tuple[Handlers, grpc.Channel]) -> None:
    handlers, channel = served
    handlers.fail = lambda: None
    assert channel.unary_unary(f"/{SERVICE}/Call", None, None)(b"ping", timeout=10) == b"ping"


@pytest.mark.parametrize("cls", [c for c in CODES if c is not InvalidArgument])
def test_each_domain_error_gets_its_code_and_message(
    served: tuple[Handlers, grpc.Channel], cls: type[DomainError]
) -> None:
    error = call(served, raising(cls("the reason")))
    assert code(error) == CODES[cls]
    assert details(error) == "the reason"
    assert field_violations(error) == {}


def test_a_service_s_own_subclass_keeps_its_parent_s_code(
    served: tuple[Handlers, grpc.Channel],
) -> None:
    class UnknownSession(NotFound):
        pass

    assert code(call(served, raising(UnknownSession("no session 'x'")))) == (
        grpc.StatusCode.NOT_FOUND
    )


def test_invalid_argument_names_the_field_in_bad_request_details(
    served: tuple[Handlers, grpc.Channel],
) -> None:
    def fail() -> None:
        with within("pairs[2]"):
            check_text("text", "x" * (MAX_TEXT + 1))

    error = call(served, fail)
    assert code(error) == grpc.StatusCode.INVALID_ARGUMENT
    assert field_violations(error) == {
        "pairs[2].text": "has 1,001 characters; at most 1,000 are allowed"
    }
    assert details(error) == "pairs[2].text: has 1,001 characters; at most 1,000 are allowed"


def test_a_long_input_is_quoted_cut(served: tuple[Handlers, grpc.Channel]) -> None:
    error = call(served, lambda: check_id("a/" * 5_000, "robot_id"))
    assert set(field_violations(error)) == {"robot_id"}
    assert len(details(error)) < 300 and "10,000 characters" in details(error)
    assert quote("short") == "'short'"


def test_any_other_exception_is_internal_without_its_traceback(
    served: tuple[Handlers, grpc.Channel], caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.ERROR, logger="ling.status"):
        error = call(served, raising(KeyError("secret/path/of/the/server")))
    assert code(error) == grpc.StatusCode.INTERNAL
    assert "secret" not in details(error) and "Traceback" not in details(error)
    assert f"/{SERVICE}/Call" in details(error)
    [record] = [r for r in caplog.records if r.name == "ling.status"]
    assert record.exc_info is not None and record.exc_info[0] is KeyError


def test_a_stream_sends_what_it_yielded_then_the_error_s_status(
    served: tuple[Handlers, grpc.Channel],
) -> None:
    handlers, channel = served
    for fail, expected in (
        (
            raising(FailedPrecondition("the session is finished")),
            grpc.StatusCode.FAILED_PRECONDITION,
        ),
        (lambda: check_range("k", 0, 1, 50), grpc.StatusCode.INVALID_ARGUMENT),
        (raising(RuntimeError("bug")), grpc.StatusCode.INTERNAL),
    ):
        handlers.fail = fail
        received = []
        with pytest.raises(grpc.RpcError) as caught:
            for message in channel.unary_stream(f"/{SERVICE}/Stream", None, None)(b"", timeout=10):
                received.append(message)
        assert received == [b"one", b"two"]
        assert code(caught.value) == expected
    assert field_violations(caught.value) == {}


def test_field_violations_of_a_stream_name_the_field(
    served: tuple[Handlers, grpc.Channel],
) -> None:
    handlers, channel = served
    handlers.fail = lambda: check_range("k", 0, 1, 50)
    with pytest.raises(grpc.RpcError) as caught:
        list(channel.unary_stream(f"/{SERVICE}/Stream", None, None)(b"", timeout=10))
    assert field_violations(caught.value) == {"k": "must lie in [1, 50], not 0"}


def test_a_request_that_does_not_parse_is_invalid_argument_without_a_traceback(
    served: tuple[Handlers, grpc.Channel], caplog: pytest.LogCaptureFixture
) -> None:
    _, channel = served
    parse = channel.unary_unary(f"/{SERVICE}/Parse", None, None)
    valid = health_pb2.HealthCheckRequest(service="x").SerializeToString()
    assert parse(valid, timeout=10) == valid
    with caplog.at_level(logging.DEBUG), pytest.raises(grpc.RpcError) as caught:
        parse(b"\x08", timeout=10)  # a varint field's tag, and no value
    assert code(caught.value) == grpc.StatusCode.INVALID_ARGUMENT
    (said,) = field_violations(caught.value).values()
    assert said.startswith("is not a grpc.health.v1.HealthCheckRequest message")
    assert not [r for r in caplog.records if r.exc_info is not None]
