"""Many sessions on one and two learners: steps per second, how late steps come, CPU, memory,
and a learner killed under load (issue 19).

The learners run as their own processes (``python -m learner``: real gRPC, real Redis store,
one key prefix shared by both), insecure through this script's own Zenoh router on loopback.
The robots are a crowd played by this script on the bus: one liveliness token per robot and one
wildcard subscriber and queryable for all of them, answering every ActionCommand at once with an
ActionResult (a grid robot that moves where it is told, walls included), so that the robots'
own cost stays out of the learners' numbers. Each session is a template-only teaching session
(p = k = 0: no translator or knowledge) whose robot steps once per ``--step`` seconds; simulated
trainers give feedback to a tenth of the sessions each second and put a robot whose episode
ended back where it began (Replace).

How late a step is: the time between two commands to one robot, less the pause (the decision,
the checkpoint to Redis, the scheduling on the learner's pool and the two bus hops), a wait for
the trainer's Replace left out; a step more than a whole pause late is a step missed. The
learner's own ``learner_step_seconds`` (decision, command, result, checkpoint) is read from its
metrics. Failover: under
``--failover-sessions`` sessions on two learners, one is killed with SIGKILL; reported are the
seconds until each of its sessions is driven again, the commands sent twice (one session, one
sequence number, counted on the bus) and acknowledged feedback signals the sessions lost.
Router failover: the bus a mesh of two routers, the crowd joined to one and the learner to the
other, under ``--router-sessions`` sessions the crowd's router is killed (SIGKILL: its links
close at once) or frozen (SIGSTOP: nothing closes, Zenoh's link lease must run out); reported
is how long each robot went without a command beyond its pause (a wait for its trainer's
Replace left out), the unreachable time; frozen
once more with every session and router on a shorter link lease and open timeout (``TUNED``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import os
import random
import signal
import statistics
import sys
import threading
import time
import urllib.request
import uuid
from collections import Counter, defaultdict
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
from prometheus_client.parser import text_string_to_metric_families

from ling.bus import (
    PREFIX,
    PROTOBUF,
    BusConfig,
    action_from_proto,
    alive_key,
    cell_to_proto,
    environment_to_proto,
    open_session,
    put,
    robot_key,
    serve_channel,
)
from ling.env import LIVING_ROOM, Cell
from ling.learner.v1 import learner_pb2
from ling.robot.v1 import robot_pb2
from ling.security import acl
from ling.settings import RedisTarget
from ling.storage import delete_tagged
from ling.waiting import wait_until
from ling_client import LearnerClient
from ling_tools.launcher import FleetPlan, Launcher, Service, free_port

REDIS = "redis://127.0.0.1:6379/0"
#: Zenoh's link lease (10 s) and open timeout (10 s) shortened: a frozen router is noticed after
#: the lease, and a client's first try to reconnect is to it again, until the open timeout.
TUNED = (("transport/link/tx/lease", "3000"), ("transport/unicast/open_timeout", "2000"))
Override = tuple[tuple[str, str], ...]
START = (3, 0)
_quiet = logging.getLogger("bench.crowd")  # what the crowd's channels fail with, only


class Crowd:
    """Robots ``crowd-<n>`` on the bus, answered by one set of wildcard declarations; every
    command is timed and counted by its robot, session and sequence number."""

    def __init__(self, session: zenoh.Session, robots: int) -> None:
        self.session = session
        self.ids = [f"crowd-{n}" for n in range(robots)]
        self.lock = threading.Lock()
        self.cells: dict[str, Cell] = dict.fromkeys(self.ids, START)
        self.last: dict[str, tuple[str, int]] = {r: ("", 0) for r in self.ids}
        self.commands: dict[str, list[float]] = defaultdict(list)  # robot -> arrival times
        self.placed: dict[str, list[float]] = defaultdict(list)  # robot -> Replace times
        self.seen: Counter[tuple[str, int]] = Counter()  # (session, sequence) -> times
        self.declared = [
            session.declare_queryable(f"{PREFIX}/robot/*/{topic}")
            for topic in ("env", "state", "place")
        ]
        self.serving = [
            serve_channel(queryable.handler, self._answer, "crowd-query", _quiet)
            for queryable in self.declared
        ]
        self.actions = session.declare_subscriber(f"{PREFIX}/robot/*/action")
        self.serving.append(
            serve_channel(self.actions.handler, self._on_command, "crowd-action", _quiet)
        )
        self.tokens = [
            session.liveliness().declare_token(alive_key("robot-adapter", r)) for r in self.ids
        ]

    def state(self, robot: str) -> robot_pb2.RobotState:
        session_id, sequence = self.last[robot]
        cell = self.cells[robot]
        return robot_pb2.RobotState(
            robot_id=robot,
            cell=cell_to_proto(cell),
            propositions=sorted(LIVING_ROOM.label(cell)),
            last_sequence=sequence,
            last_session_id=session_id,
            fleet="home",
            boot_id="crowd",
        )

    def _answer(self, query: zenoh.Query) -> None:
        with query:
            robot, topic = str(query.key_expr).split("/")[-2:]
            with self.lock:
                if topic == "env":
                    payload = environment_to_proto(LIVING_ROOM).SerializeToString()
                else:
                    if topic == "place" and query.payload is not None:
                        cell = robot_pb2.Cell.FromString(query.payload.to_bytes())
                        self.cells[robot] = (cell.x, cell.y)
                        self.placed[robot].append(time.monotonic())
                    payload = self.state(robot).SerializeToString()
            query.reply(query.key_expr, payload, encoding=PROTOBUF)

    def _on_command(self, sample: zenoh.Sample) -> None:
        arrived = time.monotonic()
        command = robot_pb2.ActionCommand.FromString(sample.payload.to_bytes())
        robot = command.robot_id
        action = action_from_proto(command.action)
        with self.lock:
            self.commands[robot].append(arrived)
            self.seen[command.session_id, command.sequence] += 1
            if action is not None:
                self.cells[robot] = LIVING_ROOM.move(self.cells[robot], action)
            self.last[robot] = (command.session_id, command.sequence)
            state = self.state(robot)
        result = robot_pb2.ActionResult(
            robot_id=robot,
            sequence=command.sequence,
            session_id=command.session_id,
            status=robot_pb2.ACTION_STATUS_DONE,
            state=state,
        )
        put(self.session, robot_key(robot, "result"), result.SerializeToString())

    def since(self, began: float) -> dict[str, list[float]]:
        with self.lock:
            return {r: [t for t in times if t >= began] for r, times in self.commands.items()}

    def gaps(self, began: float) -> dict[str, list[float]]:
        """Per robot commanded since ``began``, the times between two of its
        commands, s, leaving out a wait for its trainer (an episode over until a Replace)."""
        found = {}
        with self.lock:
            for robot, times in self.commands.items():
                placed = self.placed[robot]
                found[robot] = [
                    b - a
                    for a, b in itertools.pairwise(t for t in times if t >= began)
                    if not any(a < p < b for p in placed)
                ]
        return found

    def silences(self, began: float) -> list[float]:
        """Per robot commanded since ``began``, its longest time between two commands, s
        (``gaps``)."""
        return [max(spans) for spans in self.gaps(began).values() if spans]

    def first(self, robot: str) -> float | None:
        """When ``robot``'s first command came."""
        with self.lock:
            times = self.commands.get(robot)
            return times[0] if times else None

    def twice(self) -> int:
        with self.lock:
            return sum(n - 1 for n in self.seen.values() if n > 1)

    def close(self) -> None:
        for token in self.tokens:
            token.undeclare()
        self.actions.undeclare()
        for queryable in self.declared:
            queryable.undeclare()
        for thread in self.serving:  # what was queued is answered before the session closes
            thread.join(timeout=10)


