"""The knowledge service as its own process, over real gRPC and Zenoh, on SQLite and on Redis."""

from __future__ import annotations

import queue
import subprocess
import sys
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import grpc
import pytest
import zenoh
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from ling.bus import CHANGES_KEY, BusConfig, open_session
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling.security import tokens
from ling.waiting import poll
from ling_client import ChannelSettings, KnowledgeClient, field_violations
from ling_tools import cli, demo
from ling_tools.launcher import free_port

from .conftest import router, start_service, stop_service, wait_serving
from .test_knowledge_store import REDIS_URL, redis_prefix

pytestmark = pytest.mark.slow
SERVICE = "ling.knowledge.v1.KnowledgeService"
INVALID = "INVALID_ARGUMENT"
CHANGES = CHANGES_KEY
#: The service's LING_KNOWLEDGE_TRAINER_ENTRIES: each test's own trainers put fewer entries.
QUOTA = 5


@dataclass
class Service:
    address: str
    stub: knowledge_pb2_grpc.KnowledgeServiceStub
    channel: grpc.Channel
    session: zenoh.Session
    published: queue.Queue[bytes]
    log: Path


@pytest.fixture(scope="module", params=["sqlite", "redis"])
def service(
    request: pytest.FixtureRequest,
    tmp_path_factory: pytest.TempPathFactory,
    channel: Callable[..., ChannelSettings],
) -> Iterator[Service]:
    """One service process per backend, joined to a Zenoh session of the test's own."""
    folder = tmp_path_factory.mktemp(f"knowledge-{request.param}")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    address = f"127.0.0.1:{free_port()}"
    published: queue.Queue[bytes] = queue.Queue()
    with (
        redis_prefix() as prefix,
        open_session(BusConfig(mode="router", listen=(endpoint,)), router()) as session,
    ):
        subscriber = session.declare_subscriber(
            CHANGES, lambda sample: published.put(sample.payload.to_bytes())
        )
        backend = (
            {"LING_KNOWLEDGE_DB": str(folder / "knowledge.db")}
            if request.param == "sqlite"
            else {"LING_REDIS_URL": REDIS_URL, "LING_KNOWLEDGE_REDIS_PREFIX": prefix}
        )
        log = folder / "knowledge.log"
        process = start_service(
            "knowledge",
            {
                "LING_GRPC_ADDRESS": address,
                "LING_ZENOH_CONNECT": endpoint,
                "LING_GRPC_REFLECTION": "true",
                "LING_KNOWLEDGE_TRAINER_ENTRIES": str(QUOTA),
                **backend,
            },
            log,
        )
        client = KnowledgeClient(address, channel(identity="learner"))  # acts for any trainer
        try:
            wait_serving(address, process, log, SERVICE, deadline_s=30)
            yield Service(address, client.stub, client.channel, session, published, log)
            watch = client.watch()
            watch.initial_metadata()  # subscribed
        finally:
            code = stop_service(process)
            client.close()
            subscriber.undeclare()
        assert code == 0, log.read_text()
        assert list(watch) == []  # the stream ended cleanly when the server stopped
        assert "Traceback" not in log.read_text()


def entry(
    command: str, formula: str, trainer: str, fleet: str, shared: bool = False
) -> knowledge_pb2.KnowledgeEntry:
    return knowledge_pb2.KnowledgeEntry(
        command=command,
        formula=formula,
        environment="living_room",
        trainer=trainer,
        robot="kuri-1",
        fleet=fleet,
        scope=knowledge_pb2.SCOPE_FLEET if shared else knowledge_pb2.SCOPE_PRIVATE,
    )


def names() -> tuple[str, str, str]:
    """Trainers and a fleet of one test: the service is shared by the tests of a module."""
    tag = uuid.uuid4().hex[:8]
    return f"alice-{tag}", f"bob-{tag}", f"home-{tag}"


