"""Soak: teaching sessions in a loop against a real fleet while faults are injected.

The fleet is ``ling up``'s (the launcher's FleetPlan: knowledge, translator, grid robots and
the learner as processes, secure, their own router), on free ports. One simulated trainer per
robot teaches it over gRPC through the SDK, as ``ling teach`` / ``ling good`` / ``ling finish``
would: StartTask, a few Feedback signals (+1 or -1) a fraction of a second apart, Finish until
the learner stops restarting episodes. Meanwhile, every ``--fault-every`` seconds on average,
one fault chosen at random: kill -9 of a service (knowledge, translator, learner or a robot
adapter; the launcher starts it again), a restart of the router (the launcher's Zenoh router
closed and opened again on its endpoint), or a robot adapter stopped (SIGTERM) and started.

Reported: sessions started and completed (FINISHED); feedback the learner acknowledged (OK)
against what each session's final checkpoint counts (lost: acknowledged but not counted,
target 0; counted beyond the acknowledged: a signal whose answer was lost and that the trainer
did not send again, since Feedback is never retried); actions executed twice (target 0): the
(session, sequence) pairs of every ActionResult the robots published (not refused) that one run
of a robot (its boot id) executed more than once, heard by a subscriber on the router; beside
it, the pairs that a restarted robot executed again under the same number (a session numbers
its commands on from a restarted robot's count, which starts again at 0: new commands, old
numbers) (an action executed just before a kill -9, whose result never left,
is not seen; the robots' own count of the actions they logged executing is printed beside).
Seeds fixed: the faults, their times and the trainers' choices; what the
services do in between is not seeded, so two runs differ in detail.
"""

from __future__ import annotations

import argparse
import collections
import functools
import random
import re
import shutil
import signal
import statistics
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import TypeVar

import grpc
import zenoh

from ling.bus import robot_key
from ling.learner.v1 import learner_pb2
from ling.robot.v1 import robot_pb2
from ling.waiting import poll
from ling_client import LearnerClient
from ling_tools.launcher import (
    FleetPlan,
    Launcher,
    LaunchError,
    Service,
    free_port,
    router,
    signal_group,
)

COMMANDS = ("go to the window", "go to the fridge", "go to the window then go to the fridge")
FAULTS = ("kill knowledge", "kill translator", "kill learner", "kill robot", "router", "robot")
FINISHED = learner_pb2.SESSION_STATUS_FINISHED
RESTARTING = learner_pb2.SESSION_STATUS_RESTARTING
GIVE_UP_S = 120.0  # a session not finished by then counts as stalled (it is finished later)
T = TypeVar("T")
EXECUTED = re.compile(r"robot \S+ seq \d+ ")  # robot_adapter.bridge's line per action
TIMED_OUT = re.compile(r"gave no result for command \d+")  # ling_client.robot's, logged
ROBOT_TIMEOUT_S = 5  # LING_ROBOT_TIMEOUT: how long the learner waits for an action's result


@dataclass
class Tally:
    """What one trainer did and was told; the learner's view is read at the end."""

    started: int = 0
    completed: int = 0
    stalled: int = 0
    acknowledged: dict[str, int] = field(default_factory=lambda: collections.defaultdict(int))
    refused: collections.Counter[str] = field(default_factory=collections.Counter)
    seconds: list[float] = field(default_factory=list)  # start to FINISHED, completed ones


class Trainer(threading.Thread):
    """Teaches one robot session after session until ``stop``, counting every answer."""

    def __init__(self, client: LearnerClient, robot: str, seed: int, stop: threading.Event):
        super().__init__(name=f"trainer-{robot}", daemon=True)
        self.client, self.robot, self.stop = client, robot, stop
        self.rng = random.Random(seed)
        self.tally = Tally()

    def call(self, what: str, attempt: Callable[[], T]) -> T | None:
        """``attempt()``, or None with the failure counted by method and status."""
        try:
            return attempt()
        except grpc.RpcError as exc:
            code = exc.code() if isinstance(exc, grpc.Call) else None
            self.tally.refused[f"{what}: {code.name if code else 'error'}"] += 1
            self.stop.wait(0.5)
            return None

    def run(self) -> None:
        while not self.stop.is_set():
            session = self.call("StartTask", self.start_task)
            if session is None:
                continue
            self.tally.started += 1
            self.teach(session.session_id, time.monotonic())

    def start_task(self) -> learner_pb2.Session:
        request = learner_pb2.StartTaskRequest(
            robot_id=self.robot,
            command=self.rng.choice(COMMANDS),
            trainer="soak",
            training_mode=True,
            praise_examples=["Good job!"],
            blame_examples=["No!"],
        )
        request.step_pause.FromTimedelta(timedelta(seconds=0.1))
        return self.client.start_task(request, timeout=30)

    def teach(self, sid: str, began: float) -> None:
        for _ in range(self.rng.randint(4, 12)):
            time.sleep(self.rng.uniform(0.2, 0.6))
            value = self.rng.choice((1.0, -1.0))
            if self.call("Feedback", functools.partial(self.client.feedback, sid, value)):
                self.tally.acknowledged[sid] += 1
        while True:  # the robot is busy until its session is finished: keep at it
            session = self.call("Finish", lambda: self.client.finish(sid, timeout=30))
            late = time.monotonic() - began > GIVE_UP_S
            if session is not None and session.status == FINISHED:
                break
            if late and self.stop.is_set():
                self.tally.stalled += 1  # the soak is over
                return
            time.sleep(0.5)
        if late:
            self.tally.stalled += 1
        else:
            self.tally.completed += 1
            self.tally.seconds.append(time.monotonic() - began)