@dataclass
class Learner:
    service: Service
    process_id: int

    @property
    def name(self) -> str:
        return self.service.name

    @property
    def metrics(self) -> str:
        return self.service.environ["LING_METRICS_ADDRESS"]


@dataclass
class Trainers:
    """Feedback to a tenth of the sessions each second, and Replace for a robot that waits;
    what each session acknowledged is kept (its highest feedback count)."""

    clients: dict[str, LearnerClient]
    sessions: dict[str, str]  # session id -> learner name it was started on
    acknowledged: dict[str, int] = field(default_factory=dict)
    failed: int = 0
    stopping: threading.Event = field(default_factory=threading.Event)

    def run(self, avoid: set[str]) -> None:
        rng = random.Random(7)
        ids = sorted(self.sessions)
        turn = 0
        while not self.stopping.wait(1.0):
            for sid in ids[turn % 10 :: 10]:
                if self.stopping.is_set():
                    return
                self._feedback(sid, rng, avoid)
            turn += 1

    def _feedback(self, sid: str, rng: random.Random, avoid: set[str]) -> None:
        name = next(n for n in self.clients if n not in avoid)
        client = self.clients[name]
        try:
            session = client.feedback(sid, value=rng.choice((1.0, -1.0)))
            self.acknowledged[sid] = max(self.acknowledged.get(sid, 0), session.feedback_count)
            if session.status == learner_pb2.SESSION_STATUS_WAITING:
                client.replace(sid, START)
        except Exception:  # a late signal, a learner going: counted, not fatal
            self.failed += 1