def test_put_lookup_list_share_revoke_delete(service: Service) -> None:
    stub = service.stub
    alice, bob, fleet = names()
    put = stub.Put(
        knowledge_pb2.PutRequest(entry=entry("Go to the kitchen!", "F(table)", alice, fleet))
    )
    assert put.created and put.entry.formula == "F table" and put.entry.taught_count == 1
    assert put.entry.created.ToMicroseconds() > 0 and put.entry.id
    again = stub.Put(
        knowledge_pb2.PutRequest(entry=entry("go to the kitchen", "F table", alice, fleet))
    )
    assert not again.created and again.entry.id == put.entry.id and again.entry.taught_count == 2
    assert stub.Get(knowledge_pb2.GetRequest(id=put.entry.id)).entry == again.entry
    stub.Put(
        knowledge_pb2.PutRequest(entry=entry("go to the kitchen", "F fridge", bob, fleet, True))
    )

    def lookup(trainer: str) -> list[tuple[str, float, int]]:
        reply = stub.Lookup(
            knowledge_pb2.LookupRequest(
                command="go to the kitchen", trainer=trainer, fleet=fleet, k=5
            )
        )
        return [(m.entry.formula, m.score, m.entry.used_count) for m in reply.matches]

    assert [f for f, _, _ in lookup(alice)] == ["F table", "F fridge"]  # her own first
    assert [(f, round(s, 6)) for f, s, _ in lookup(bob)] == [
        ("F fridge", 1.0)
    ]  # not her private one
    assert lookup(alice)[0][2] == 2  # used twice now

    def listed(trainer: str, page_size: int = 0) -> list[str]:
        reply = stub.List(
            knowledge_pb2.ListRequest(trainer=trainer, fleet=fleet, page_size=page_size)
        )
        return sorted(e.formula for e in reply.entries)

    assert listed(alice) == ["F fridge", "F table"] and listed(bob) == ["F fridge"]
    page = stub.List(knowledge_pb2.ListRequest(trainer=alice, fleet=fleet, page_size=1))
    rest = stub.List(
        knowledge_pb2.ListRequest(
            trainer=alice, fleet=fleet, page_size=1, page_token=page.next_page_token
        )
    )
    assert len(page.entries) == len(rest.entries) == 1 and rest.next_page_token == ""

    shared = stub.Share(knowledge_pb2.ShareRequest(id=put.entry.id, trainer=alice))
    assert shared.entry.scope == knowledge_pb2.SCOPE_FLEET
    assert listed(bob) == ["F fridge", "F table"]
    revoked = stub.Revoke(knowledge_pb2.RevokeRequest(id=put.entry.id, trainer=alice))
    assert revoked.entry.scope == knowledge_pb2.SCOPE_PRIVATE
    assert listed(bob) == ["F fridge"]
    deleted = stub.Delete(knowledge_pb2.DeleteRequest(id=put.entry.id, trainer=alice))
    assert deleted.entry.taught_count == 2  # as it was
    assert listed(alice) == ["F fridge"]


@pytest.mark.parametrize(
    ("call", "message", "code", "field"),
    [
        (
            "Put",
            knowledge_pb2.PutRequest(entry=entry("", "F table", "alice", "")),
            INVALID,
            "entry.command",
        ),
        (
            "Put",
            knowledge_pb2.PutRequest(entry=entry("x" * 1001, "F table", "alice", "")),
            INVALID,
            "entry.command",
        ),
        (
            "Put",
            knowledge_pb2.PutRequest(entry=entry("go", "F (", "alice", "")),
            INVALID,
            "entry.formula",
        ),
        (
            "Put",
            knowledge_pb2.PutRequest(entry=entry("go", "F table", "", "")),
            INVALID,
            "entry.trainer",
        ),
        (
            "Put",
            knowledge_pb2.PutRequest(entry=entry("go", "F table", "alice", "", True)),
            INVALID,
            "entry.fleet",
        ),
        ("Lookup", knowledge_pb2.LookupRequest(command="go", trainer="alice", k=0), INVALID, "k"),
        ("Lookup", knowledge_pb2.LookupRequest(command="go", trainer="alice", k=51), INVALID, "k"),
        ("Lookup", knowledge_pb2.LookupRequest(command="go", k=5), INVALID, "trainer"),
        ("List", knowledge_pb2.ListRequest(trainer="alice", page_size=-1), INVALID, "page_size"),
        (
            "List",
            knowledge_pb2.ListRequest(trainer="alice", page_token="a*"),
            INVALID,
            "page_token",
        ),
        (
            "List",
            knowledge_pb2.ListRequest(trainer="alice", page_token="an-entry-id"),
            INVALID,
            "page_token",
        ),
        ("Get", knowledge_pb2.GetRequest(id="a/b"), INVALID, "id"),
        ("Get", knowledge_pb2.GetRequest(), INVALID, "id"),
        ("Get", knowledge_pb2.GetRequest(id="nope"), "NOT_FOUND", None),
        ("Share", knowledge_pb2.ShareRequest(id="a/b", trainer="alice"), INVALID, "id"),
        ("Share", knowledge_pb2.ShareRequest(id="nope", trainer=""), INVALID, "trainer"),
        ("Share", knowledge_pb2.ShareRequest(id="nope", trainer="alice"), "NOT_FOUND", None),
        ("Delete", knowledge_pb2.DeleteRequest(id="nope", trainer="alice"), "NOT_FOUND", None),
        # a confirmation is a trainer's own: no service confirms, for anyone
        (
            "Confirm",
            knowledge_pb2.ConfirmRequest(id="nope", trainer="bob", fleet="home"),
            "PERMISSION_DENIED",
            None,
        ),
    ],
)
def test_bad_requests_get_the_right_code_and_a_reason(
    service: Service, call: str, message: object, code: str, field: str | None
) -> None:
    with pytest.raises(grpc.RpcError) as error:
        getattr(service.stub, call)(message)
    assert error.value.code() == getattr(grpc.StatusCode, code)
    assert error.value.details()
    assert list(field_violations(error.value)) == ([field] if field else [])


