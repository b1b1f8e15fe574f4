"""The fuzz tier's fleet and what every fuzz test asks of it afterwards.

One fleet for the whole tier, as ``ling up`` runs it (``ling_tools.launcher``: the router with
its access control, every service a process, mutual TLS and tokens): knowledge, translator (the
tiny model), one grid robot ``kuri-1`` and the learner. A fuzz test sends its inputs, then
``FuzzFleet.check`` holds the fleet to the tier's properties: every process still running, no
'Traceback' in any log since the test began, each service's resident memory and threads within
``GROWTH`` of what they were after the warm-up, grpc health SERVING, and a valid request of
each service still answered.

How many inputs a run sends is the hypothesis profile's (``LING_FUZZ_PROFILE``): ``ci``, the
default, derandomized, at least ``MIN_INPUTS`` in all; ``random``, as many, new ones each run;
``long``, forty times as many, new ones each run, for an hour or more on a workstation::

    LING_FUZZ_PROFILE=long .venv/bin/python -m pytest --timeout 0 -m fuzz tests/fuzz
"""

from __future__ import annotations

import math
import os
import subprocess
import threading
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import grpc
import pytest
import zenoh
from google.protobuf.descriptor import Descriptor, MethodDescriptor
from google.protobuf.descriptor_pool import Default
from google.protobuf.message import Message
from hypothesis import HealthCheck, settings

from ling.bus import CHANGES_KEY, TRANSLATE_KEY, BusConfig, ask, open_session, robot_key
from ling.healthcheck import grpc_problem
from ling.knowledge.v1 import knowledge_pb2, knowledge_pb2_grpc
from ling.learner.v1 import learner_pb2, learner_pb2_grpc
from ling.robot.v1 import robot_pb2
from ling.security import acl, pki
from ling.translator.v1 import translator_pb2, translator_pb2_grpc
from ling.waiting import wait_until
from ling_client.channel import ChannelSettings, open_channel
from ling_tools.launcher import FleetPlan, Launcher, free_port, router

#: Inputs one run of the ci profile sends at least, over every method and key.
MIN_INPUTS = 10_000
#: How much a service's resident memory, and its number of threads, may grow after the
#: warm-up: what a request takes must not outlive it.
GROWTH = 1.5
ROBOT = "kuri-1"
TRAINER = "fuzz"
#: Who calls: trainer TRAINER with a token, and the learner's certificate, which acts for any
#: trainer and alone may teach the translator (docs/security.md).
CALLERS = (TRAINER, acl.LEARNER)
GRPC_SERVICES = ("knowledge", "translator", "learner")

