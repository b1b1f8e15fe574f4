"""State-to-action latency of a teaching session over Zenoh, next to a bare Zenoh round trip.

The learner runs as its own process (``python -m learner``, real gRPC, real store); the robot is
played by this script on the bus: it holds the robot's liveliness token, answers the learner's
env, state and place queries, and answers every ActionCommand with an ActionResult. The latency
is from the moment a result leaves here to the moment the next command arrives: the learner
observes the action, checkpoints, tells its watchers, chooses the next action (over ~110
hypotheses), checkpoints again and sends it. The reference is the same path without the learner:
a state to an echo process (joined as the learner) through the same router, and an action back.
Both travel here -> router -> process -> router -> here, over mutual TLS and the router's access
control, so the ratio is what the learner adds. Rows for the SQLite and the Redis store, and the
bare round trip and the SQLite learner's step through a plain-TCP router without access control
too, the learner insecure (what TLS and the ACL cost, side by side in one run).
"""

from __future__ import annotations

import argparse
import logging
import shutil
import statistics
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import zenoh
from latency import row

from ling.bus import (
    PROTOBUF,
    BusConfig,
    action_from_proto,
    alive_key,
    cell_to_proto,
    environment_to_proto,
    open_session,
    robot_key,
    serve_channel,
)
from ling.env import LIVING_ROOM, Cell
from ling.learner.v1 import learner_pb2
from ling.robot.v1 import robot_pb2
from ling.security import pki
from ling.settings import RedisTarget
from ling.storage import delete_tagged
from ling.waiting import wait_until
from ling_client import LearnerClient
from ling_tools.launcher import FleetPlan, Launcher, Service, free_port, router

ROBOT = "bench-1"
log = logging.getLogger("bench")


class PlayedRobot:
    """The robot side of the contract, answering at once; timestamps each command."""

    def __init__(self, session: zenoh.Session, steps: int) -> None:
        self.session, self.steps = session, steps
        self.cell: Cell = (3, 0)
        self.sequence = 0
        self.session_id = ""
        self.sent_at = 0.0
        self.latencies: list[float] = []
        self.done = threading.Event()
        self.results = session.declare_publisher(robot_key(ROBOT, "result"), encoding=PROTOBUF)
        self.declared = [
            session.declare_queryable(robot_key(ROBOT, topic))
            for topic in ("env", "state", "place")
        ]
        for queryable in self.declared:
            serve_channel(queryable.handler, self._answer, "bench-query", log)
        self.actions = session.declare_subscriber(robot_key(ROBOT, "action"))
        serve_channel(self.actions.handler, self._on_command, "bench-action", log)
        # the learner teaches a robot whose token it hears, as the adapter's (ling.service)
        self.token = session.liveliness().declare_token(alive_key("robot-adapter", ROBOT))

    def state(self) -> robot_pb2.RobotState:
        return robot_pb2.RobotState(
            robot_id=ROBOT,
            cell=cell_to_proto(self.cell),
            propositions=sorted(LIVING_ROOM.label(self.cell)),
            last_sequence=self.sequence,
            last_session_id=self.session_id,
            fleet="home",  # the learner's fleet: it teaches only its own robots
        )

    def _answer(self, query: zenoh.Query) -> None:
        with query:
            topic = str(query.key_expr).rsplit("/", 1)[-1]
            if topic == "env":
                payload = environment_to_proto(LIVING_ROOM).SerializeToString()
            else:
                if topic == "place" and query.payload is not None:
                    cell = robot_pb2.Cell.FromString(query.payload.to_bytes())
                    self.cell = (cell.x, cell.y)
                payload = self.state().SerializeToString()
            query.reply(query.key_expr, payload, encoding=PROTOBUF)

    def _on_command(self, sample: zenoh.Sample) -> None:
        arrived = time.perf_counter()
        command = robot_pb2.ActionCommand.FromString(sample.payload.to_bytes())
        if self.sent_at:
            self.latencies.append(arrived - self.sent_at)
        action = action_from_proto(command.action)
        if action is not None:
            self.cell = LIVING_ROOM.move(self.cell, action)
        self.sequence, self.session_id = command.sequence, command.session_id
        result = robot_pb2.ActionResult(
            robot_id=ROBOT,
            sequence=command.sequence,
            session_id=command.session_id,
            status=robot_pb2.ACTION_STATUS_DONE,
            state=self.state(),
        )
        if len(self.latencies) >= self.steps:
            self.done.set()
            return
        self.sent_at = time.perf_counter()
        self.results.put(result.SerializeToString())

    def close(self) -> None:
        self.token.undeclare()
        self.actions.undeclare()
        self.results.undeclare()
        for queryable in self.declared:
            queryable.undeclare()


PING, PONG = robot_key(ROBOT, "state"), robot_key(ROBOT, "action")


def join(plan: FleetPlan, identity: str) -> zenoh.Session:
    """A client session of the plan's router, with ``identity``'s certificate (none when the
    plan is insecure)."""
    bus = BusConfig(mode="client", connect=(plan.zenoh,))
    return open_session(bus, None if plan.insecure else pki.credentials(plan.pki_dir, identity))