def test_a_put_beyond_the_trainers_quota_is_resource_exhausted(service: Service) -> None:
    alice, bob, fleet = names()

    def put(trainer: str, n: int) -> knowledge_pb2.PutResponse:
        return service.stub.Put(
            knowledge_pb2.PutRequest(entry=entry(f"go to place {n}", "F table", trainer, fleet))
        )

    ids = [put(alice, n).entry.id for n in range(QUOTA)]
    with pytest.raises(grpc.RpcError) as error:
        put(alice, QUOTA)
    assert error.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    details = str(error.value.details())
    assert f"holds {QUOTA} entries" in details and "LING_KNOWLEDGE_TRAINER_ENTRIES" in details
    again = put(alice, 0)  # the same entry again only counts
    assert not again.created and again.entry.taught_count == 2
    assert put(bob, QUOTA).created  # another trainer's quota
    service.stub.Delete(knowledge_pb2.DeleteRequest(id=ids[0], trainer=alice))
    assert put(alice, QUOTA).created


def test_only_the_trainer_may_share_revoke_or_delete(service: Service) -> None:
    alice, bob, fleet = names()
    put = service.stub.Put(knowledge_pb2.PutRequest(entry=entry("rest", "F charger", alice, fleet)))
    calls = [
        (service.stub.Share, knowledge_pb2.ShareRequest),
        (service.stub.Revoke, knowledge_pb2.RevokeRequest),
        (service.stub.Delete, knowledge_pb2.DeleteRequest),
    ]
    for call, request in calls:
        with pytest.raises(grpc.RpcError) as error:
            call(request(id=put.entry.id, trainer=bob))  # type: ignore[operator]
        assert error.value.code() == grpc.StatusCode.PERMISSION_DENIED


def test_a_shared_entry_is_trusted_once_another_trainer_confirmed_it(
    service: Service, channel: Callable[..., ChannelSettings]
) -> None:
    """LING_KNOWLEDGE_CONFIRMATIONS is 1 by default: one other trainer's word. Each trainer
    confirms with a token of their own; the rest runs as the learner, for any trainer."""
    stub = service.stub
    alice, bob, fleet = names()
    carol = f"carol-{fleet}"
    put = stub.Put(
        knowledge_pb2.PutRequest(entry=entry("stay away from the oven", "G !oven", alice, fleet))
    )

    def confirm(trainer: str, into: str = fleet) -> knowledge_pb2.KnowledgeEntry:
        with KnowledgeClient(service.address, channel(trainer, fleet=into)) as theirs:
            return theirs.confirm(put.entry.id)

    def trusted(trainer: str) -> list[bool]:
        request = knowledge_pb2.LookupRequest(
            command="stay away from the oven", trainer=trainer, fleet=fleet, k=1
        )
        return [m.trusted for m in stub.Lookup(request).matches]

    with pytest.raises(grpc.RpcError) as error:
        confirm(bob)  # private: bob may not even learn it exists
    assert error.value.code() == grpc.StatusCode.NOT_FOUND
    stub.Share(knowledge_pb2.ShareRequest(id=put.entry.id, trainer=alice))
    assert trusted(alice) == [True] and trusted(bob) == [False]
    for who, into, code in (
        (alice, fleet, grpc.StatusCode.FAILED_PRECONDITION),  # her own
        (bob, "another", grpc.StatusCode.NOT_FOUND),  # bob of another fleet: not his to see
    ):
        with pytest.raises(grpc.RpcError) as error:
            confirm(who, into)
        assert error.value.code() == code, error.value.details()

    watch = stub.Watch(knowledge_pb2.WatchRequest(fleet=fleet), timeout=20)
    watch.initial_metadata()
    first = confirm(bob)
    assert [c.trainer for c in first.confirmations] == [bob]
    assert first.confirmations[0].time.ToMicroseconds() >= put.entry.created.ToMicroseconds()
    assert confirm(bob) == first  # twice counts once
    assert trusted(bob) == [True] and trusted(carol) == [True]
    assert [c.trainer for c in confirm(carol).confirmations] == [bob, carol]
    changes = iter(watch)
    kinds = [next(changes).change.kind for _ in range(2)]
    watch.cancel()  # type: ignore[no-untyped-call]
    assert kinds == [knowledge_pb2.CHANGE_KIND_CONFIRM] * 2  # bob's second confirm: no change
    listed = stub.List(knowledge_pb2.ListRequest(trainer=alice, fleet=fleet)).entries
    assert [[c.trainer for c in e.confirmations] for e in listed] == [[bob, carol]]