class Results:
    """Every ActionResult the robots publish, heard on the router: counts by the robot's boot
    id, session and sequence."""

    def __init__(self) -> None:
        self.executed: collections.Counter[tuple[str, str, int]] = collections.Counter()
        self._subscribers: list[zenoh.Subscriber[None]] = []

    def listen(self, session: zenoh.Session, robots: Sequence[str]) -> None:
        """Hear ``session``'s results from now on (the router's own: it sees every one)."""
        self._subscribers = [
            session.declare_subscriber(robot_key(robot, "result"), self._heard) for robot in robots
        ]

    def _heard(self, sample: zenoh.Sample) -> None:
        result = robot_pb2.ActionResult.FromString(sample.payload.to_bytes())
        if result.status != robot_pb2.ACTION_STATUS_REFUSED:
            self.executed[result.state.boot_id, result.session_id, result.sequence] += 1

    def twice(self) -> int:
        """Commands one run of a robot executed more than once."""
        return sum(1 for n in self.executed.values() if n > 1)

    def renumbered(self) -> int:
        """(session, sequence) pairs executed by more than one run of a robot."""
        boots = collections.Counter((session, sequence) for _, session, sequence in self.executed)
        return sum(1 for n in boots.values() if n > 1)


@dataclass
class Fault:
    kind: str
    recovered_s: float | None  # None: the service did not come back


class Faults:
    """Injects one fault at a time from this (the main) thread: the launcher's children die
    with the thread that started them (ling_tools.supervised)."""

    def __init__(self, plan: FleetPlan, launcher: Launcher, results: Results, seed: int) -> None:
        self.plan, self.launcher, self.results = plan, launcher, results
        self.rng = random.Random(seed)
        self.services = {s.name: s for s in plan.services()}
        self.done: list[Fault] = []

    def inject(self, kind: str) -> None:
        began = time.monotonic()
        try:
            if kind == "router":
                self.launcher.session.close()
                self.launcher.session = reopened(self.plan)
                self.results.listen(self.launcher.session, self.plan.robots)
            else:
                name = kind.removeprefix("kill ")
                if name == "robot":
                    name = f"robot-adapter/{self.rng.choice(self.plan.robots)}"
                self.restart(self.services[name], kill=kind.startswith("kill "))
        except LaunchError as exc:
            print(f"  {kind}: not back: {exc}", flush=True)
            self.done.append(Fault(kind, None))
            return
        self.done.append(Fault(kind, time.monotonic() - began))

    def restart(self, service: Service, kill: bool) -> None:
        process = self.launcher.process(service.name)
        signal_group(process, signal.SIGKILL if kill else signal.SIGTERM)
        process.wait()
        self.launcher.start(service, timeout=180)


def reopened(plan: FleetPlan) -> zenoh.Session:
    """The router again on its endpoint, as soon as the old one has let go of it."""
    opened = poll(lambda _: attempt(router, plan), timeout=30, interval=0.2)
    if opened is None:
        raise LaunchError(f"the router could not listen on {plan.zenoh} again within 30 s")
    return opened


def attempt(
    open_router: Callable[[FleetPlan], zenoh.Session], plan: FleetPlan
) -> zenoh.Session | None:
    try:
        return open_router(plan)
    except zenoh.ZError:
        return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60, help="how long (default: an hour)")
    parser.add_argument("--fault-every", type=float, default=20, help="mean s between faults")
    parser.add_argument("--robots", type=int, default=2, help="robots, each with its trainer")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--model", type=Path, default=Path("var/translator/model.pt"), help="translator model"
    )
    args = parser.parse_args()
    var = Path("bench/out/soak")
    shutil.rmtree(var, ignore_errors=True)  # a learner resumes what it finds: start empty
    plan = FleetPlan(
        var=var,
        zenoh=f"tls/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in ("translator", "knowledge", "learner")},
        robots=tuple(f"soak-{i + 1}" for i in range(args.robots)),
        body="grid",
        extra={
            "translator": {"LING_TRANSLATOR_CHECKPOINT": str(args.model.resolve())},
            "learner": {
                "LING_LEARNER_EPISODE_STEPS": "15",
                "LING_ROBOT_TIMEOUT": str(ROBOT_TIMEOUT_S),
            },
        },
    )
    held = plan.claim()
    plan.prepare()
    results = Results()
    launcher = Launcher(var / "logs", router(plan), plan.credentials())
    try:
        for service in plan.services():
            launcher.start(service, timeout=900)
        results.listen(launcher.session, plan.robots)
        soak(plan, launcher, results, args)
    finally:
        launcher.stop()
        launcher.session.close()
        held.release()