def echo(plan: FleetPlan) -> None:
    """The reference's other end, as the learner: every state (ping) back as an action (pong)."""
    with join(plan, "learner") as session:
        pong = session.declare_publisher(PONG)
        pings = session.declare_subscriber(PING)
        while True:
            pong.put(pings.handler.recv().payload.to_bytes())


def round_trips(session: zenoh.Session, plan: FleetPlan, n: int) -> list[float]:
    process = subprocess.Popen(
        [sys.executable, __file__, "--echo", plan.zenoh], stdout=subprocess.DEVNULL
    )
    try:
        pongs = session.declare_subscriber(PONG)
        payload = b"x" * 40  # about an ActionResult's size

        def routed() -> bool:  # both ways: the first pings may find no route yet
            session.put(PING, payload)
            return pongs.handler.try_recv() is not None

        if not wait_until(routed, 30, interval=0.05):
            raise RuntimeError("the echo process never answered a ping in 30 s")
        while pongs.handler.try_recv() is not None:
            pass
        times = []
        for _ in range(n):
            began = time.perf_counter()
            session.put(PING, payload)
            pongs.handler.recv()
            times.append(time.perf_counter() - began)
        pongs.undeclare()
        return times
    finally:
        process.terminate()
        process.wait()


def session_latencies(
    session: zenoh.Session, launcher: Launcher, plan: FleetPlan, store: dict[str, str], n: int
) -> list[float]:
    address = f"127.0.0.1:{free_port()}"
    service = Service(
        "learner",
        "learner",
        {
            "LING_ZENOH_MODE": "client",
            "LING_ZENOH_CONNECT": plan.zenoh,
            **({"LING_INSECURE": "true"} if plan.insecure else {"LING_PKI_DIR": str(plan.pki_dir)}),
            "LING_GRPC_ADDRESS": address,
            "LING_LEARNER_TOP_P": "0",
            "LING_LEARNER_TOP_K": "0",
            "LING_LEARNER_STEP_SECONDS": "0",
            "LING_LEARNER_EPISODE_STEPS": str(10 * n),
            "LING_LOG_LEVEL": "WARNING",
            **store,
        },
        grpc=address,
    )
    launcher.start(service, timeout=60)
    robot = PlayedRobot(session, n)
    try:
        with LearnerClient(address, plan.channel("bench")) as client:
            client.start_task(
                learner_pb2.StartTaskRequest(
                    robot_id=ROBOT,
                    command="go to the window",
                    trainer="bench",  # the token's (or, insecure, the request says who)
                    training_mode=True,
                ),
                timeout=60,
            )
            if not robot.done.wait(timeout=600):
                raise RuntimeError(f"only {len(robot.latencies)} steps in 600 s")
        return robot.latencies[10:]
    finally:
        launcher.stop()
        robot.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="steps (and round trips) timed")
    parser.add_argument("--echo", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    var = Path("bench/out/session_latency")
    if args.echo:
        echo(FleetPlan(var=var, zenoh=args.echo, insecure=args.echo.startswith("tcp/")))
        return
    shutil.rmtree(var, ignore_errors=True)  # a learner resumes what it finds: start empty
    # The bus (its router lets in the played robot), and a development PKI.
    plan = FleetPlan(var=var, zenoh=f"tls/127.0.0.1:{free_port()}", robots=(ROBOT,))
    plan.prepare()
    prefix = f"bench:{uuid.uuid4().hex[:8]}"
    plain = FleetPlan(var=var, zenoh=f"tcp/127.0.0.1:{free_port()}", insecure=True)
    with router(plain) as bus, join(plain, f"robot-adapter/{ROBOT}") as session:
        bare_plain = round_trips(session, plain, args.steps)
        insecure = session_latencies(
            session,
            Launcher(var / "logs", bus),
            plain,
            {"LING_LEARNER_DB": str(var / "insecure.db")},
            args.steps,
        )
    with router(plan) as bus:
        launcher = Launcher(var / "logs", bus, plan.credentials())
        with join(plan, f"robot-adapter/{ROBOT}") as session:
            bare = round_trips(session, plan, args.steps)
            sqlite = session_latencies(
                session,
                launcher,
                plan,
                {"LING_LEARNER_DB": str(var / "sessions.db")},
                args.steps,
            )
            redis_rows = session_latencies(
                session,
                launcher,
                plan,
                {"LING_REDIS_URL": "redis://127.0.0.1:6379/0", "LING_LEARNER_REDIS_PREFIX": prefix},
                args.steps,
            )
        delete_tagged(RedisTarget("redis://127.0.0.1:6379/0"), prefix)
    reference = statistics.median(bare) * 1e3
    print("| path | samples | p50 ms | p99 ms | p50 vs bare |")
    print("|---|---:|---:|---:|---:|")
    print(row("bare Zenoh round trip, plain TCP, no access control", bare_plain, reference))
    print(row("bare Zenoh round trip (echo process), mutual TLS + access control", bare, reference))
    print(row("state -> next action, learner on SQLite, insecure (plaintext)", insecure, reference))
    print(row("state -> next action, learner on SQLite", sqlite, reference))
    tls = statistics.median(sqlite) / statistics.median(insecure)
    print(f"a step over mutual TLS and the access control vs plaintext, p50: {tls:.3f}x")
    print(row("state -> next action, learner on Redis", redis_rows, reference))


if __name__ == "__main__":
    main()
