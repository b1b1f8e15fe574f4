"""Streams never starve unary calls: the knowledge service as its own process, with more Watch
streams open than it has workers for unary calls, still answers Put, List and the health check
at once; the next stream past a limit (the caller's, the server's) is RESOURCE_EXHAUSTED, and a
cancelled stream's slot admits another."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import grpc
import pytest

from ling.healthcheck import grpc_problem
from ling.knowledge.v1 import knowledge_pb2
from ling.waiting import poll
from ling_client import ChannelSettings, KnowledgeClient
from ling_tools.launcher import free_port

from .conftest import operator, start_service, stop_service, wait_serving

pytestmark = pytest.mark.slow
SERVICE = "ling.knowledge.v1.KnowledgeService"
WORKERS, STREAMS, PER_CALLER = 2, 6, 2
#: The trainers whose streams fill the server, PER_CALLER each.
TRAINERS = [f"t{n}" for n in range(STREAMS // PER_CALLER)]
#: Seconds a unary call may take while the streams are open: it answers at once, or it hangs.
PROMPT_S = 3.0


@dataclass
class Knowledge:
    address: str
    client: Callable[[str], KnowledgeClient]  # a trainer's client of fleet home


@pytest.fixture(scope="module")
def knowledge(
    tmp_path_factory: pytest.TempPathFactory, channel: Callable[..., ChannelSettings]
) -> Iterator[Knowledge]:
    folder = tmp_path_factory.mktemp("knowledge-streams")
    address = f"127.0.0.1:{free_port()}"
    log = folder / "knowledge.log"
    process = start_service(
        "knowledge",
        {
            "LING_GRPC_ADDRESS": address,
            "LING_KNOWLEDGE_DB": str(folder / "knowledge.db"),
            "LING_GRPC_WORKERS": str(WORKERS),
            "LING_GRPC_STREAMS": str(STREAMS),
            "LING_GRPC_STREAMS_PER_CALLER": str(PER_CALLER),
        },
        log,
    )
    clients: list[KnowledgeClient] = []

    def client(trainer: str) -> KnowledgeClient:
        clients.append(KnowledgeClient(address, channel(trainer=trainer, fleet="home")))
        return clients[-1]

    try:
        wait_serving(address, process, log, SERVICE, deadline_s=30)
        yield Knowledge(address, client)
    finally:
        code = stop_service(process)
        for each in clients:
            each.close()
    assert code == 0, log.read_text()
    assert "Traceback" not in Path(log).read_text()


def opened(client: KnowledgeClient) -> grpc.CallIterator[knowledge_pb2.WatchResponse]:
    """A Watch stream asked for: admitted or refused, as reading it shows."""
    stream = client.watch()
    stream.initial_metadata()
    return stream


def refusal(stream: grpc.CallIterator[knowledge_pb2.WatchResponse]) -> grpc.RpcError:
    with pytest.raises(grpc.RpcError) as refused:
        next(iter(stream))
    return refused.value


_puts = itertools.count()


def put(client: KnowledgeClient, trainer: str) -> str:
    """A new entry of ``trainer`` put at once (within PROMPT_S); its command."""
    command = f"go to the kitchen {next(_puts)}"
    started = time.monotonic()
    entry = knowledge_pb2.KnowledgeEntry(
        command=command, formula="F table", trainer=trainer, fleet="home"
    )
    assert client.put(entry, timeout=PROMPT_S).created
    assert time.monotonic() - started < PROMPT_S
    return command


def admitted(
    client: KnowledgeClient, trainer: str
) -> grpc.CallIterator[knowledge_pb2.WatchResponse]:
    """A Watch stream of ``trainer``'s that the server admitted (it shows their next put),
    once a slot is free: a stream cancelled just before gives its slot back a moment later."""

    def attempt(_: float) -> grpc.CallIterator[knowledge_pb2.WatchResponse] | None:
        stream = opened(client)
        command = put(client, trainer)
        try:
            while next(iter(stream)).change.entry.command != command:
                pass
        except grpc.RpcError as exc:
            assert exc.code() == grpc.StatusCode.RESOURCE_EXHAUSTED, exc
            return None
        return stream

    stream = poll(attempt, 10)
    assert stream is not None, "no stream slot became free"
    return stream


def test_unary_calls_answer_while_streams_hold_more_workers_than_they_have(
    knowledge: Knowledge,
) -> None:
    clients = {trainer: knowledge.client(trainer) for trainer in TRAINERS}
    streams = [admitted(c, t) for t, c in clients.items() for _ in range(PER_CALLER)]
    try:
        ann = clients[TRAINERS[0]]
        commands = {put(ann, TRAINERS[0]) for _ in range(WORKERS * 3)}  # more than the workers
        listed = ann.list(knowledge_pb2.ListRequest(page_size=1000), timeout=PROMPT_S)
        assert commands <= {e.command for e in listed.entries}
        assert grpc_problem(knowledge.address, SERVICE, PROMPT_S, operator()) is None
    finally:
        for stream in streams:
            stream.cancel()  # type: ignore[no-untyped-call]


def test_the_next_stream_past_a_limit_is_refused_and_a_freed_slot_admits_one(
    knowledge: Knowledge,
) -> None:
    clients = {trainer: knowledge.client(trainer) for trainer in TRAINERS}
    held = {t: [admitted(c, t) for _ in range(PER_CALLER)] for t, c in clients.items()}
    try:
        mine = refusal(opened(clients[TRAINERS[0]]))
        assert mine.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        assert mine.details() == (
            f"trainer {TRAINERS[0]} of fleet home holds {PER_CALLER} streams open, as many as "
            "one caller may (LING_GRPC_STREAMS_PER_CALLER); end one first"
        )
        full = refusal(opened(knowledge.client("newcomer")))
        assert full.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        assert full.details() == (
            f"the server holds {STREAMS} streams open, as many as it may at once "
            "(LING_GRPC_STREAMS); try again when one has ended"
        )
        held[TRAINERS[0]].pop().cancel()  # type: ignore[no-untyped-call]
        held[TRAINERS[0]].append(admitted(clients[TRAINERS[0]], TRAINERS[0]))
    finally:
        for streams in held.values():
            for stream in streams:
                stream.cancel()  # type: ignore[no-untyped-call]
