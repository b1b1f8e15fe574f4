"""The teaching demo (`make demo`): a simulated trainer teaches robot kuri-1 the four living-room
missions of sec. 5.5 by decomposition, in words, then kuri-2 runs one of them untaught.

Everything goes through the running services, as a person's app would: the launcher starts
knowledge, translator, two robot adapters (pybullet Kuris) and the learner; the trainer talks
to the learner over gRPC only (StartTask, Replace, Feedback with text, Finish, WatchSession).
The trainer is the seed's: she judges each action against the task she means, says one of the
phrases the seed's participant used ("Good job!", "No, it's the wrong way."), wrong with the
probability measured on people (theta = 0.327, sec. 4.3.9), after some blames repeats the task
as an instruction (translated and filtered, Alg. 7), picks the robot up when the task is
over, and says "finish" after three perfect episodes in a row (sec. 4.3.5). What kuri-1 learns
is shared with the fleet; kuri-2 is then told one mission by another trainer, who first
confirms the shared entry (a fleet's robots carry out another trainer's entry without feedback
only once someone else vouched for it: LING_KNOWLEDGE_CONFIRMATIONS), and gets no feedback at
all. Prints a transcript and a summary, saves ``<var>/demo/trajectories.png``.
"""

from __future__ import annotations

import queue
import random
import shutil
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import cast

import grpc

from learner.algorithms.questions import Kind, Question
from ling.bus import action_from_proto
from ling.env import LIVING_ROOM, Cell
from ling.gltl.parser import parse
from ling.gltl.solve import Solution, solve
from ling.knowledge.v1 import knowledge_pb2
from ling.learner.v1 import learner_pb2
from ling_client import KnowledgeClient, LearnerClient
from ling_tools.launcher import FleetPlan, Launcher, LaunchError, free_port, router
from ling_tools.similarity import similarity
from ling_tools.trainers import SimulatedTrainer

THETA = 0.327
PRAISE = ["Good job!", "Keep going!", "Yes!", "Great!"]
BLAME = ["No!", "This is wrong", "Go back!", "No, it's the wrong way."]
MISSIONS = [  # (mission, its rounds: command and the formula the trainer means)
    (
        "go to the window then go to the fridge",
        [
            ("go to the window", "F window"),
            ("go to the fridge", "F fridge"),
            ("go to the window then go to the fridge", "F (window & F fridge)"),
        ],
    ),
    (
        "go to the window without touching the oven",
        [("go to the window without touching the oven", "!oven U window")],
    ),
    (
        "go between the window and the fridge",
        [("go between the window and the fridge", "G F (window & F fridge)")],
    ),
    (
        "never touch the window until you arrive at the oven",
        [("never touch the window until you arrive at the oven", "!window U oven")],
    ),
]
EPISODE_STEPS = 25
MAX_EPISODES = 30
STEP_SECONDS = 0.3
INSTRUCT = 0.15  # after a blame, how often she says the task again (Alg. 7 feedback)
WAITING = learner_pb2.SESSION_STATUS_WAITING
RESTARTING = learner_pb2.SESSION_STATUS_RESTARTING
ASKING = learner_pb2.SESSION_STATUS_ASKING


@dataclass
class RoundResult:
    command: str
    target: str
    learned: list[str]
    episodes: int
    feedback: int
    late: int  # feedback refused: about a step past the trainer's slowest reaction
    instructions: int  # of the feedback, the task said again (Alg. 7)
    seconds: float
    shown: list[Cell] = field(default_factory=list)  # the last perfect episode, else the last
    questions: int = 0  # the robot asked, and she answered


def question_of(message: learner_pb2.Question) -> Question:
    """The question a Session carries, as the trainer's model of her task answers it."""
    name = learner_pb2.QuestionKind.Name(message.kind).removeprefix("QUESTION_KIND_").lower()
    return Question(cast(Kind, name), message.place, message.other)