def test_list_trusted_pages_through_every_fleets_vouched_entries_for_services_only(
    service: Service, channel: Callable[..., ChannelSettings]
) -> None:
    """What a translator replays at its start: shared and confirmed, of any fleet, by id."""
    stub = service.stub
    alice, bob, fleet = names()
    _, _, other = names()

    def put(command: str, into: str, shared: bool = True) -> knowledge_pb2.KnowledgeEntry:
        return stub.Put(
            knowledge_pb2.PutRequest(entry=entry(command, "G F window", alice, into, shared))
        ).entry

    vouched = [put(f"patrol the window {n}", into) for n, into in enumerate((fleet, fleet, other))]
    revoked = put("patrol the window again", fleet)
    unconfirmed = put("patrol the window once more", fleet)
    private = put("patrol the window, privately", fleet, shared=False)
    for confirmed in (*vouched, revoked):
        with KnowledgeClient(service.address, channel(bob, fleet=confirmed.fleet)) as his:
            his.confirm(confirmed.id)
    stub.Revoke(knowledge_pb2.RevokeRequest(id=revoked.id, trainer=alice))
    with KnowledgeClient(service.address, channel(identity="translator")) as translator:
        pages = [translator.stub.ListTrusted(knowledge_pb2.ListTrustedRequest(page_size=2))]
        while pages[-1].next_page_token:
            request = knowledge_pb2.ListTrustedRequest(
                page_size=2, page_token=pages[-1].next_page_token
            )
            pages.append(translator.stub.ListTrusted(request))
        listed = [e.id for page in pages for e in page.entries]
        assert listed == [e.id for e in translator.trusted_entries()]  # the SDK pages alike
    assert len(pages) >= 2 and all(len(page.entries) <= 2 for page in pages)
    assert listed == sorted(set(listed))
    ours = {e.id for e in (*vouched, revoked, unconfirmed, private)}
    assert [i for i in listed if i in ours] == sorted(e.id for e in vouched)
    with (  # it spans every fleet: services only
        KnowledgeClient(service.address, channel(alice, fleet=fleet)) as hers,
        pytest.raises(grpc.RpcError) as error,
    ):
        list(hers.trusted_entries())
    assert error.value.code() == grpc.StatusCode.PERMISSION_DENIED


def test_ling_knowledge_shows_provenance_and_confirms(
    service: Service,
    ling_env: Callable[..., None],
    capsys: pytest.CaptureFixture[str],
    fleet_pki: Path,
    channel: Callable[..., ChannelSettings],
) -> None:
    alice, bob, fleet = names()
    put = service.stub.Put(
        knowledge_pb2.PutRequest(entry=entry("patrol the window", "G F window", alice, fleet, True))
    )
    key = fleet_pki / tokens.PRIVATE_KEY

    def as_trainer(name: str) -> None:
        ling_env(
            LING_KNOWLEDGE_ADDRESS=service.address, LING_TOKEN=tokens.issue_token(key, name, fleet)
        )
        cli.operator.cache_clear()

    try:
        as_trainer(bob)
        assert cli.main(["knowledge", "list"]) == 0
        listed = capsys.readouterr().out
        assert f"{put.entry.id}  fleet    'patrol the window' -> G F window" in listed
        assert f"taught by {alice} on kuri-1 in fleet {fleet}, 1x, first 20" in listed
        assert "confirmed by nobody" in listed
        assert cli.main(["knowledge", "confirm", put.entry.id]) == 0
        assert f"confirmed by {bob} (20" in capsys.readouterr().out
        assert cli.main(["knowledge", "confirm", put.entry.id, "--trainer", alice]) == 1
        assert "PERMISSION_DENIED" in capsys.readouterr().err  # bob may not say he is alice
        as_trainer(alice)
        assert cli.main(["knowledge", "confirm", put.entry.id]) == 1
        assert "FAILED_PRECONDITION" in capsys.readouterr().err  # her own entry
    finally:
        cli.operator.cache_clear()
    carol = f"carol-{fleet}"
    with KnowledgeClient(service.address, channel(carol, fleet=fleet)) as client:  # as the demo
        (confirmed,) = demo.confirm(client, carol, fleet, "patrol the window")
    assert [c.trainer for c in confirmed.confirmations] == [bob, carol]