def learner_service(
    plan: FleetPlan,
    name: str,
    prefix: str,
    step: float,
    workers: int,
    tuning: Override = (),
    translated: bool = False,
) -> Service:
    """A learner on the plan's bus and the benchmark's Redis prefix: its sessions template-only,
    or ``translated`` (the plan's translator and knowledge asked, as ``ling up`` runs it)."""
    address = f"127.0.0.1:{free_port()}"
    metrics = f"127.0.0.1:{free_port()}"
    environ = {
        "LING_ZENOH_MODE": "client",
        "LING_ZENOH_CONNECT": ",".join(plan.routers),
        "LING_INSECURE": "true",
        "LING_GRPC_ADDRESS": address,
        "LING_METRICS_ADDRESS": metrics,
        "LING_REDIS_URL": REDIS,
        "LING_LEARNER_REDIS_PREFIX": prefix,
        "LING_LEARNER_TOP_P": "0",
        "LING_LEARNER_TOP_K": "0",
        "LING_LEARNER_STEP_SECONDS": str(step),
        "LING_LEARNER_EPISODE_STEPS": "10000",
        "LING_LEARNER_WORKERS": str(workers),
        "LING_LOG_LEVEL": "WARNING",
    }
    if tuning:
        environ["LING_ZENOH_CONFIG_OVERRIDE"] = ";".join(f"{k}={v}" for k, v in tuning)
    if translated:
        del environ["LING_LEARNER_TOP_P"], environ["LING_LEARNER_TOP_K"]
        environ["LING_TRANSLATOR_ADDRESS"] = plan.address("translator")
        environ["LING_KNOWLEDGE_ADDRESS"] = plan.address("knowledge")
    return Service(name, "learner", environ, grpc=address)


def tuned(config: dict[str, Any], tuning: Override) -> dict[str, Any]:
    """A router's config with the ``tuning`` (key paths) set in it."""
    return acl.nested({path: json.loads(value) for path, value in tuning}, config)


@contextmanager
def fleet(
    var: Path,
    robots: int,
    learners: int,
    step: float,
    workers: int,
    routers: int = 1,
    tuning: Override = (),
    model: Path | None = None,
) -> Iterator[tuple[Crowd, Launcher, list[Learner], dict[str, LearnerClient]]]:
    """The crowd and ``learners`` on a bus of ``routers``: this script's own, then the mesh's
    (processes), the crowd joined to the last one and the learners to the first; every session
    and router with the Zenoh settings ``tuning``. With a translator ``model``, knowledge
    (SQLite) and the translator run too and the learners' sessions are translated."""
    mesh = tuple(f"tcp/127.0.0.1:{free_port()}" for _ in range(routers - 1))
    plan = FleetPlan(
        var=var,
        zenoh=f"tcp/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in ("translator", "knowledge", "learner")},
        insecure=True,
        mesh=mesh,
        extra={"translator": {"LING_TRANSLATOR_CHECKPOINT": str(model)}} if model else {},
    )
    plan.prepare()
    for endpoint in mesh:
        path = plan.router_file(endpoint)
        path.write_text(json.dumps(tuned(json.loads(path.read_text()), tuning)))
    prefix = f"bench:{uuid.uuid4().hex[:8]}"
    with ExitStack() as stack:
        own = tuned(plan.router_config(plan.zenoh), tuning)
        bus = stack.enter_context(zenoh.open(zenoh.Config.from_json5(json.dumps(own))))
        # the prefix's keys once the learners have stopped: they hold leases
        stack.callback(delete_tagged, RedisTarget(REDIS), prefix)
        launcher = Launcher(var / "logs", bus, None)
        stack.callback(launcher.stop)
        for service in plan.services():
            if service.router or (model and service.name in ("knowledge", "translator")):
                launcher.start(service, timeout=180)
        joins = BusConfig(
            mode="client", connect=tuple(reversed(plan.routers)), config_override=tuning
        )
        here = stack.enter_context(open_session(joins, None))
        crowd = Crowd(here, robots)
        stack.callback(crowd.close)
        running, clients = [], {}
        for n in range(learners):
            service = learner_service(
                plan, f"learner-{n}", prefix, step, workers, tuning, model is not None
            )
            launcher.start(service, timeout=60)
            learner = Learner(service, launcher.process(service.name).pid)
            running.append(learner)
            clients[learner.name] = stack.enter_context(LearnerClient(str(service.grpc)))
        yield crowd, launcher, running, clients