class Watch:
    """A session's event stream, read on a thread of its own."""

    def __init__(self, client: LearnerClient, session_id: str) -> None:
        self.events: queue.Queue[learner_pb2.WatchSessionResponse | None] = queue.Queue()
        self.stream = client.watch_session(session_id)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        try:
            for event in self.stream:
                self.events.put(event)
        except grpc.RpcError:
            pass
        self.events.put(None)

    def steps(
        self, begun: learner_pb2.Session, timeout: float = 60.0
    ) -> Iterator[learner_pb2.Step]:
        """The steps of the episode ``begun`` started, until the robot waits (tasks ended)."""
        while True:
            event = self.events.get(timeout=timeout)
            if event is None:
                return
            if event.HasField("step"):
                if event.step.episode == begun.episode and event.step.step > begun.step:
                    yield event.step
            elif (
                event.session.episode == begun.episode
                and event.session.step >= begun.step
                and event.session.status in (WAITING, learner_pb2.SESSION_STATUS_FINISHED)
            ):
                return

    def close(self) -> None:
        self.stream.cancel()  # type: ignore[no-untyped-call]


class Trainer:
    """The seed's participant, simulated, speaking through the learner's gRPC API."""

    def __init__(
        self,
        client: LearnerClient,
        name: str,
        seed: int,
        theta: float = THETA,
        step_seconds: float = STEP_SECONDS,
    ) -> None:
        self.client, self.name = client, name
        self.rng = random.Random(seed)
        self.theta, self.step_seconds = theta, step_seconds
        self.instructions = 0  # spoken so far

    def say(self, session_id: str, approve: bool, step: int, command: str) -> bool:
        """Praise or blame; after a blame, now and then the task again as an instruction."""
        said = self.utter(session_id, self.rng.choice(PRAISE if approve else BLAME), step)
        if said and not approve and self.rng.random() < INSTRUCT:
            self.instructions += self.utter(session_id, command, step)
        return said

    def utter(self, session_id: str, text: str, step: int) -> bool:
        try:
            self.client.feedback(session_id, text=text, step=step, timeout=30)
        except grpc.RpcError as exc:
            if exc.code() == grpc.StatusCode.FAILED_PRECONDITION:
                return False  # too late: the step left the screen too long ago
            raise
        print(f"      step {step}: {text!r}")
        return True

    def episode(
        self,
        session_id: str,
        watch: Watch,
        trainer: SimulatedTrainer | None,
        session: learner_pb2.Session,
        stats: RoundResult,
    ) -> bool:
        """The episode that ``session`` (as it began) starts; whether it was perfect."""
        start = (session.cell.x, session.cell.y)
        restart = session.status == RESTARTING
        print(f"    episode {session.episode} from {start}{' (restart)' if restart else ''}")
        trajectory, perfect = [start], True
        if trainer is not None:
            trainer.start_episode(start)
        for steps, step in enumerate(watch.steps(session), start=1):
            action = action_from_proto(step.action)
            cell = (step.arrived.x, step.arrived.y)
            trajectory.append(cell)
            if trainer is not None and action is not None:
                perfect &= trainer.correct(action)
                said = trainer.react(action, cell)
                if said is not None:
                    if self.say(session_id, said.value > 0, step.step, stats.command):
                        stats.feedback += 1
                    else:
                        stats.late += 1
                if trainer.episode_ended:
                    break
            if steps >= EPISODE_STEPS:
                break
        print(f"      path {' '.join(f'{x},{y}' for x, y in trajectory)}")
        if perfect or not stats.shown:
            stats.shown = trajectory
        if trainer is None:
            return True
        trainer.end_episode()
        return trainer.wants_finish

    def teach(
        self, robot: str, command: str, target_text: str, share: bool, training: bool
    ) -> RoundResult:
        began = time.monotonic()
        target = solve(parse(target_text), LIVING_ROOM)
        request = learner_pb2.StartTaskRequest(
            robot_id=robot,
            command=command,
            trainer=self.name,
            share=share,
            training_mode=training,
            praise_examples=["Good job!"],
            blame_examples=["No!"],
        )
        request.step_pause.FromTimedelta(timedelta(seconds=self.step_seconds))
        session = self.client.start_task(request)
        sid = session.session_id
        sources = {
            learner_pb2.HypothesisSource.Name(h.source).removeprefix("HYPOTHESIS_SOURCE_").lower()
            for h in session.hypotheses[:5]
        }
        print(
            f"  {self.name} to {robot}: {command!r}  [session {sid}, round {session.round}, "
            f"best guess {session.hypotheses[0].formula} from {', '.join(sorted(sources))}]"
        )
        stats = RoundResult(command, target_text, [], 0, 0, 0, 0, 0.0)
        instructed = self.instructions
        watch = Watch(self.client, sid)
        simulated = (
            SimulatedTrainer(target, theta=self.theta, seed=self.rng.randrange(1 << 30))
            if training
            else None
        )
        starts = undecided_starts(target)
        try:
            while stats.episodes < MAX_EPISODES:
                stats.episodes += 1
                x, y = self.rng.choice(starts)
                begun = self.client.replace(sid, (x, y))
                if self.episode(sid, watch, simulated, begun, stats):
                    break
            session = self.client.finish(sid)
            while session.status in (RESTARTING, ASKING):
                if session.status == ASKING:
                    assert simulated is not None  # only a robot in training mode asks
                    yes = simulated.answer(question_of(session.question))
                    print(f"    robot asks: {session.question.text}  {'yes' if yes else 'no'}")
                    stats.questions += 1
                    session = self.client.answer(sid, yes)
                    continue
                stats.episodes += 1
                self.episode(sid, watch, simulated, session, stats)
                session = self.client.finish(sid)
        finally:
            watch.close()
        stats.learned = list(session.learned)
        stats.instructions = self.instructions - instructed
        stats.seconds = time.monotonic() - began
        print(f"    finish: learned {' | '.join(stats.learned) or 'nothing'}")
        return stats


