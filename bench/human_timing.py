"""Late feedback in a teaching session: a person's judgement comes 0.2 to 0.8 s after the step.

Teaches grid5's basic tasks 1A-1D (ch. 4, Fig. 4.5) through the learner service's session
(``TeachingSession`` over the templates of basic knowledge, no translator) on a simulated
clock: step k is shown k pauses after its episode began, the simulated trainer (theta 0.327,
sec. 4.3.9) judges every step, and her judgement comes after a reaction time: with a short
pause, after the robot showed its next step. Two kinds of trainer: *as modelled*, uniform from
0.2 to 0.8 s (Knox 2012, sec. 3.3.1, the session's default model), and *slower*, log-normal
with median 0.6 s and 28% of judgements past 0.8 s (the model is then wrong). The client adds
``--ages`` seconds before the judgement reaches the session (0: a console; about 1.2: ``ling
good``'s start). Feedback that arrives while a step is due is taken first, as the service's
turns do. A round is episodes from random undecided starts until three perfect ones in a row
(at most ``MAX_EPISODES``), then the finish signal and the restarts the session asks for.

Four ways of taking the judgement, side by side with the same trainers, starts and reaction
time streams (the k-th draw of a stream may fall on another step under another rule, as the
lessons part):

- *named, refused if late*: the client names the step it judged, and a step that is no longer
  the latest on arrival is refused (the session before this change);
- *unnamed, the latest*: no step named, credited to the latest step on arrival (before this
  change);
- *unnamed, reaction time*: no step named, dated by the client's age and shared among the
  steps shown 0.2 to 0.8 s before (this change, its default);
- *named, credited*: dated likewise, the step named is credited while it was on screen within
  0.8 s (this change; what a console does).

A task counts as learned when every formula the session learned has similarity >= 0.9 to it
(``ling_tools.similarity``, as bench/ch4_grid5.py's missions). Prints one table.
"""

from __future__ import annotations

import argparse
import heapq
import math
import random
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

from learner.reaction import Reaction
from learner.session import LateFeedback, Task, TeachingSession
from ling.env import GRID5, Cell
from ling.gltl.parser import parse
from ling.gltl.solve import Solution, solve
from ling.gltl.templates import basic_knowledge
from ling_tools.similarity import similarity
from ling_tools.simulation import settle
from ling_tools.trainers import SimulatedTrainer

TASKS = {"1A": "G !chair", "1B": "F table", "1C": "!table U charger", "1D": "G fridge"}
THETA = 0.327
EPISODE_STEPS = 20
MAX_EPISODES = 30
HUMAN = Reaction(0.2, 0.8)  # this change's default model of the trainer
NONE = Reaction(0.0, 0.0)  # the session before this change: feedback is about the latest step
TRAINERS: dict[str, Callable[[random.Random], float]] = {
    "as modelled": lambda rng: rng.uniform(HUMAN.min_seconds, HUMAN.max_seconds),
    "slower": lambda rng: rng.lognormvariate(math.log(0.6), 0.5),
}
KNOWN = basic_knowledge(GRID5.propositions)


@dataclass(frozen=True)
class Rule:
    name: str
    reaction: Reaction  # the session's model of the trainer
    named: bool  # whether the client names the step judged
    dated: bool  # whether the session takes the client's age (else: given on arrival)


RULES = (
    Rule("named, refused if late", NONE, named=True, dated=False),
    Rule("unnamed, the latest", NONE, named=False, dated=False),
    Rule("unnamed, reaction time", HUMAN, named=False, dated=True),
    Rule("named, credited", HUMAN, named=True, dated=True),
)


@dataclass(frozen=True)
class Lesson:
    learned: bool
    episodes: int
    given: int  # judgements the trainer gave
    refused: int  # of them, refused as late


@dataclass(frozen=True)
class Judgement:
    arrives: float
    given: float
    step: int
    value: float

    def __lt__(self, other: Judgement) -> bool:
        return self.arrives < other.arrives


