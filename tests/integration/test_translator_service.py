"""The translator service as its own process: gRPC, health, the Zenoh queryable, learning."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import grpc
import pytest
import zenoh
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from ling.bus import PROTOBUF
from ling.gltl.parser import parse
from ling.knowledge.v1 import knowledge_pb2
from ling.translator.v1 import translator_pb2
from ling.waiting import poll, wait_until
from ling_client import ChannelSettings, TranslatorClient, field_violations
from ling_tools.launcher import free_port

from .conftest import start_service, stop_service, wait_serving

pytestmark = pytest.mark.slow


@pytest.fixture
def service(
    tiny_model: Path,
    endpoint: str,
    client_session: zenoh.Session,
    tmp_path: Path,
    channel: Callable[..., ChannelSettings],
) -> Iterator[tuple[TranslatorClient, Path]]:
    address = f"127.0.0.1:{free_port()}"
    log = tmp_path / "translator.log"
    process = start_service(
        "translator",
        {
            "LING_TRANSLATOR_CHECKPOINT": str(tiny_model),
            "LING_GRPC_ADDRESS": address,
            "LING_ZENOH_CONNECT": endpoint,
        },
        log,
    )
    client = TranslatorClient(address, channel(identity="learner"))  # may Learn
    wait_serving(address, process, log)
    try:
        yield client, log
    finally:
        client.close()
        assert stop_service(process) == 0, log.read_text()
        assert "Traceback" not in log.read_text()


def wait_for_version(client: TranslatorClient, version: int) -> None:
    came = wait_until(lambda: client.model_info().version >= version, 120, interval=0.2)
    assert came, f"model version {version} never came"


def test_translate_and_bad_requests(
    service: tuple[TranslatorClient, Path],
) -> None:
    client, _ = service
    reply = client.translate(
        translator_pb2.TranslateRequest(
            text="go to the kitchen island", propositions=["table", "fridge"], top_k=3
        )
    )
    assert 1 <= len(reply.candidates) <= 3
    for candidate in reply.candidates:
        parse(candidate.formula)
    assert reply.kind == translator_pb2.UTTERANCE_KIND_INSTRUCTION
    praise = client.translate(translator_pb2.TranslateRequest(text="good job!"))
    assert praise.kind == translator_pb2.UTTERANCE_KIND_PRAISE
    for bad, field in (
        (translator_pb2.TranslateRequest(text=""), "text"),
        (translator_pb2.TranslateRequest(text="x" * 1001), "text"),
        (translator_pb2.TranslateRequest(text="go", top_k=99), "top_k"),
        (
            translator_pb2.TranslateRequest(text="go", propositions=["Kitchen Island"]),
            "propositions[0]",
        ),
        (
            translator_pb2.TranslateRequest(text="go", praise_examples=["yes", " "]),
            "praise_examples[1]",
        ),
        (translator_pb2.TranslateRequest(text="go", blame_examples=["no"] * 11), "blame_examples"),
    ):
        with pytest.raises(grpc.RpcError) as error:
            client.translate(bad)
        assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        assert list(field_violations(error.value)) == [field]
        assert error.value.details()
    info = client.model_info()
    assert info.version == 1 and info.parameters > 0


def test_learn_over_grpc_and_from_the_fleet(
    service: tuple[TranslatorClient, Path],
    client_session: zenoh.Session,
) -> None:
    client, log = service
    with pytest.raises(grpc.RpcError) as error:
        client.learn([("go", "F (")])
    assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert list(field_violations(error.value)) == ["pairs[0].formula"]
    response = client.learn([("visit the charger", "F charger")])
    assert response.target_version == 2
    wait_for_version(client, 2)
    change = knowledge_pb2.KnowledgeChange(
        kind=knowledge_pb2.CHANGE_KIND_PUT,
        entry=(
            knowledge_pb2.KnowledgeEntry(
                command="patrol the window", formula="G F window", scope=knowledge_pb2.SCOPE_FLEET
            )
        ),
    )
    client_session.put("ling/v1/knowledge/changes", change.SerializeToString(), encoding=PROTOBUF)
    wait_for_version(client, 3)
    assert "learning the fleet's 'patrol the window'" in log.read_text()


def test_zenoh_queryable(
    service: tuple[TranslatorClient, Path],
    client_session: zenoh.Session,
) -> None:
    request = translator_pb2.TranslateRequest(text="never touch the oven", propositions=["oven"])

    def answered(_: float) -> list[zenoh.Reply] | None:
        replies = client_session.get(
            "ling/v1/translator/translate", payload=request.SerializeToString(), timeout=1
        )
        return list(replies) or None  # routing to a new peer takes a moment

    replies = poll(answered, 20) or []
    assert len(replies) == 1 and replies[0].ok is not None
    response = translator_pb2.TranslateResponse.FromString(replies[0].ok.payload.to_bytes())
    assert response.candidates
    bad = list(
        client_session.get(
            "ling/v1/translator/translate",
            payload=translator_pb2.TranslateRequest().SerializeToString(),
            timeout=10,
        )
    )
    assert bad[0].err is not None and "empty" in bad[0].err.payload.to_string()


def test_reflection_is_off_unless_enabled(service: tuple[TranslatorClient, Path]) -> None:
    client, _ = service
    reflection = reflection_pb2_grpc.ServerReflectionStub(client.channel)
    replies = reflection.ServerReflectionInfo(
        iter([reflection_pb2.ServerReflectionRequest(list_services="")])
    )
    with pytest.raises(grpc.RpcError) as caught:
        next(replies)
    assert caught.value.code() == grpc.StatusCode.UNIMPLEMENTED
