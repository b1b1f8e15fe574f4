"""Instructions in a teaching session: the seed's raise against the likelihood-weighted one.

Replays the teaching demo's rounds for kuri-1 (``ling_tools.demo.MISSIONS``) offline, without the
services: each round's session is built as the learner service builds it
(``TeachingSession.create`` over basic knowledge and what the robot learned in the earlier
rounds, the bootstrap translator's top 5 translations of the command, in process, and the
earlier rounds' formulas as what knowledge proposes), and taught by the demo's simulated
trainer (theta 0.327; after a blame, with probability 0.15, the command said again, its top 3
translations an instruction, Alg. 7). The demo caps a round at 30 episodes before the finish
signal. Three rules side by side, with the same trainers' seeds: the seed's (every named
translation raised alike), the weighted one (each raised by its probability relative to the
likeliest named one, ``learner.algorithms.language``) with restarts only at the finish signal,
and the service's: weighted, and asking about places before it restarts (issue 22,
``learner.algorithms.questions``; the trainer answers as her formula says).
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from learner.peers import Match
from learner.session import Task, TeachingSession
from ling.env import LIVING_ROOM
from ling.gltl.formula import Formula, normal_form
from ling.gltl.parser import parse
from ling.gltl.solve import solve
from ling.gltl.templates import basic_knowledge
from ling_tools.demo import EPISODE_STEPS, INSTRUCT, MAX_EPISODES, MISSIONS, THETA, undecided_starts
from ling_tools.simulation import finish_lesson, run_episode
from ling_tools.trainers import SimulatedTrainer
from translator.bootstrap import DEFAULT_CHECKPOINT
from translator.engine import Translator


@dataclass(frozen=True)
class Rule:
    weighted: bool  # instructions raised by their probability
    asks: bool  # questions about places at the finish signal


RULES = {
    "the seed's: all alike": Rule(weighted=False, asks=False),
    "weighted, restarts only": Rule(weighted=True, asks=False),
    "weighted, asks (the service's)": Rule(weighted=True, asks=True),
}
TOP_P, TOP_Q, TOP_K = 5, 3, 3  # the learner service's defaults (learner.config)


@dataclass(frozen=True)
class Translated:
    formulas: list[Formula]  # best first
    log_probabilities: list[float]

    @classmethod
    def of(cls, translator: Translator, command: str, k: int) -> Translated:
        """The top k, as the service decodes them (a beam of k + 2: the top 3 of a request for
        5 need not be those of a request for 3)."""
        candidates = translator.translate(command, sorted(LIVING_ROOM.propositions), k=k)
        return cls([c.formula for c in candidates], [c.log_probability for c in candidates])


@dataclass(frozen=True)
class Lesson:
    exact: bool
    episodes: int
    feedback: int  # evaluative signals and instructions
    questions: int  # asked, and answered


def teach(
    command: str,
    target: Formula,
    learned: Sequence[Formula],
    translated: Translated,
    instruction: Translated,
    rule: Rule,
    seed: int,
) -> Lesson:
    """One round, as the demo teaches it: ``translated`` makes hypotheses, ``instruction`` is
    what the command said again translates to."""
    known = [*basic_knowledge(LIVING_ROOM.propositions), *learned]
    task = Task(f"bench-{seed}", "kuri-1", command, "ann", "demo", False, True, 0.0)
    session = TeachingSession.create(
        task,
        LIVING_ROOM,
        (0, 0),
        known,
        translated.formulas,
        [Match(f, 0.0, trusted=True) for f in learned[-TOP_K:]],
    )
    learner = session.learner
    if not rule.asks:
        learner.max_questions = 0
    solution = solve(target, LIVING_ROOM)
    rng = random.Random(seed)
    trainer = SimulatedTrainer(solution, theta=THETA, seed=rng.randrange(1 << 30))
    said = 0

    def after_blame() -> None:
        nonlocal said
        if rng.random() < INSTRUCT:
            said += 1
            probabilities = instruction.log_probabilities if rule.weighted else None
            session.instruct(instruction.formulas, 0, probabilities)

    starts = undecided_starts(solution)
    feedback = episodes = 0
    while episodes < MAX_EPISODES and not trainer.wants_finish:
        episodes += 1
        start = rng.choice(starts)
        feedback += run_episode(learner, trainer, start, EPISODE_STEPS, after_blame).feedback
        trainer.end_episode()
    result, more = finish_lesson(learner, trainer, EPISODE_STEPS, after_blame=after_blame)
    exact = list(result.learned) == [normal_form(target)]
    asked = len(learner.questions_asked)
    return Lesson(exact, episodes + learner.restarts, feedback + more + said, asked)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trainers", type=int, default=100, help="seeds per round and rule")
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    args = parser.parse_args()
    translator = Translator.load(args.checkpoint)
    rounds = [(command, parse(target)) for _, steps in MISSIONS for command, target in steps]
    print(f"{len(rounds)} rounds of the demo, {args.trainers} simulated trainers each")
    print(
        "| round | rule | exact | episodes (mean) | feedback (mean) | questions (mean) "
        "| seconds so far |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    taught: dict[str, list[Lesson]] = {rule: [] for rule in RULES}
    seconds = dict.fromkeys(RULES, 0.0)
    learned: list[Formula] = []
    for command, target in rounds:
        translated = Translated.of(translator, command, TOP_P)
        instruction = Translated.of(translator, command, TOP_Q)
        for rule, how in RULES.items():
            started = time.perf_counter()
            lessons = [
                teach(command, target, learned, translated, instruction, how, seed)
                for seed in range(args.trainers)
            ]
            seconds[rule] += time.perf_counter() - started
            taught[rule] += lessons
            print(f"| {command} | {rule} | {summary(lessons)} | {seconds[rule]:.1f} |", flush=True)
        learned.append(normal_form(target))
    for rule, lessons in taught.items():
        print(f"| all rounds | {rule} | {summary(lessons)} | {seconds[rule]:.1f} |")
    seeds, weighted, asks = (sum(x.episodes for x in taught[rule]) for rule in RULES)
    print(f"episodes, the seed's rule / the weighted one: {seeds / weighted:.2f}x")
    print(f"episodes, restarts only / asking too: {weighted / asks:.2f}x")


def summary(lessons: list[Lesson]) -> str:
    """Exact rounds, mean episodes and mean feedback, as table cells."""
    exact = sum(lesson.exact for lesson in lessons)
    episodes = statistics.mean(lesson.episodes for lesson in lessons)
    feedback = statistics.mean(lesson.feedback for lesson in lessons)
    questions = statistics.mean(lesson.questions for lesson in lessons)
    return f"{exact}/{len(lessons)} | {episodes:.1f} | {feedback:.1f} | {questions:.1f}"


if __name__ == "__main__":
    main()