class Lessons:
    """One round of one task under one rule, on a simulated clock."""

    def __init__(
        self, target: Solution, rule: Rule, pause: float, trainer: str, age: float, seed: int
    ) -> None:
        self.rule, self.pause, self.age = rule, pause, age
        self.reaction = TRAINERS[trainer]
        self.rng = random.Random(seed)
        self.reactions = random.Random(seed + 1)
        self.trainer = SimulatedTrainer(target, theta=THETA, seed=self.rng.randrange(1 << 30))
        self.starts = [c for c in GRID5.cells if not target.ended(target.start(c))]
        task = Task(
            f"s{seed}", "kuri", "", "ann", "home", False, True, pause, reaction=rule.reaction
        )
        self.session = TeachingSession.create(
            task, GRID5, self.starts[0], known=KNOWN, translated=[], matches=[]
        )
        self.clock = 0.0
        self.due: list[Judgement] = []
        self.given = self.refused = 0

    def deliver(self, until: float) -> None:
        """Take the judgements that arrived before ``until``, in the order they arrived."""
        while self.due and self.due[0].arrives < until:
            said = heapq.heappop(self.due)
            self.given += 1
            try:
                step = said.step if self.rule.named else 0
                at = said.given if self.rule.dated else said.arrives
                self.session.feedback(said.value, step, at=at)
            except LateFeedback:
                self.refused += 1

    def episode(self, start: Cell) -> bool:
        """The robot put in ``start`` acts until the trainer's task ends; whether every action
        was right."""
        session, trainer = self.session, self.trainer
        session.begin_episode(start)
        trainer.start_episode(start)
        perfect = True
        while session.acting and not trainer.episode_ended:
            self.clock += self.pause
            self.deliver(until=self.clock)
            pending = session.next_action()
            perfect &= trainer.correct(pending.action)
            cell = GRID5.move(session.cell, pending.action)
            session.arrived(cell, EPISODE_STEPS, at=self.clock)
            said = trainer.react(pending.action, cell)
            if said is not None:
                given = self.clock + self.reaction(self.reactions)
                judged = Judgement(given + self.age, given, session.step, said.value)
                heapq.heappush(self.due, judged)
        self.deliver(until=float("inf"))  # the last judgements, before the robot is moved
        trainer.end_episode()
        self.clock += 5.0  # the trainer puts the robot somewhere else
        return perfect

    def run(self) -> tuple[list[str], int]:
        """The formulas learned, and the episodes it took."""
        episodes = 0
        while not self.trainer.wants_finish and episodes < MAX_EPISODES:
            self.episode(self.rng.choice(self.starts))
            episodes += 1

        def restart(cell: Cell) -> None:
            nonlocal episodes
            self.episode(cell)
            episodes += 1

        settle(self.session, self.trainer, restart)  # she answers as her task says
        return self.session.learned, episodes


def lesson(task: str, rule: Rule, pause: float, trainer: str, age: float, seed: int) -> Lesson:
    target = solve(parse(TASKS[task]), GRID5)
    lessons = Lessons(target, rule, pause, trainer, age, seed)
    learned, episodes = lessons.run()
    alike = min(similarity(solve(parse(f), GRID5), target, runs=4, seed=seed) for f in learned)
    return Lesson(alike >= 0.9, episodes, lessons.given, lessons.refused)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trainers", type=int, default=50, help="simulated trainers per task")
    parser.add_argument("--pauses", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    parser.add_argument("--ages", type=float, nargs="+", default=[0.0, 1.2])
    parser.add_argument("--kinds", nargs="+", default=list(TRAINERS), choices=list(TRAINERS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    began = time.perf_counter()
    print(f"{args.trainers} trainers per task, theta {THETA}, seed {args.seed}\n")
    print("| trainer | age | pause | rule | learned 1A / 1B / 1C / 1D | all | episodes | refused |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in args.kinds:
        for age in args.ages:
            for pause in args.pauses:
                for rule in RULES:
                    print(row(kind, age, pause, rule, args.trainers, args.seed), flush=True)
    print(f"\n{time.perf_counter() - began:.0f} s")


def row(kind: str, age: float, pause: float, rule: Rule, trainers: int, seed: int) -> str:
    by_task = [
        [lesson(task, rule, pause, kind, age, seed * 1000 + i) for i in range(trainers)]
        for task in TASKS
    ]
    lessons = [one for each in by_task for one in each]
    shares = " / ".join(f"{100 * statistics.mean(x.learned for x in each):.0f}" for each in by_task)
    refused = sum(x.refused for x in lessons) / sum(x.given for x in lessons)
    return (
        f"| {kind} | {age:g} s | {pause:g} s | {rule.name} | {shares} % "
        f"| {100 * statistics.mean(x.learned for x in lessons):.0f}% "
        f"| {statistics.mean(x.episodes for x in lessons):.1f} | {100 * refused:.0f}% |"
    )


if __name__ == "__main__":
    main()