def confirm(
    knowledge: KnowledgeClient, trainer: str, fleet: str, command: str
) -> list[knowledge_pb2.KnowledgeEntry]:
    """``trainer`` vouches for what the other trainers of ``fleet`` shared for ``command``; the
    entries confirmed."""
    return [
        knowledge.confirm(e.id, trainer, fleet)
        for e in knowledge.entries(trainer, fleet)
        if e.command == command and e.trainer != trainer
    ]


def undecided_starts(target: Solution) -> list[Cell]:
    cells = [c for c in LIVING_ROOM.cells if not target.ended(target.start(c))]
    return cells or list(LIVING_ROOM.cells)


def score(learned: list[str], target: str) -> float:
    """The least similar learned formula's similarity to the target (sec. 4.3.7)."""
    if not learned:
        return 0.0
    goal = solve(parse(target), LIVING_ROOM)
    return min(similarity(solve(parse(f), LIVING_ROOM), goal, runs=4) for f in learned)


def run(var: Path, seed: int = 0, body: str = "pybullet") -> int:
    state = var / "demo"
    shutil.rmtree(state, ignore_errors=True)  # a demo starts from an empty fleet memory
    plan = FleetPlan(
        var=state,
        zenoh=f"tls/127.0.0.1:{free_port()}",
        ports={name: free_port() for name in ("translator", "knowledge", "learner")},
        body=body,
        extra={
            "translator": {
                "LING_TRANSLATOR_CHECKPOINT": str((var / "translator/model.pt").resolve())
            },
            "learner": {"LING_LEARNER_EPISODE_STEPS": str(EPISODE_STEPS)},
        },
    )
    print(__doc__.split("\n\n")[0] if __doc__ else "", "\n")
    plan.prepare()
    with router(plan) as bus:
        launcher = Launcher(state / "logs", bus, plan.credentials())
        try:
            for service in plan.services():
                print(f"starting {service.name}", flush=True)
                launcher.start(service, timeout=900, progress=lambda line: print("  " + line))
            return _teach(plan, state, seed)
        except LaunchError as exc:
            print(f"demo: {exc}")
            return 1
        finally:
            codes = launcher.stop()
            print("stopped: " + ", ".join(f"{n} ({c})" for n, c in codes.items()))