def test_watch_and_the_bus_see_every_change(service: Service) -> None:
    alice, _, fleet = names()
    watch = service.stub.Watch(knowledge_pb2.WatchRequest(fleet=fleet), timeout=20)
    watch.initial_metadata()  # the subscription is in place
    service.stub.Put(knowledge_pb2.PutRequest(entry=entry("nap", "F charger", alice, "other")))
    put = service.stub.Put(
        knowledge_pb2.PutRequest(entry=entry("patrol the window", "G F window", alice, fleet))
    )
    service.stub.Share(knowledge_pb2.ShareRequest(id=put.entry.id, trainer=alice))
    changes = iter(watch)
    first, second = next(changes).change, next(changes).change  # not the other fleet's put
    watch.cancel()  # type: ignore[no-untyped-call]  # grpc-stubs leave it untyped
    assert (first.kind, first.entry.id) == (knowledge_pb2.CHANGE_KIND_PUT, put.entry.id)
    assert (second.kind, second.entry.scope) == (
        knowledge_pb2.CHANGE_KIND_SCOPE,
        knowledge_pb2.SCOPE_FLEET,
    )
    assert int(second.revision.split("-")[0]) >= int(first.revision.split("-")[0])

    def heard(_: float) -> knowledge_pb2.KnowledgeChange | None:
        try:
            change = knowledge_pb2.KnowledgeChange.FromString(service.published.get(timeout=1))
        except queue.Empty:  # a freshly started peer takes a moment to be routed: teach again
            again = entry("patrol the window", "G F window", alice, fleet)
            service.stub.Put(knowledge_pb2.PutRequest(entry=again))
            return None
        return change if change.entry.id == put.entry.id else None

    change = poll(heard, 20, interval=0.0)
    assert change is not None, "no KnowledgeChange on the bus"
    assert change.kind in (knowledge_pb2.CHANGE_KIND_PUT, knowledge_pb2.CHANGE_KIND_SCOPE)
    assert change.entry.command == "patrol the window" and change.revision
    alive = [r for r in service.session.liveliness().get("ling/v1/alive/knowledge/*", timeout=5)]
    assert alive and alive[0].ok is not None


def test_health_and_reflection_when_enabled(service: Service) -> None:
    health = health_pb2_grpc.HealthStub(service.channel)
    assert (
        health.Check(health_pb2.HealthCheckRequest(service=SERVICE)).status
        == health_pb2.HealthCheckResponse.SERVING
    )
    reflection = reflection_pb2_grpc.ServerReflectionStub(service.channel)
    replies = reflection.ServerReflectionInfo(
        iter([reflection_pb2.ServerReflectionRequest(list_services="")])
    )
    listed = {s.name for s in next(replies).list_services_response.service}
    assert SERVICE in listed and "grpc.health.v1.Health" in listed


def test_help_and_bad_configuration(tmp_path: Path) -> None:
    def run(*args: str, **environ: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "knowledge", *args],
            env={"PATH": "/usr/bin:/bin", **environ},
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )

    helped = run("--help")
    assert (
        helped.returncode == 0
        and "LING_KNOWLEDGE_DB" in helped.stdout
        and "LING_REDIS_URL" in helped.stdout
    )
    for bad in (
        {"LING_REDIS_URL": "http://127.0.0.1:6379"},
        {"LING_KNOWLEDGE_REDIS_PREFIX": "a{b}"},
        {"LING_ZENOH_MODE": "x"},
    ):
        done = run(**bad, LING_KNOWLEDGE_DB=str(tmp_path / "k.db"))
        assert done.returncode == 2 and "bad configuration" in done.stderr, done.stderr