_COMMON = settings(
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile("ci", _COMMON, max_examples=MIN_INPUTS)
settings.register_profile("random", _COMMON, max_examples=MIN_INPUTS, derandomize=False)
settings.register_profile("long", _COMMON, max_examples=40 * MIN_INPUTS, derandomize=False)
PROFILE = settings.get_profile(os.environ.get("LING_FUZZ_PROFILE", "ci"))


@dataclass
class Watched:
    """A service process the tier holds to its properties."""

    name: str
    process: subprocess.Popen[bytes]
    log: Path
    rss: int = 0  # kB after the warm-up
    threads: int = 0  # after the warm-up

    def status(self, name: str) -> int:
        """A number of the process's /proc status now: VmRSS (kB), Threads."""
        for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
            if line.startswith(f"{name}:"):
                return int(line.split()[1])
        raise AssertionError(f"{self.name} has no {name}")

    def since(self, offset: int) -> str:
        with self.log.open("rb") as handle:
            handle.seek(offset)
            return handle.read().decode(errors="replace")


#: A gRPC method's longest answer; a call that takes longer hangs.
DEADLINE = 10.0
#: How long a stream may take to refuse its request; one still open after it is cancelled.
STREAM_GRACE = 0.1


@dataclass
class FuzzFleet:
    plan: FleetPlan
    channels: dict[tuple[str, str], grpc.Channel]  # by service and caller (CALLERS)
    watched: list[Watched]
    seeds: dict[str, list[Message]] = field(default_factory=dict)  # by full message name
    sent: Counter[str] = field(default_factory=Counter)  # inputs by target
    fuzzed: set[str] = field(default_factory=set)  # targets whose share was sent
    answers: Counter[tuple[str, str]] = field(default_factory=Counter)  # (method, code)

    def call(
        self, method: MethodDescriptor, data: bytes, caller: str = TRAINER
    ) -> tuple[grpc.StatusCode, str]:
        """Send ``data`` as the request of ``method`` as ``caller``; the status and details it
        ends with (a stream still open after STREAM_GRACE is cancelled: CANCELLED)."""
        service = method.containing_service
        channel = self.channels[service.full_name.split(".")[1], caller]
        path = method_path(method)
        self.sent[path] += 1
        code, details = self._call(channel, path, method.server_streaming, data)
        self.answers[method.name, code.name] += 1
        return code, details

    @staticmethod
    def _call(
        channel: grpc.Channel, path: str, streaming: bool, data: bytes
    ) -> tuple[grpc.StatusCode, str]:
        try:
            if not streaming:
                channel.unary_unary(path, None, None)(data, timeout=DEADLINE)
                return grpc.StatusCode.OK, ""
            # a rendezvous: the stream's iterator, its Call and a Future at once
            call: Any = channel.unary_stream(path, None, None)(data, timeout=DEADLINE)
            done = threading.Event()
            call.add_done_callback(lambda _: done.set())
            if not done.wait(STREAM_GRACE):
                call.cancel()
            return call.code(), call.details() or ""
        except grpc.RpcError as error:
            assert isinstance(error, grpc.Call)
            return error.code(), error.details() or ""

    def learnt(self) -> None:
        """Wait until the translator has learned every pair it took."""
        stub = translator_pb2_grpc.TranslatorServiceStub(self.channels["translator", TRAINER])

        def idle() -> bool:
            return not stub.ModelInfo(translator_pb2.ModelInfoRequest(), timeout=DEADLINE).learning

        assert wait_until(idle, 120), "the translator is still learning after 2 minutes"

    def bus(self, identity: str) -> zenoh.Session:
        """A session on the fleet's bus as ``identity`` (the router's access control applies)."""
        credentials = pki.credentials(self.plan.pki_dir, identity)
        return open_session(BusConfig(mode="client", connect=(self.plan.zenoh,)), credentials)

    def offsets(self) -> dict[str, int]:
        return {w.name: w.log.stat().st_size for w in self.watched}

    def check(self, offsets: dict[str, int]) -> None:
        """The tier's properties, for everything logged since ``offsets``."""
        for w in self.watched:
            assert w.process.poll() is None, f"{w.name} exited with {w.process.returncode}"
            logged = w.since(offsets[w.name])
            assert "Traceback" not in logged, f"{w.name} logged a traceback:\n{logged[-4000:]}"
            rss = w.status("VmRSS")
            assert rss <= GROWTH * w.rss, f"{w.name}: {w.rss} kB after warm-up, {rss} kB now"
            threads = w.status("Threads")
            assert threads <= GROWTH * w.threads, (
                f"{w.name}: {w.threads} threads after warm-up, {threads} now"
            )
        credentials = self.plan.credentials()
        for name in GRPC_SERVICES:
            problem = grpc_problem(self.plan.address(name), timeout=5, credentials=credentials)
            assert problem is None, problem
        self.still_answers()

    def still_answers(self) -> None:
        """A valid request of each service answered: the fleet still works, not just runs."""
        translator_pb2_grpc.TranslatorServiceStub(self.channels["translator", TRAINER]).Translate(
            translator_pb2.TranslateRequest(text="go to the fridge"), timeout=DEADLINE
        )
        knowledge_pb2_grpc.KnowledgeServiceStub(self.channels["knowledge", TRAINER]).Lookup(
            knowledge_pb2.LookupRequest(command="go to the fridge", k=1), timeout=DEADLINE
        )
        learner_pb2_grpc.LearnerServiceStub(self.channels["learner", TRAINER]).GetSession(
            learner_pb2.GetSessionRequest(robot_id=ROBOT), timeout=DEADLINE
        )
        with self.bus(pki.OPERATOR) as operator:
            reply = ask(operator, robot_key(ROBOT, "state"), timeout=DEADLINE)
            assert reply is not None and reply.ok is not None, f"{ROBOT} answers no state query"


def seeds(fleet: FuzzFleet) -> list[Message]:
    """Valid messages whose mutations the tier sends: they name a real session and a real
    entry, so that mutations reach past the checks of ids."""
    kn, le, tr = knowledge_pb2, learner_pb2, translator_pb2
    entry = kn.KnowledgeEntry(
        command="go to the fridge",
        formula="F fridge",
        environment="living_room",
        robot=ROBOT,
        scope=kn.SCOPE_FLEET,
    )
    knowledge = knowledge_pb2_grpc.KnowledgeServiceStub(fleet.channels["knowledge", TRAINER])
    entry = knowledge.Put(kn.PutRequest(entry=entry), timeout=DEADLINE).entry
    task = le.StartTaskRequest(robot_id=ROBOT, command="go to the fridge")
    learner = learner_pb2_grpc.LearnerServiceStub(fleet.channels["learner", TRAINER])
    sid, eid = learner.StartTask(task, timeout=DEADLINE).session.session_id, entry.id
    return [
        kn.PutRequest(entry=entry),
        kn.GetRequest(id=eid),
        kn.LookupRequest(command="go to the fridge", environment="living_room", k=3),
        kn.ListRequest(page_size=10),
        kn.ShareRequest(id=eid),
        kn.ConfirmRequest(id=eid),
        kn.RevokeRequest(id=eid),
        kn.DeleteRequest(id=eid),
        kn.WatchRequest(),
        kn.KnowledgeChange(kind=kn.CHANGE_KIND_PUT, entry=entry, revision="1"),
        task,
        le.StartTaskRequest(robot_id="kuri-9", command="go to the oven"),  # no such robot
        le.FeedbackRequest(session_id=sid, value=1.0),
        le.FeedbackRequest(session_id=sid, text="good job!"),
        le.ReplaceRequest(session_id=sid, cell=robot_pb2.Cell(x=1, y=1)),
        le.GetSessionRequest(session_id=sid),
        le.GetSessionRequest(robot_id=ROBOT),
        le.WatchSessionRequest(session_id=sid),
        le.FinishRequest(session_id=sid),
        tr.TranslateRequest(text="go to the window then the fridge", top_k=3),
        tr.TranslateRequest(text="go to the oven", propositions=["oven", "fridge"]),
        tr.LearnRequest(pairs=[tr.TrainingPair(text="visit the oven", formula="F oven")]),
        tr.ModelInfoRequest(),
        robot_pb2.Cell(x=2, y=1),
        robot_pb2.ActionCommand(
            robot_id=ROBOT, action=robot_pb2.ACTION_STAY, sequence=1, session_id="fuzz"
        ),
    ]


#: Every gRPC method of the fleet's services, from the descriptors.
METHODS: list[MethodDescriptor] = [
    method
    for module in (knowledge_pb2, learner_pb2, translator_pb2)
    for service in module.DESCRIPTOR.services_by_name.values()
    for method in service.methods
]


@dataclass(frozen=True)
class BusTarget:
    """A key a service listens on, and how the tier reaches it: as ``identity``, which the
    router's access control lets ``put`` (a subscriber's key) or ``query`` there (a
    queryable's), with payloads for ``request`` (None: the queryable reads none, so any bytes)."""

    topic: str  # a robot topic, or a whole key
    identity: str
    query: bool
    request: str | None  # the full name of a message

    @property
    def descriptor(self) -> Descriptor | None:
        return None if self.request is None else Default().FindMessageTypeByName(self.request)

    @property
    def key(self) -> str:
        return self.topic if "/" in self.topic else robot_key(ROBOT, self.topic)


def _name(message: type[Message]) -> str:
    return message.DESCRIPTOR.full_name


#: Every key the services listen on (ling.bus, ling.security.acl).
BUS = [
    BusTarget("place", acl.LEARNER, True, _name(robot_pb2.Cell)),
    *(BusTarget(topic, acl.LEARNER, True, None) for topic in ("state", "env", "camera")),
    BusTarget("result", pki.robot_identity(ROBOT), False, _name(robot_pb2.ActionResult)),
    BusTarget(TRANSLATE_KEY, pki.OPERATOR, True, _name(translator_pb2.TranslateRequest)),
    BusTarget(CHANGES_KEY, acl.KNOWLEDGE, False, _name(knowledge_pb2.KnowledgeChange)),
    # last: its flood of refused commands weighs most on the robot
    BusTarget("action", acl.LEARNER, False, _name(robot_pb2.ActionCommand)),
]
#: Targets that cost more than a few milliseconds an input: their share of the run is smaller.
WEIGHTS = {
    # an unknown robot holds it for the learner's robot timeout
    "/ling.learner.v1.LearnerService/StartTask": 0.25,
    # each accepted pair trains the model in the background
    "/ling.translator.v1.TranslatorService/Learn": 0.25,
}


def method_path(method: MethodDescriptor) -> str:
    return f"/{method.containing_service.full_name}/{method.name}"


def share(target: str) -> settings:
    """The settings of one target (a method's path, a key): its share of the profile's inputs
    (the profile's max_examples is the whole run's)."""
    targets = [*map(method_path, METHODS), *(t.key for t in BUS)]
    total = sum(WEIGHTS.get(t, 1.0) for t in targets)
    weight = WEIGHTS.get(target, 1.0)
    return settings(PROFILE, max_examples=math.ceil(PROFILE.max_examples * weight / total))


@pytest.fixture(scope="session")
def fuzz_fleet(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[FuzzFleet]:
    """The fleet, warmed up: each method called with its seeds once before the resident
    memory every check compares with is taken."""
    var = tmp_path_factory.mktemp("fuzz-fleet")
    plan = FleetPlan(
        var=var,
        zenoh=f"tls/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in GRPC_SERVICES},
        robots=(ROBOT,),
        body="grid",
        extra={
            "translator": {"LING_TRANSLATOR_CHECKPOINT": str(tiny_model)},
            # what a StartTask for a robot that does not exist costs
            "learner": {"LING_ROBOT_TIMEOUT": "0.5", "LING_LEARNER_EPISODE_STEPS": "25"},
        },
    )
    plan.prepare()
    with router(plan) as bus:
        launcher = Launcher(var / "logs", bus, plan.credentials())
        learner = ChannelSettings.secured(pki.credentials(plan.pki_dir, acl.LEARNER))
        callers = {TRAINER: plan.channel(TRAINER), acl.LEARNER: learner}
        channels = {
            (name, caller): open_channel(plan.address(name), settings)
            for name in GRPC_SERVICES
            for caller, settings in callers.items()
        }
        try:
            for service in plan.services():
                launcher.start(service, timeout=120)
            watched = [Watched(r.service.name, r.process, r.log) for r in launcher.running]
            fleet = FuzzFleet(plan, channels, watched)
            for message in seeds(fleet):
                fleet.seeds.setdefault(message.DESCRIPTOR.full_name, []).append(message)
            for method in METHODS:
                for seed in fleet.seeds.get(method.input_type.full_name, []):
                    for caller in CALLERS:
                        fleet.call(method, seed.SerializeToString(), caller)
            fleet.learnt()  # the translator's first Learn loads what training needs, once
            for w in watched:
                w.rss, w.threads = w.status("VmRSS"), w.status("Threads")
            yield fleet
        finally:
            for channel in channels.values():
                channel.close()
            codes = launcher.stop()
    total = sum(fleet.sent.values())
    print(f"\nfuzz: {total:,} inputs sent; gRPC answers: {sorted(fleet.answers.items())}")
    everything = len(fleet.fuzzed) == len(METHODS) + len(BUS)
    if everything and PROFILE.max_examples >= MIN_INPUTS:
        assert total >= MIN_INPUTS, f"{total} inputs sent, fewer than {MIN_INPUTS}"
    assert all(code == 0 for code in codes.values()), codes