def _teach(plan: FleetPlan, state: Path, seed: int) -> int:
    """Ann teaches kuri-1, then bob tells kuri-2; each calls as themself (their own token)."""
    with (
        LearnerClient(plan.address("learner"), plan.channel("ann")) as as_ann,
        LearnerClient(plan.address("learner"), plan.channel("bob")) as as_bob,
        KnowledgeClient(plan.address("knowledge"), plan.channel("bob")) as bobs_knowledge,
    ):
        return _rounds(as_ann, as_bob, bobs_knowledge, plan.fleet, state, seed)


def _rounds(
    as_ann: LearnerClient,
    as_bob: LearnerClient,
    bobs_knowledge: KnowledgeClient,
    fleet: str,
    state: Path,
    seed: int,
) -> int:
    began = time.monotonic()
    ann = Trainer(as_ann, "ann", seed)
    results: list[tuple[str, RoundResult]] = []
    print("\n== kuri-1 learns the four missions of sec. 5.5, round by round ==")
    for mission, rounds in MISSIONS:
        print(f"\nmission: {mission}")
        for command, target in rounds:
            results.append((mission, ann.teach("kuri-1", command, target, True, True)))
    print("\n== kuri-2 is told a mission by bob, and gets no feedback ==")
    bob = Trainer(as_bob, "bob", seed + 1)
    mission, rounds = MISSIONS[0]
    for entry in confirm(bobs_knowledge, bob.name, fleet, mission):
        print(f"  bob confirms {entry.trainer}'s {entry.command!r} -> {entry.formula}")
    shared = bob.teach("kuri-2", mission, rounds[-1][1], share=False, training=False)
    print("\n== summary ==")
    print(
        f"{'robot':7} {'command':54} {'episodes':>8} {'feedback':>8} {'instr':>5} {'late':>4} "
        f"{'asked':>5} {'seconds':>7}  {'similarity':>10}  learned"
    )
    rows = [("kuri-1", r) for _, r in results] + [("kuri-2", shared)]
    for robot, r in rows:
        print(
            f"{robot:7} {r.command:54} {r.episodes:8d} {r.feedback:8d} {r.instructions:5d} "
            f"{r.late:4d} {r.questions:5d} "
            f"{r.seconds:7.1f}  {score(r.learned, r.target):10.2f}  {' | '.join(r.learned)}"
        )
    picture = state / "trajectories.png"
    plot(rows, picture)
    print(
        f"\n{time.monotonic() - began:.0f} s of teaching; trajectories (each round's last "
        f"perfect episode): {picture}; logs: {state / 'logs'}"
    )
    return 0 if shared.learned and shared.feedback == 0 else 1


def plot(rows: list[tuple[str, RoundResult]], path: Path) -> None:
    """The last episode of every round on the living-room grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    env = LIVING_ROOM
    fig, axes = plt.subplots(1, len(rows), figsize=(2.2 * len(rows), 3.2))
    for ax, (robot, r) in zip(axes, rows, strict=True):
        for name, cells in env.propositions.items():
            for x, y in cells:
                ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, color="#dde6f0"))
                ax.text(x, y, name, ha="center", va="center", fontsize=6)
        xs, ys = zip(*r.shown, strict=True) if r.shown else ((), ())
        ax.plot(xs, ys, "-o", color="#c0392b", markersize=3, linewidth=1.5)
        if xs:
            ax.plot(xs[0], ys[0], "s", color="#27ae60", markersize=6)
        ax.set_xlim(-0.5, env.width - 0.5)
        ax.set_ylim(-0.5, env.height - 0.5)
        ax.set_xticks(range(env.width))
        ax.set_yticks(range(env.height))
        ax.grid(True, linewidth=0.3)
        ax.set_aspect("equal")
        ax.set_title(f"{robot}\n{r.command[:28]}", fontsize=6)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
