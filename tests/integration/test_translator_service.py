"""The translator service as its own process: gRPC, health, the Zenoh queryable, learning; a
knowledge service process beside it, which the translator asks before it learns a change."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path

import grpc
import pytest
import zenoh
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from ling.bus import CHANGES_KEY, PROTOBUF
from ling.gltl.parser import parse
from ling.knowledge.v1 import knowledge_pb2
from ling.translator.v1 import translator_pb2
from ling.waiting import poll, wait_until
from ling_client import ChannelSettings, KnowledgeClient, TranslatorClient, field_violations
from ling_tools.launcher import free_port
from translator.shelf import digest

from .conftest import start_service, stop_service, wait_serving

pytestmark = pytest.mark.slow


@pytest.fixture
def knowledge(
    endpoint: str,
    client_session: zenoh.Session,
    tmp_path: Path,
    channel: Callable[..., ChannelSettings],
) -> Iterator[KnowledgeClient]:
    address = f"127.0.0.1:{free_port()}"
    log = tmp_path / "knowledge.log"
    process = start_service(
        "knowledge",
        {
            "LING_GRPC_ADDRESS": address,
            "LING_ZENOH_CONNECT": endpoint,
            "LING_KNOWLEDGE_DB": str(tmp_path / "knowledge.db"),
        },
        log,
    )
    client = KnowledgeClient(address, channel(identity="learner"))  # puts for any trainer
    wait_serving(address, process, log)
    try:
        yield client
    finally:
        client.close()
        assert stop_service(process) == 0, log.read_text()
        assert "Traceback" not in log.read_text()


@contextlib.contextmanager
def translator(
    model: Path,
    endpoint: str,
    knowledge: KnowledgeClient,
    folder: Path,
    channel: Callable[..., ChannelSettings],
) -> Iterator[tuple[TranslatorClient, Path]]:
    """A translator process serving ``model``, saving what it learns in ``folder``/learned."""
    address = f"127.0.0.1:{free_port()}"
    log = folder / "translator.log"
    process = start_service(
        "translator",
        {
            "LING_TRANSLATOR_CHECKPOINT": str(model),
            "LING_TRANSLATOR_MODELS": str(folder / "learned"),
            "LING_GRPC_ADDRESS": address,
            "LING_ZENOH_CONNECT": endpoint,
            "LING_KNOWLEDGE_ADDRESS": knowledge.address,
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


@pytest.fixture
def service(
    tiny_model: Path,
    endpoint: str,
    client_session: zenoh.Session,
    knowledge: KnowledgeClient,
    tmp_path: Path,
    channel: Callable[..., ChannelSettings],
) -> Iterator[tuple[TranslatorClient, Path]]:
    with translator(tiny_model, endpoint, knowledge, tmp_path, channel) as served:
        yield served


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


def entry(command: str, formula: str, shared: bool) -> knowledge_pb2.KnowledgeEntry:
    return knowledge_pb2.KnowledgeEntry(
        command=command,
        formula=formula,
        environment="living_room",
        trainer="alice",
        robot="kuri-1",
        fleet="home",
        scope=knowledge_pb2.SCOPE_FLEET if shared else knowledge_pb2.SCOPE_PRIVATE,
    )


def forge(session: zenoh.Session, forged: knowledge_pb2.KnowledgeEntry) -> None:
    """What a plain Zenoh client can do: publish a change that says an entry is shared."""
    change = knowledge_pb2.KnowledgeChange(kind=knowledge_pb2.CHANGE_KIND_PUT, entry=forged)
    session.put(CHANGES_KEY, change.SerializeToString(), encoding=PROTOBUF)


def test_learn_over_grpc_and_from_the_fleet_only_what_knowledge_confirms(
    service: tuple[TranslatorClient, Path],
    knowledge: KnowledgeClient,
    client_session: zenoh.Session,
    channel: Callable[..., ChannelSettings],
) -> None:
    client, log = service
    with pytest.raises(grpc.RpcError) as error:
        client.learn([("go", "F (")])
    assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert list(field_violations(error.value)) == ["pairs[0].formula"]
    with pytest.raises(grpc.RpcError) as error:  # refused now, not failed in the background
        client.learn([("visit the charger", "F charger"), ("go to the table", "F oven")])
    assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert field_violations(error.value) == {
        "pairs[1].formula": "'F oven' uses a proposition that 'go to the table' never mentions"
    }
    response = client.learn([("visit the charger", "F charger")])
    assert response.target_version == 2
    wait_for_version(client, 2)
    # forged changes: an entry knowledge does not hold, a private one said to be shared, and a
    # shared one with another formula than the store's; none is learned, each warned of once
    oven = entry("stay away from the oven", "F oven", shared=True)
    forge(client_session, under("made-up-1", oven))
    private = knowledge.put(entry("watch the table", "G F table", shared=False)).entry
    forge(client_session, under(private.id, oven))
    shared = knowledge.put(entry("go to the fridge", "F fridge", shared=True)).entry
    unvouched = f"entry {shared.id!r} not learned yet: no other trainer confirmed it"
    assert wait_until(lambda: unvouched in log.read_text(), 30, interval=0.1), log.read_text()
    assert client.model_info().version == 2  # one trainer alone does not teach every fleet
    with KnowledgeClient(knowledge.address, channel("bob")) as bob:
        bob.confirm(shared.id)
    wait_for_version(client, 3)  # the real shared entry is learned once another vouched for it
    forge(client_session, under(shared.id, oven))
    reasons = (
        "entry 'made-up-1' not learned: no such entry (NOT_FOUND)",
        f"entry {private.id!r} not learned: it is not shared",
        f"entry {shared.id!r} not learned: the store holds 'go to the fridge' -> F fridge",
    )
    warned = wait_until(lambda: all(r in log.read_text() for r in reasons), 30, interval=0.1)
    assert warned, log.read_text()
    text = log.read_text()
    assert [text.count(r) for r in reasons] == [1, 1, 1]
    assert "learning the fleet's 'go to the fridge' -> F fridge" in text
    assert client.model_info().version == 3 and not client.model_info().learning
    stored = knowledge.get(shared.id)
    assert stored.entry.id == shared.id and stored.trusted
    with pytest.raises(grpc.RpcError) as missing:
        knowledge.get("made-up-1")
    assert missing.value.code() == grpc.StatusCode.NOT_FOUND


def test_what_it_learned_outlives_a_restart_and_what_the_fleet_taught_reaches_a_new_replica(
    tiny_model: Path,
    endpoint: str,
    client_session: zenoh.Session,
    knowledge: KnowledgeClient,
    tmp_path: Path,
    channel: Callable[..., ChannelSettings],
) -> None:
    base = digest(tiny_model)
    ask = translator_pb2.TranslateRequest(text="visit the charger", propositions=["charger"])
    first, fresh = tmp_path / "first", tmp_path / "fresh"
    for folder in (first, fresh):
        folder.mkdir()
    shared = knowledge.put(entry("go to the fridge", "F fridge", shared=True)).entry
    with translator(tiny_model, endpoint, knowledge, first, channel) as (client, _):
        client.learn([("visit the charger", "F charger")])
        wait_for_version(client, 2)
        with KnowledgeClient(knowledge.address, channel("bob")) as bob:
            bob.confirm(shared.id)  # heard on the bus: learned as it runs
        wait_for_version(client, 3)
        learned = client.model_info()
        assert (learned.base, learned.learned_pairs) == (base, 2)
        answer = client.translate(ask)
    with translator(tiny_model, endpoint, knowledge, first, channel) as (client, log):
        again = client.model_info()
        assert (again.version, again.base, again.learned_pairs) == (3, base, 2)
        assert client.translate(ask) == answer  # the same weights
        replayed = "knowledge vouches for 1 entries; learning the 0 this model lacks"
        assert wait_until(lambda: replayed in log.read_text(), 30, interval=0.1)
    with translator(tiny_model, endpoint, knowledge, fresh, channel) as (client, log):
        wait_for_version(client, 2)  # the replay: only what knowledge holds
        replica = client.model_info()
        assert (replica.base, replica.learned_pairs) == (base, 1)
        assert "learning the 1 this model lacks" in log.read_text()
    assert [p.name for p in (fresh / "learned").iterdir()] == [f"{base}-v000002.pt"]


def under(entry_id: str, forged: knowledge_pb2.KnowledgeEntry) -> knowledge_pb2.KnowledgeEntry:
    """The entry under the id ``entry_id``."""
    copy = knowledge_pb2.KnowledgeEntry()
    copy.CopyFrom(forged)
    copy.id = entry_id
    return copy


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
    junk = list(client_session.get("ling/v1/translator/translate", payload=b"\xff\x00", timeout=10))
    assert junk[0].err is not None and "not a TranslateRequest" in junk[0].err.payload.to_string()


def test_reflection_is_off_unless_enabled(service: tuple[TranslatorClient, Path]) -> None:
    client, _ = service
    reflection = reflection_pb2_grpc.ServerReflectionStub(client.channel)
    replies = reflection.ServerReflectionInfo(
        iter([reflection_pb2.ServerReflectionRequest(list_services="")])
    )
    with pytest.raises(grpc.RpcError) as caught:
        next(replies)
    assert caught.value.code() == grpc.StatusCode.UNIMPLEMENTED