def logged_actions(logs: Path) -> int:
    """The actions the robot adapters' logs say they executed (a line per action, without its
    session): more than the results heard when a result never left or was not routed."""
    return sum(
        len(EXECUTED.findall(log.read_text(errors="replace")))
        for log in logs.glob("robot-adapter-*.log")
    )


def waited_out(logs: Path) -> int:
    """The commands whose result the learner waited for in vain (its warning per command): a
    robot gone, or restarted and no longer where the learner believes it is."""
    return len(TIMED_OUT.findall((logs / "learner.log").read_text(errors="replace")))


def counted(client: LearnerClient, sid: str) -> int:
    """The feedback the learner's last checkpoint of a session counts; 0 if it has none."""
    try:
        return client.get_session(sid, timeout=30).feedback_count
    except grpc.RpcError as exc:
        print(f"  session {sid}: {exc.code() if isinstance(exc, grpc.Call) else exc}")
        return 0


def soak(plan: FleetPlan, launcher: Launcher, results: Results, args: argparse.Namespace) -> None:
    """Trainers on threads, faults from this thread until the time is up; then the tables."""
    stop = threading.Event()
    faults = Faults(plan, launcher, results, args.seed)
    with LearnerClient(plan.address("learner"), plan.channel("soak")) as client:
        trainers = [
            Trainer(client, robot, args.seed + 1 + i, stop) for i, robot in enumerate(plan.robots)
        ]
        for trainer in trainers:
            trainer.start()
        began = time.monotonic()
        deadline = began + args.minutes * 60
        while (wait := faults.rng.expovariate(1 / args.fault_every)) < deadline - time.monotonic():
            time.sleep(max(wait, 1.0))
            kind = faults.rng.choice(FAULTS)
            faults.inject(kind)
            print(f"  {time.monotonic() - began:7.1f} s  {kind}", flush=True)
        time.sleep(max(0.0, deadline - time.monotonic()))
        stop.set()
        for trainer in trainers:
            trainer.join(timeout=300)
        shown = {
            sid: counted(client, sid) for trainer in trainers for sid in trainer.tally.acknowledged
        }
        minutes = (time.monotonic() - began) / 60
    tallies = [t.tally for t in trainers]
    acknowledged = {sid: n for t in tallies for sid, n in t.acknowledged.items()}
    lost = sum(max(0, n - shown.get(sid, 0)) for sid, n in acknowledged.items())
    extra = sum(max(0, shown.get(sid, 0) - n) for sid, n in acknowledged.items())
    seconds = [s for t in tallies for s in t.seconds]
    print(f"\n{minutes:.1f} minutes, {len(plan.robots)} robots, seed {args.seed}\n")
    print("| measure | value | target |")
    print("|---|---:|---:|")
    rows = [
        ("sessions started", sum(t.started for t in tallies), ""),
        ("sessions completed (FINISHED within 120 s)", sum(t.completed for t in tallies), ""),
        ("sessions stalled (finished later)", sum(t.stalled for t in tallies), ""),
        ("session seconds, start to finish, p50", f"{statistics.median(seconds or [0]):.1f}", ""),
        ("feedback acknowledged", sum(acknowledged.values()), ""),
        ("feedback the final sessions show", sum(shown.values()), ""),
        ("feedback lost (acknowledged, not shown)", lost, 0),
        ("feedback shown beyond the acknowledged", extra, ""),
        ("actions executed (results heard)", sum(results.executed.values()), ""),
        ("actions the robots logged executing", logged_actions(launcher.logs), ""),
        ("actions executed twice (one robot run, session, sequence)", results.twice(), 0),
        ("numbers executed again by a restarted robot (new commands)", results.renumbered(), ""),
        (
            f"commands the learner waited out (no result in {ROBOT_TIMEOUT_S} s)",
            waited_out(launcher.logs),
            "",
        ),
    ]
    for name, value, target in rows:
        print(f"| {name} | {value} | {target} |")
    print("\n| fault | injected | back up p50 s | max s | not back |")
    print("|---|---:|---:|---:|---:|")
    for kind in FAULTS:
        done = [f for f in faults.done if f.kind == kind]
        back = [f.recovered_s for f in done if f.recovered_s is not None]
        p50 = f"{statistics.median(back):.1f}" if back else "-"
        worst = f"{max(back):.1f}" if back else "-"
        print(f"| {kind} | {len(done)} | {p50} | {worst} | {len(done) - len(back)} |")
    refused = collections.Counter[str]()
    for t in tallies:
        refused.update(t.refused)
    print("\n| call failed | times |")
    print("|---|---:|")
    for what, n in sorted(refused.items()):
        print(f"| {what} | {n} |")


if __name__ == "__main__":
    main()
