"""The SDK's channel: gRPC retries UNAVAILABLE with backoff from the service config and nothing
else, a default deadline applies to every call, and credentials make the channel secure.

Against an in-process gRPC server on loopback whose ModelInfo fails as each test says."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from concurrent import futures
from pathlib import Path

import grpc
import pytest

from ling.translator.v1 import translator_pb2
from ling_client import ChannelSettings, Retry, TranslatorClient, trainer_channel

QUICK = Retry(attempts=5, initial_backoff=0.01, max_backoff=0.05)


class Flaky:
    """ModelInfo that fails with ``code`` ``failures`` times, then answers; counts calls."""

    def __init__(self) -> None:
        self.code = grpc.StatusCode.UNAVAILABLE
        self.failures = 0
        self.delay = 0.0
        self.calls = 0
        self.lock = threading.Lock()

    def model_info(
        self, request: translator_pb2.ModelInfoRequest, context: grpc.ServicerContext
    ) -> translator_pb2.ModelInfoResponse:
        with self.lock:
            self.calls += 1
            failing = self.calls <= self.failures
        time.sleep(self.delay)
        if failing:
            context.abort(self.code, f"failure {self.calls}")
        return translator_pb2.ModelInfoResponse(version=7)

    def learn(
        self, request: translator_pb2.LearnRequest, context: grpc.ServicerContext
    ) -> translator_pb2.LearnResponse:
        with self.lock:
            self.calls += 1
        context.abort(self.code, f"failure {self.calls}")


@pytest.fixture
def flaky() -> Iterator[tuple[Flaky, str]]:
    behaviour = Flaky()
    handler = grpc.unary_unary_rpc_method_handler(
        behaviour.model_info,
        request_deserializer=translator_pb2.ModelInfoRequest.FromString,
        response_serializer=translator_pb2.ModelInfoResponse.SerializeToString,
    )
    learn = grpc.unary_unary_rpc_method_handler(
        behaviour.learn,
        request_deserializer=translator_pb2.LearnRequest.FromString,
        response_serializer=translator_pb2.LearnResponse.SerializeToString,
    )
    service = translator_pb2.DESCRIPTOR.services_by_name["TranslatorService"].full_name
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    server.add_generic_rpc_handlers(
        (grpc.method_handlers_generic_handler(service, {"ModelInfo": handler, "Learn": learn}),)
    )
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    yield behaviour, f"127.0.0.1:{port}"
    server.stop(grace=None)


def test_unavailable_is_retried_until_it_answers(flaky: tuple[Flaky, str]) -> None:
    behaviour, address = flaky
    behaviour.failures = 3
    with TranslatorClient(address, ChannelSettings(retry=QUICK)) as client:
        assert client.model_info().version == 7
    assert behaviour.calls == 4


def test_retries_stop_after_the_attempts_and_the_caller_sees_the_rpc_error(
    flaky: tuple[Flaky, str],
) -> None:
    behaviour, address = flaky
    behaviour.failures = 10
    with (
        TranslatorClient(address, ChannelSettings(retry=QUICK)) as client,
        pytest.raises(grpc.RpcError) as caught,
    ):
        client.model_info()
    assert caught.value.code() == grpc.StatusCode.UNAVAILABLE
    assert behaviour.calls == QUICK.attempts


def test_a_call_that_must_not_run_twice_is_not_retried(flaky: tuple[Flaky, str]) -> None:
    behaviour, address = flaky
    with (
        TranslatorClient(address, ChannelSettings(retry=QUICK)) as client,
        pytest.raises(grpc.RpcError) as caught,
    ):
        client.learn([("go to the fridge", "F fridge")])
    assert caught.value.code() == grpc.StatusCode.UNAVAILABLE
    assert behaviour.calls == 1  # Learn queues its pairs: a second try would queue them again


@pytest.mark.parametrize(
    "code", [grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.FAILED_PRECONDITION]
)
def test_other_codes_reach_the_caller_at_once(
    flaky: tuple[Flaky, str], code: grpc.StatusCode
) -> None:
    behaviour, address = flaky
    behaviour.code, behaviour.failures = code, 1
    with TranslatorClient(address, ChannelSettings(retry=QUICK)) as client:
        with pytest.raises(grpc.RpcError) as caught:
            client.model_info()
        assert caught.value.code() == code
        assert client.model_info().version == 7
    assert behaviour.calls == 2


def test_without_a_retry_policy_unavailable_fails_the_first_time(
    flaky: tuple[Flaky, str],
) -> None:
    behaviour, address = flaky
    behaviour.failures = 1
    with (
        TranslatorClient(address, ChannelSettings(retry=None)) as client,
        pytest.raises(grpc.RpcError),
    ):
        client.model_info()
    assert behaviour.calls == 1


def test_the_default_deadline_applies_and_a_call_may_give_its_own(
    flaky: tuple[Flaky, str],
) -> None:
    behaviour, address = flaky
    behaviour.delay = 0.5
    with TranslatorClient(address, ChannelSettings(timeout=0.1)) as client:
        with pytest.raises(grpc.RpcError) as caught:
            client.model_info()
        assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
        assert client.model_info(timeout=5).version == 7


def test_credentials_dial_a_secure_channel(flaky: tuple[Flaky, str]) -> None:
    behaviour, address = flaky
    secure = ChannelSettings(credentials=grpc.ssl_channel_credentials(), retry=None, timeout=5)
    with TranslatorClient(address, secure) as client, pytest.raises(grpc.RpcError) as caught:
        client.model_info()  # a TLS handshake with a plaintext server
    assert caught.value.code() == grpc.StatusCode.UNAVAILABLE
    assert behaviour.calls == 0


@pytest.mark.parametrize(
    "policy",
    [
        {"attempts": 1},
        {"attempts": 6},
        {"initial_backoff": 0.0},
        {"initial_backoff": 2.0, "max_backoff": 1.0},
        {"multiplier": 0.5},
    ],
)
def test_a_retry_policy_grpc_would_reject_is_refused_here(policy: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        Retry(**policy)  # type: ignore[arg-type]


def test_a_trainers_script_needs_a_token(fleet_pki: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("LING_TOKEN", raising=False)
    with pytest.raises(ValueError, match="LING_TOKEN"):
        trainer_channel()
    monkeypatch.setenv("LING_TOKEN", "t")
    assert trainer_channel(pki_dir=fleet_pki).credentials is not None