def start_sessions(
    crowd: Crowd, clients: dict[str, LearnerClient], n: int
) -> tuple[dict[str, str], float]:
    """``n`` sessions, spread over the learners in turn; their ids -> the learner's name, and
    the StartTask p50 in ms."""
    names = sorted(clients)

    def start(i: int) -> tuple[str, str, float]:
        name = names[i % len(names)]
        request = learner_pb2.StartTaskRequest(
            robot_id=crowd.ids[i], command="go to the window", trainer=f"trainer-{i}"
        )
        began = time.perf_counter()
        session = clients[name].start_task(request)
        return session.session_id, name, time.perf_counter() - began

    with ThreadPoolExecutor(4) as pool:
        started = list(pool.map(start, range(n)))
    return {sid: name for sid, name, _ in started}, statistics.median(
        t for _, _, t in started
    ) * 1e3


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def step_quantiles(learners: Sequence[Learner]) -> tuple[float, float]:
    """p50 and p99 of ``learner_step_seconds`` over the learners, from the histogram's
    buckets (linear within a bucket), ms."""
    buckets: dict[float, float] = defaultdict(float)
    for learner in learners:
        with urllib.request.urlopen(f"http://{learner.metrics}/metrics", timeout=10) as page:
            text = page.read().decode()
        for family in text_string_to_metric_families(text):
            if family.name == "learner_step_seconds":
                for sample in family.samples:
                    if sample.name.endswith("_bucket"):
                        buckets[float(sample.labels["le"])] += sample.value
    bounds = sorted(buckets)
    total = buckets[bounds[-1]] if bounds else 0.0

    def quantile(q: float) -> float:
        if not total:
            return float("nan")
        rank, below, lower = q * total, 0.0, 0.0
        for bound in bounds:
            if buckets[bound] >= rank:
                upper = bound if bound != float("inf") else lower
                share = (rank - below) / max(buckets[bound] - below, 1e-9)
                return (lower + (upper - lower) * share) * 1e3
            below, lower = buckets[bound], bound
        return lower * 1e3

    return quantile(0.5), quantile(0.99)


def lateness(gaps: dict[str, list[float]], step: float) -> list[float]:
    """How much later than the pause each step came, s, over every robot's ``Crowd.gaps``."""
    return [gap - step for spans in gaps.values() for gap in spans]


