"""The attacks of issue 15 on gRPC, kept as regression tests against a running secure fleet.

Mallory is a trainer of the same fleet with a token of her own; the fleet is alice's too. Every
attack must fail with UNAUTHENTICATED, PERMISSION_DENIED or a refused connection, and the fleet
must keep working for alice.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from pathlib import Path

import grpc
import pytest
import zenoh
from grpc_health.v1 import health_pb2, health_pb2_grpc

from ling.bus import BusConfig, alive_key, open_session
from ling.healthcheck import alive
from ling.knowledge.v1 import knowledge_pb2
from ling.learner.v1 import learner_pb2
from ling.security import pki, tokens
from ling.translator.v1 import translator_pb2
from ling.waiting import wait_until
from ling_client import ChannelSettings, KnowledgeClient, LearnerClient, TranslatorClient

from .conftest import Fleet

pytestmark = pytest.mark.slow


def code(call: Callable[[], object]) -> grpc.StatusCode:
    with pytest.raises(grpc.RpcError) as caught:
        call()
    error = caught.value
    assert isinstance(error, grpc.Call)
    return error.code()


def health(address: str, credentials: grpc.ChannelCredentials | None) -> object:
    channel = (
        grpc.insecure_channel(address)
        if credentials is None
        else grpc.secure_channel(address, credentials)
    )
    with channel:
        return health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(), timeout=5)


def entry(command: str) -> knowledge_pb2.KnowledgeEntry:
    return knowledge_pb2.KnowledgeEntry(
        command=command, formula="F oven", environment="living_room", robot="kuri-1"
    )


def test_plaintext_and_strangers_are_refused_on_every_port(fleet: Fleet, tmp_path: Path) -> None:
    strangers = tmp_path / "other-pki"
    pki.ensure(strangers, ["operator"])
    ours = pki.credentials(fleet.plan.pki_dir, "operator").read()
    theirs = pki.credentials(strangers, "operator").read()
    for service in ("translator", "knowledge", "learner"):
        address = fleet.plan.address(service)
        no_certificate = grpc.ssl_channel_credentials(ours[0])
        foreign = grpc.ssl_channel_credentials(ours[0], theirs[2], theirs[1])
        for refused in (None, no_certificate, foreign):  # plaintext, anonymous TLS, strangers
            assert code(partial(health, address, refused)) == grpc.StatusCode.UNAVAILABLE
        ok = grpc.ssl_channel_credentials(ours[0], ours[2], ours[1])
        assert health(address, ok) is not None  # our own machine is let in


def test_the_bus_refuses_plain_tcp_and_strangers(fleet: Fleet, tmp_path: Path) -> None:
    """The router's is the one Zenoh port ``ling up`` opens: every service is its client and
    listens nowhere. Plain TCP and a certificate of another CA do not open a session there."""
    plan = fleet.plan
    assert {s.environ["LING_ZENOH_MODE"] for s in plan.services()} == {"client"}
    assert not any("LING_ZENOH_LISTEN" in s.environ for s in plan.services())
    plain = BusConfig(mode="client", connect=(plan.zenoh.replace("tls/", "tcp/", 1),))
    with pytest.raises(zenoh.ZError):
        open_session(plain, None)
    strangers = tmp_path / "other-pki"
    pki.ensure(strangers, ["operator"])
    theirs = pki.credentials(strangers, "operator")
    bus = BusConfig(mode="client", connect=(plan.zenoh,))
    with pytest.raises(zenoh.ZError):
        open_session(bus, pki.Credentials(plan.pki_dir / "ca.crt", theirs.cert, theirs.key))
    with open_session(bus, pki.credentials(plan.pki_dir, "operator")) as ours:
        assert alive(ours, alive_key("robot-adapter", "kuri-1"), timeout=10)


def test_a_call_needs_a_valid_token(fleet: Fleet, tmp_path: Path) -> None:
    machine = pki.credentials(fleet.plan.pki_dir, "operator")
    tokens.ensure_signing_key(tmp_path)
    forged = tokens.issue_token(tmp_path / tokens.PRIVATE_KEY, "alice", "home", "admin")
    key = fleet.plan.pki_dir / tokens.PRIVATE_KEY
    expired = tokens.issue_token(key, "alice", "home", ttl=-datetime.timedelta(minutes=1))
    lookup = knowledge_pb2.LookupRequest(command="go to the oven", k=1)
    for token in (None, forged, expired):
        settings = ChannelSettings.secured(machine, token, retry=None)
        with KnowledgeClient(fleet.plan.address("knowledge"), settings) as client:
            assert code(partial(client.lookup, lookup)) == grpc.StatusCode.UNAUTHENTICATED


def test_mallory_cannot_touch_or_see_alices_knowledge(fleet: Fleet) -> None:
    alice, mallory = fleet.knowledge("alice"), fleet.knowledge("mallory")
    private = alice.put(entry("stay away from the oven")).entry
    assert private.trainer == "alice" and private.fleet == "home"
    denied = grpc.StatusCode.PERMISSION_DENIED
    for change in (mallory.share, mallory.revoke, mallory.delete):
        assert code(partial(change, private.id)) == grpc.StatusCode.NOT_FOUND  # unseen
        assert code(partial(change, private.id, "alice")) == denied
    assert private.id not in [e.id for e in mallory.entries()]
    assert code(lambda: list(mallory.entries(trainer="alice"))) == denied
    claimed = entry("stay away from the oven")
    claimed.trainer, claimed.scope = "alice", knowledge_pb2.SCOPE_FLEET
    assert code(lambda: mallory.put(claimed)) == denied  # no entry under a claimed name
    shared = alice.share(private.id)
    assert shared.id in [e.id for e in mallory.entries()]  # shared: now hers to see
    assert code(lambda: mallory.revoke(shared.id)) == denied
    assert code(lambda: mallory.delete(shared.id)) == denied
    assert alice.delete(shared.id).id == shared.id  # the owner still may


def test_a_watch_shows_only_what_the_trainer_may_see(fleet: Fleet) -> None:
    alice, mallory = fleet.knowledge("alice"), fleet.knowledge("mallory")
    stream = mallory.watch()
    stream.initial_metadata()  # subscribed
    seen: list[knowledge_pb2.KnowledgeChange] = []

    def read() -> None:
        with contextlib.suppress(grpc.RpcError):  # cancelled below, once the changes are in
            seen.extend(response.change for response in stream)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    private = alice.put(entry("never touch the oven")).entry
    alice.share(private.id)  # from now on the fleet's to see
    alice.delete(private.id)  # a delete carries the entry as it was: shared
    deleted = knowledge_pb2.CHANGE_KIND_DELETE
    assert wait_until(lambda: any(c.kind == deleted for c in seen), 10), seen
    stream.cancel()  # type: ignore[no-untyped-call]
    reader.join(timeout=10)
    kinds = [c.kind for c in seen if c.entry.id == private.id]
    assert kinds == [knowledge_pb2.CHANGE_KIND_SCOPE, deleted], kinds  # never the private put


def test_only_the_sessions_trainer_steers_it(fleet: Fleet) -> None:
    request = learner_pb2.StartTaskRequest(robot_id="kuri-2", command="go to the window")
    request.step_pause.FromMilliseconds(100)
    session = fleet.learner("alice").start_task(request)
    assert session.trainer == "alice"
    sid = session.session_id
    mallory = fleet.learner("mallory")
    denied = grpc.StatusCode.PERMISSION_DENIED
    assert code(lambda: mallory.feedback(sid, value=-1.0)) == denied
    assert code(lambda: mallory.finish(sid)) == denied
    assert code(lambda: mallory.replace(sid, (3, 0))) == denied
    assert code(lambda: mallory.get_session(session_id=sid)) == denied
    assert code(lambda: mallory.get_session(robot_id="kuri-2")) == denied
    assert code(lambda: next(iter(mallory.watch_session(sid)))) == denied
    impersonating = learner_pb2.StartTaskRequest(
        robot_id="kuri-1", command="go to the oven", trainer="alice"
    )
    assert code(lambda: mallory.start_task(impersonating)) == denied
    address, plan = fleet.plan.address("learner"), fleet.plan
    key = plan.pki_dir / tokens.PRIVATE_KEY
    admin = tokens.issue_token(key, "root", "home", "admin")
    outsider = tokens.issue_token(key, "eve", "lab", "admin")
    machine = plan.credentials()
    with (
        LearnerClient(address, ChannelSettings.secured(machine, admin)) as as_admin,
        LearnerClient(address, ChannelSettings.secured(machine, outsider)) as as_outsider,
    ):
        assert as_admin.get_session(session_id=sid).session_id == sid  # the fleet's admin may
        assert code(lambda: as_outsider.get_session(session_id=sid)) == denied
        elsewhere = learner_pb2.StartTaskRequest(robot_id="kuri-1", command="go to the oven")
        assert code(lambda: as_outsider.start_task(elsewhere)) == denied  # not eve's fleet
    alice = fleet.learner("alice")
    assert alice.feedback(sid, value=1.0).feedback_count == 1  # alice is not disturbed
    finished = alice.finish(sid, timeout=60)
    while finished.status in (
        learner_pb2.SESSION_STATUS_RESTARTING,
        learner_pb2.SESSION_STATUS_ASKING,
    ):
        finished = alice.finish(sid, timeout=60)
    assert finished.status == learner_pb2.SESSION_STATUS_FINISHED


def test_only_the_learner_teaches_the_translator(fleet: Fleet) -> None:
    plan, address = fleet.plan, fleet.plan.address("translator")
    admin = tokens.issue_token(plan.pki_dir / tokens.PRIVATE_KEY, "root", "home", "admin")
    poison = [("stay away from the oven", "F oven")]
    for settings in (plan.channel("mallory"), ChannelSettings.secured(plan.credentials(), admin)):
        with TranslatorClient(address, settings) as caller:  # not even an admin: every fleet
            assert code(partial(caller.learn, poison)) == grpc.StatusCode.PERMISSION_DENIED
    with TranslatorClient(address, plan.channel("mallory")) as mallory:
        asked = translator_pb2.TranslateRequest(
            text="go to the oven", propositions=["oven"], top_k=1
        )
        assert mallory.translate(asked).candidates  # translating is open to every trainer


def test_a_confirmation_is_the_trainers_own(fleet: Fleet) -> None:
    alice, mallory = fleet.knowledge("alice"), fleet.knowledge("mallory")
    private = alice.put(entry("go near the oven")).entry
    # mallory cannot learn that alice's private entry exists by confirming it
    assert code(partial(mallory.confirm, private.id)) == grpc.StatusCode.NOT_FOUND
    shared = alice.share(private.id)
    admin = tokens.issue_token(fleet.plan.pki_dir / tokens.PRIVATE_KEY, "root", "home", "admin")
    settings = ChannelSettings.secured(fleet.plan.credentials(), admin)
    with KnowledgeClient(fleet.plan.address("knowledge"), settings) as root:
        for ghost in ("ghost-1", "ghost-2"):  # an admin vouches only as themself
            denied = code(partial(root.confirm, shared.id, ghost))
            assert denied == grpc.StatusCode.PERMISSION_DENIED
    assert [c.trainer for c in mallory.confirm(shared.id).confirmations] == ["mallory"]
    alice.delete(shared.id)


def test_the_cli_cannot_act_for_another_trainer(fleet: Fleet) -> None:
    shared = fleet.knowledge("alice").put(entry("go to the oven")).entry
    fleet.knowledge("alice").share(shared.id)
    environ = {
        **os.environ,
        "LING_KNOWLEDGE_ADDRESS": fleet.plan.address("knowledge"),
        "LING_PKI_DIR": str(fleet.plan.pki_dir),
        "LING_TOKEN": fleet.plan.token("mallory"),
        "LING_TRAINER": "alice",
    }
    done = subprocess.run(
        [sys.executable, "-m", "ling_tools.cli", "knowledge", "revoke", shared.id],
        env=environ,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 1 and "PERMISSION_DENIED" in done.stderr, done.stderr
    assert fleet.knowledge("alice").delete(shared.id).scope == knowledge_pb2.SCOPE_FLEET


def test_a_robot_of_another_fleet_is_not_taught_here(fleet: Fleet) -> None:
    plan = fleet.plan
    kuri = next(s for s in plan.services() if s.name == "robot-adapter/kuri-2")
    theirs = replace(
        kuri,
        name="robot-adapter/kuri-3",
        environ={**kuri.environ, "LING_ROBOT_ID": "kuri-3", "LING_FLEET": "lab"},
        alive=kuri.alive.replace("kuri-2", "kuri-3") if kuri.alive else None,
    )
    fleet.launcher.start(theirs, timeout=60)
    request = learner_pb2.StartTaskRequest(robot_id="kuri-3", command="go to the window")
    with pytest.raises(grpc.RpcError) as caught:
        fleet.learner("alice").start_task(request)
    error = caught.value
    assert isinstance(error, grpc.Call)
    assert error.code() == grpc.StatusCode.PERMISSION_DENIED and "fleet lab" in str(error.details())


def test_alice_of_another_fleet_is_someone_else(fleet: Fleet) -> None:
    """Trainers are (fleet, name): alice of lab must not see, count or change alice of home's
    private entry, and the same pair taught by her is an entry of her own."""
    plan = fleet.plan
    token = tokens.issue_token(plan.pki_dir / tokens.PRIVATE_KEY, "alice", "lab")
    settings = ChannelSettings.secured(plan.credentials(), token)
    home = fleet.knowledge("alice")
    with KnowledgeClient(plan.address("knowledge"), settings) as lab:
        private = home.put(entry("open the oven door")).entry
        assert (private.trainer, private.fleet) == ("alice", "home")
        unseen = grpc.StatusCode.NOT_FOUND
        assert code(partial(lab.get, private.id)) == unseen
        for change in (lab.share, lab.revoke, lab.delete):
            assert code(partial(change, private.id)) == unseen
        assert code(partial(lab.confirm, private.id)) != grpc.StatusCode.OK
        asked = knowledge_pb2.LookupRequest(command="open the oven door", k=5)
        assert private.id not in [m.entry.id for m in lab.lookup(asked).matches]
        assert private.id not in [e.id for e in lab.entries()]
        theirs = entry("open the oven door")
        theirs.scope = knowledge_pb2.SCOPE_FLEET
        put = lab.put(theirs)
        hers = put.entry
        assert put.created and hers.id != private.id
        assert (hers.trainer, hers.fleet, hers.taught_count) == ("alice", "lab", 1)
        assert home.get(private.id).entry == private  # not counted, not shared, not confirmed
        for own, other, client in ((hers, private, lab), (private, hers, home)):
            found = {m.entry.id: m.trusted for m in client.lookup(asked).matches}
            assert found.get(own.id) is True and other.id not in found  # each her own, trusted
        assert hers.id not in [e.id for e in home.entries()]
        assert code(partial(home.delete, hers.id)) == unseen
        assert lab.delete(hers.id).id == hers.id
    assert home.delete(private.id).id == private.id


def test_a_vouched_entry_that_teaches_nothing_is_refused_in_words(fleet: Fleet) -> None:
    """The store holds it, shared and confirmed, but its formula names a place its command never
    mentions: the translator says so once and learns nothing (no traceback: the fixture checks
    every log)."""
    odd = fleet.knowledge("alice").share(fleet.knowledge("alice").put(entry("tidy up")).entry.id)
    fleet.knowledge("bob").confirm(odd.id)
    log = fleet.logs / "translator.log"
    said = f"knowledge entry {odd.id} not learned: 'F oven' uses a proposition that 'tidy up'"
    assert wait_until(lambda: said in log.read_text(), 30, interval=0.2), log.read_text()
    fleet.knowledge("alice").delete(odd.id)