def percentile(values: Sequence[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


@dataclass
class Row:
    sessions: int
    learners: int
    steps_per_s: float
    expected_per_s: float
    late_p50_ms: float
    late_p99_ms: float
    missed: int
    learner_step_p50_ms: float
    learner_step_p99_ms: float
    start_p50_ms: float
    cpu: float  # of one core, summed over the learners
    rss_mib: float  # summed over the learners
    rss_per_session_kib: float


def measure(
    var: Path, sessions: int, learners: int, step: float, seconds: float, workers: int
) -> Row:
    with fleet(var, sessions, learners, step, workers) as (crowd, _, running, clients):
        idle = sum(rss_mib(learner.process_id) for learner in running)
        ids, start_ms = start_sessions(crowd, clients, sessions)
        trainers = Trainers(clients, ids)
        feeding = threading.Thread(target=trainers.run, args=(set(),), daemon=True)
        feeding.start()
        time.sleep(2 * step)  # every session past its first step before counting
        began = time.monotonic()
        cpu_before = sum(cpu_seconds(learner.process_id) for learner in running)
        time.sleep(seconds)
        cpu = (sum(cpu_seconds(learner.process_id) for learner in running) - cpu_before) / seconds
        arrivals, gaps = crowd.since(began), crowd.gaps(began)
        trainers.stopping.set()
        feeding.join()
        rss = sum(rss_mib(learner.process_id) for learner in running)
        p50, p99 = step_quantiles(running)
        late = lateness(gaps, step)
        return Row(
            sessions,
            learners,
            sum(len(t) for t in arrivals.values()) / seconds,
            sessions / step,
            percentile(late, 0.5) * 1e3,
            percentile(late, 0.99) * 1e3,
            sum(x > step for x in late),
            p50,
            p99,
            start_ms,
            cpu,
            rss,
            (rss - idle) * 1024 / sessions,
        )


def failover(var: Path, sessions: int, step: float, workers: int) -> dict[str, float]:
    """Kill one of two learners under load while the trainers go on (through the other from
    then on, which passes their calls to the killed one's sessions once it takes them up)."""
    with fleet(var, sessions, 2, step, workers) as (crowd, launcher, running, clients):
        ids, _ = start_sessions(crowd, clients, sessions)
        trainers = Trainers(clients, ids)
        victim = running[0]
        avoid: set[str] = set()
        feeding = threading.Thread(target=trainers.run, args=(avoid,), daemon=True)
        feeding.start()
        time.sleep(5 * step)
        victims = {sid for sid, name in ids.items() if name == victim.name}
        robot_of = {sid: sid.rpartition("-")[0] for sid in ids}
        avoid.add(victim.name)
        failed_before = trainers.failed
        launcher.process(victim.name).send_signal(signal.SIGKILL)
        at = time.monotonic()
        launcher.process(victim.name).wait()

        def driven_again() -> bool:
            arrivals = crowd.since(at)
            return all(arrivals.get(robot_of[sid]) for sid in victims)

        wait_until(driven_again, 60, interval=0.1)
        time.sleep(3 * step)  # the trainers' signals to the sessions taken up, answered
        trainers.stopping.set()
        feeding.join()
        arrivals = crowd.since(at)
        delays = [arrivals[robot_of[sid]][0] - at for sid in victims if arrivals.get(robot_of[sid])]
        survivor = clients[running[1].name]
        lost = sum(
            survivor.get_session(session_id=sid).feedback_count < count
            for sid, count in trainers.acknowledged.items()
        )
        launcher.start(victim.service, timeout=60)  # so that the fleet stops as it should
        return {
            "sessions": sessions,
            "on the killed learner": len(victims),
            "driven again": len(delays),
            "seconds to the first command, p50": percentile(delays, 0.5),
            "seconds to the first command, max": max(delays, default=float("nan")),
            "commands sent twice": crowd.twice(),
            "feedback acknowledged": sum(trainers.acknowledged.values()),
            "feedback not taken during the take-over": trainers.failed - failed_before,
            "sessions that lost acknowledged feedback": lost,
        }


def router_failover(
    var: Path,
    sessions: int,
    step: float,
    workers: int,
    signum: signal.Signals,
    seconds: float,
    tuning: Override = (),
) -> dict[str, float]:
    """``signum`` to the crowd's router under ``sessions`` on one learner, then ``seconds``
    watched; the router is killed at the end either way."""
    with fleet(var, sessions, 1, step, workers, 2, tuning) as (crowd, launcher, _, clients):
        ids, _ = start_sessions(crowd, clients, sessions)
        trainers = Trainers(clients, ids)
        feeding = threading.Thread(target=trainers.run, args=(set(),), daemon=True)
        feeding.start()
        time.sleep(5 * step)
        process = launcher.process("router-2")
        failed_before, twice_before = trainers.failed, crowd.twice()
        at = time.monotonic()
        process.send_signal(signum)
        time.sleep(seconds)
        trainers.stopping.set()
        feeding.join()
        gaps = [silence - step for silence in crowd.silences(at - 2 * step)]
        arrivals = crowd.since(at + seconds - 2 * step)
        idle = [sid for sid in ids if not arrivals.get(sid.rpartition("-")[0])]
        stuck = 0
        for sid in idle:  # not driven lately: waiting for its trainer's Replace, or stuck
            session = clients["learner-0"].get_session(session_id=sid)
            if session.status != learner_pb2.SESSION_STATUS_WAITING:
                stuck += 1
                print(f"{sid} not driven: {session.status} {session.problem}", file=sys.stderr)
        lost = sum(
            clients["learner-0"].get_session(session_id=sid).feedback_count < count
            for sid, count in trainers.acknowledged.items()
        )
        process.send_signal(signal.SIGKILL)
        return {
            "sessions": sessions,
            "seconds a robot was unreachable, p50": max(0.0, percentile(gaps, 0.5)),
            "seconds a robot was unreachable, max": max(0.0, max(gaps, default=float("nan"))),
            "sessions driven at the end": sessions - len(idle),
            "sessions neither driven nor waiting for their trainer": stuck,
            "commands sent twice": crowd.twice() - twice_before,
            "feedback not taken meanwhile": trainers.failed - failed_before,
            "sessions that lost acknowledged feedback": lost,
        }


#: Commands of the living room a trainer says (sec. 5.5 and the demo's).
COMMANDS = (
    "go to the window",
    "go to the fridge",
    "go to the window then go to the fridge",
    "go to the window without touching the oven",
    "go between the window and the fridge",
    "stay away from the oven",
)


def start_latency(
    var: Path, sessions: int, starts: int, step: float, workers: int, model: Path
) -> dict[str, float]:
    """``starts`` sessions started one after another while ``sessions`` run, translated (the
    translator and knowledge asked, as ``ling up`` runs them): each timed from the StartTask
    call to its answer and to its robot's first command."""
    with fleet(var, sessions + starts, 1, step, workers, model=model) as fleet_parts:
        crowd, launcher, _, clients = fleet_parts
        ids, _ = start_sessions(crowd, clients, sessions)
        trainers = Trainers(clients, ids)
        feeding = threading.Thread(target=trainers.run, args=(set(),), daemon=True)
        feeding.start()
        time.sleep(3 * step)
        client, rng = clients["learner-0"], random.Random(3)
        translator = launcher.process("translator").pid
        cpu_before, began_all = cpu_seconds(translator), time.monotonic()
        answered, acted = [], []
        for n in range(sessions, sessions + starts):
            robot = crowd.ids[n]
            request = learner_pb2.StartTaskRequest(
                robot_id=robot, command=rng.choice(COMMANDS), trainer=f"trainer-{n}"
            )
            began = time.monotonic()
            client.start_task(request)
            answered.append(time.monotonic() - began)
            wait_until(lambda: crowd.first(robot) is not None, 10, interval=0.002)  # noqa: B023
            acted.append((crowd.first(robot) or float("nan")) - began)
            time.sleep(rng.uniform(0, step))  # at any point of the others' pauses
        cpu = (cpu_seconds(translator) - cpu_before) / (time.monotonic() - began_all)
        trainers.stopping.set()
        feeding.join()
        return {
            "sessions running": sessions,
            "StartTask calls timed": starts,
            "StartTask answered, p50 ms": percentile(answered, 0.5) * 1e3,
            "StartTask answered, p99 ms": percentile(answered, 0.99) * 1e3,
            "command to first action, p50 ms": percentile(acted, 0.5) * 1e3,
            "command to first action, p99 ms": percentile(acted, 0.99) * 1e3,
            "translator CPU meanwhile": cpu,
        }


def table(title: str, found: dict[str, float]) -> None:
    print(f"\n| {title} | |\n|---|---|")
    for name, value in found.items():
        print(f"| {name} | {value:.2f} |" if isinstance(value, float) else f"| {name} | {value} |")


def plot(rows: Sequence[Row], path: Path) -> None:
    """p99 lateness and CPU against sessions, one line per learner count, as an SVG."""
    width, height, pad = 640, 360, 50
    most = max(r.sessions for r in rows)
    worst = max(max(r.late_p99_ms for r in rows), 1.0)

    def point(sessions: int, late: float) -> str:
        x = pad + (width - 2 * pad) * sessions / most
        return f"{x:.1f},{height - pad - (height - 2 * pad) * late / worst:.1f}"

    lines = []
    for learners, colour in ((1, "#1f77b4"), (2, "#d62728")):
        points = sorted((r.sessions, r.late_p99_ms) for r in rows if r.learners == learners)
        xy = " ".join(point(s, v) for s, v in points)
        lines.append(
            f'<polyline fill="none" stroke="{colour}" stroke-width="2" points="{xy}"/>'
            f'<text x="{width - pad}" y="{pad + 20 * learners}" fill="{colour}" '
            f'text-anchor="end">{learners} learner{"s" if learners > 1 else ""}</text>'
        )
    path.write_text(
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'font-family="sans-serif" font-size="12">'
        f'<polyline fill="none" stroke="black" '
        f'points="{pad},{pad} {pad},{height - pad} {width - pad},{height - pad}"/>'
        f'<text x="{width / 2}" y="{height - 15}" '
        f'text-anchor="middle">sessions (0 to {most})</text>'
        f'<text x="15" y="{height / 2}" transform="rotate(-90 15 {height / 2})" '
        f'text-anchor="middle">step lateness p99, ms (0 to {worst:.0f})</text>'
        + "".join(lines)
        + "</svg>\n"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", default="10,100,1000", help="session counts, comma-separated")
    parser.add_argument("--learners", default="1,2", help="learner counts, comma-separated")
    parser.add_argument("--seconds", type=float, default=20.0, help="measured per row")
    parser.add_argument("--step", type=float, default=1.0, help="each robot's pause, s")
    parser.add_argument("--workers", type=int, default=32, help="LING_LEARNER_WORKERS")
    parser.add_argument("--failover-sessions", type=int, default=200, help="0: no failover run")
    parser.add_argument(
        "--router-sessions", type=int, default=200, help="0: no router failover runs"
    )
    parser.add_argument(
        "--start-sessions", type=int, default=100, help="running while StartTask is timed; 0: none"
    )
    parser.add_argument("--starts", type=int, default=50, help="StartTask calls timed")
    parser.add_argument(
        "--model",
        type=Path,
        default=Path("var/translator/model.pt"),
        help="the translator's checkpoint for the StartTask run (make model)",
    )
    parser.add_argument("--plot", type=Path, default=Path("bench/out/learner_scale.svg"))
    parser.add_argument("--var", type=Path, default=Path("var/bench-learner-scale"))
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    counts = [int(n) for n in args.sessions.split(",")]
    learner_counts = [int(n) for n in args.learners.split(",")]
    rows = []
    for learners in learner_counts:
        for sessions in counts:
            var = args.var / f"{sessions}x{learners}"
            rows.append(measure(var, sessions, learners, args.step, args.seconds, args.workers))
            print(f"measured {sessions} sessions on {learners} learners", file=sys.stderr)
    print(
        f"Each robot steps once per {args.step:g} s; {args.seconds:g} s measured per row, on "
        f"{os.cpu_count()} cores; LING_LEARNER_WORKERS={args.workers}.\n"
    )
    print(
        "| sessions | learners | steps/s (of) | late p50 ms | late p99 ms | missed | "
        "learner step p50 / p99 ms | StartTask p50 ms | learner CPU | RSS MiB | KiB/session |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r.sessions} | {r.learners} | {r.steps_per_s:.0f} ({r.expected_per_s:.0f}) | "
            f"{r.late_p50_ms:.1f} | {r.late_p99_ms:.1f} | {r.missed} | "
            f"{r.learner_step_p50_ms:.1f} / {r.learner_step_p99_ms:.1f} | {r.start_p50_ms:.0f} | "
            f"{r.cpu:.0%} | {r.rss_mib:.0f} | {r.rss_per_session_kib:.0f} |"
        )
    if len(learner_counts) > 1 and len(counts) > 1:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot(rows, args.plot)
        print(f"\nplot: {args.plot}")
    if args.failover_sessions:
        found = failover(args.var / "failover", args.failover_sessions, args.step, args.workers)
        table("failover (SIGKILL of one of two learners)", found)
    runs = (
        (signal.SIGKILL, 10.0, (), ""),
        (signal.SIGSTOP, 40.0, (), ""),
        (signal.SIGSTOP, 20.0, TUNED, ", lease 3 s, open timeout 2 s"),
    )
    for signum, seconds, tuning, how in runs if args.router_sessions else ():
        var = args.var / f"router-{signum.name}{'-tuned' if tuning else ''}"
        found = router_failover(
            var, args.router_sessions, args.step, args.workers, signum, seconds, tuning
        )
        table(f"router failover ({signum.name} of one of two routers{how})", found)
    if args.start_sessions:
        found = start_latency(
            args.var / "start",
            args.start_sessions,
            args.starts,
            args.step,
            args.workers,
            args.model.resolve(),
        )
        table("StartTask with the translator and knowledge", found)


if __name__ == "__main__":
    main()
