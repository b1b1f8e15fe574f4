"""Chapter 4 on grid5: basic tasks 1A-1D (Fig. 4.5) and missions 2A-2E through curricula.

Protocol of sec. 4.3.5. A round starts the robot in a random cell where the task is not decided on
arrival (so always the fridge for 1D, as in the seed); the
simulated trainer gives +1 / -1 on every action (ideal, or wrong with probability theta =
0.327); an episode ends when the task ends or after ``EPISODE_STEPS`` steps, then a new random
start; the round ends after three perfect episodes in a row (every action optimal for the task)
or after ``MAX_EPISODES``. Our learner is LING with evaluative feedback (Alg. 3) over H0: it
acts to split the votes while more than two hypotheses lead and follows the best one otherwise,
and its finish signal comes with the trainer's. TAMER and COACH get the augmented state of sec.
4.3.5 (cell plus order of visited landmarks).

Missions: each simulated trainer teaches the curriculum of its mission round by round, at
theta = 0.327; success is the similarity of the learned formulas (the least similar, sec. 4.3.7)
to the mission at thresholds 0.9 and 0.7. Prints tables, saves ``bench/out/ch4_*.png``.
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from learner.algorithms.base import Learner
from learner.algorithms.coach import Coach
from learner.algorithms.curriculum import Curriculum
from learner.algorithms.hypothesis_learner import HypothesisLearner
from learner.algorithms.tamer import Tamer
from learner.algorithms.votes import Votes
from ling.env import GRID5, Cell
from ling.gltl.parser import parse
from ling.gltl.solve import Solution, solve
from ling.gltl.templates import basic_knowledge, hypotheses
from ling_tools.similarity import similarity
from ling_tools.simulation import conclude, run_episode
from ling_tools.trainers import SimulatedTrainer

OUT = Path(__file__).parent / "out"
EPISODE_STEPS = 20
MAX_EPISODES = 300
TASKS = {"1A": "G !chair", "1B": "F table", "1C": "!table U charger", "1D": "G fridge"}
MISSIONS = {
    "2A": ("F (table & F G charger)", ["F table", "F charger", "F G charger"]),
    "2B": (
        "!(chair | table) U charger",
        # G (chair | table) cannot be taught on grid5: from the only cells where it is not
        # decided on arrival it behaves as G chair or as G table.
        ["G !chair", "G !table", "G (!chair & !table)", "F charger"],
    ),
    "2C": ("F (table & F fridge)", ["F table", "F fridge"]),
    "2D": ("!table U (charger & F chair)", ["!table U charger", "F chair"]),
    "2E": ("G F (table & F fridge)", ["F table", "F fridge", "F (table & F fridge)"]),
}


@dataclass
class RoundResult:
    episodes_to_perfect: int  # episodes before the first perfect one (MAX_EPISODES if none)
    feedback: int  # signals given in the round
    to_learn: int  # signals before the three closing perfect episodes began
    episodes: int
    finished: bool  # three perfect episodes in a row were reached
    questions: int  # asked after the finish signal (issue 22), each answered by the trainer


def run_round(
    learner: Learner,
    target: Solution,
    theta: float,
    rng: random.Random,
    start_of: Callable[[random.Random], Cell],
    answer_error: float = 0.0,
) -> RoundResult:
    """Episodes until three perfect ones in a row; then the finish signal, with the restarts
    and questions the learner asks for when its hypotheses are still ambiguous (sec. 4.3.7)."""
    trainer = SimulatedTrainer(
        target, theta=theta, seed=rng.randrange(1 << 30), answer_error=answer_error
    )
    feedback = 0

    def episode(start: Cell) -> bool:
        nonlocal feedback
        voter = learner.current if isinstance(learner, Curriculum) else learner
        if isinstance(voter, HypothesisLearner):
            voter.training = len(voter.leaders()) > voter.finish_at
        done = run_episode(learner, trainer, start, EPISODE_STEPS)
        feedback += done.feedback
        return done.perfect

    first_perfect, streak, episodes, to_learn = None, 0, 0, 0
    while streak < 3 and episodes < MAX_EPISODES:
        episodes += 1
        before = feedback
        if episode(start_of(rng)):
            first_perfect = episodes - 1 if first_perfect is None else first_perfect
            to_learn = before if streak == 0 else to_learn
            streak += 1
        else:
            streak = 0

    def restart(cell: Cell) -> None:
        nonlocal episodes
        episode(cell)
        episodes += 1

    _, questions = conclude(learner, trainer, restart, MAX_EPISODES)
    return RoundResult(
        first_perfect if first_perfect is not None else MAX_EPISODES,
        feedback,
        to_learn if streak == 3 else feedback,
        episodes,
        streak == 3,
        questions,
    )


def starts_for(target: Solution) -> Callable[[random.Random], Cell]:
    """Random start cells where the task is not decided on arrival (1D: only the fridge)."""
    cells = [c for c in GRID5.cells if not target.ended(target.start(c))] or list(GRID5.cells)
    return lambda rng: rng.choice(cells)


def basic_tasks(rounds: int, seed: int) -> list[tuple[str, str, float, list[RoundResult]]]:
    h0 = hypotheses(basic_knowledge(GRID5.propositions))
    makers: dict[str, Callable[[int], Learner]] = {
        "ours (LING votes)": lambda s: Votes(env=GRID5, formulas=h0, seed=s),
        "TAMER": lambda s: Tamer(env=GRID5, landmarks=True, seed=s),
        "COACH": lambda s: Coach(env=GRID5, landmarks=True, alpha=0.2, seed=s),
    }
    rows = []
    for task, text in TASKS.items():
        target = solve(parse(text), GRID5)
        start_of = starts_for(target)
        for theta in (0.0, 0.327):
            for name, make in makers.items():
                rng = random.Random(seed)
                results = [
                    run_round(make(seed * 100 + i), target, theta, rng, start_of)
                    for i in range(rounds)
                ]
                rows.append((task, name, theta, results))
    return rows


@dataclass(frozen=True)
class MissionResult:
    similarity: float  # of the learned formulas to the mission (the least similar)
    ambiguity: float  # the learner's, about them, once the last round finished
    questions: int  # asked over the curriculum
    feedback: int  # signals given over the curriculum


def teach_mission(
    mission: str, seed: int, theta: float, ask: bool, answer_error: float
) -> MissionResult:
    """One simulated trainer teaches ``mission`` through its curriculum; ``ask``: whether the
    learner may ask questions (else today's rule: restarts only)."""
    formula, steps = MISSIONS[mission]
    options = {} if ask else {"max_questions": 0}
    curriculum = Curriculum(env=GRID5, kind="votes", seed=seed, options=options)
    rng = random.Random(seed)
    rounds = []
    for i, text in enumerate([*steps, formula]):
        target = solve(parse(text), GRID5)
        rounds.append(run_round(curriculum, target, theta, rng, starts_for(target), answer_error))
        if i < len(steps):
            curriculum.end_round()
    learned = curriculum.learned[-1]
    alike = min(similarity(solve(f, GRID5), target, runs=4, seed=seed) for f in learned)
    last = curriculum.current
    return MissionResult(
        alike,
        last.ambiguity([last.formulas.index(f) for f in learned]),
        sum(r.questions for r in rounds),
        sum(r.feedback for r in rounds),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10, help="rounds per task and algorithm")
    parser.add_argument("--trainers", type=int, default=50, help="simulated trainers per mission")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-basic", action="store_true")
    parser.add_argument("--skip-missions", action="store_true")
    parser.add_argument(
        "--answer-error",
        type=float,
        default=0.1,
        help="share of questions a simulated trainer answers wrong, in the third rule",
    )
    parser.add_argument("--missions", nargs="*", default=list(MISSIONS), help="which missions")
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    started = time.perf_counter()
    rows = [] if args.skip_basic else basic_tasks(args.rounds, args.seed)
    print(
        f"Basic tasks, {args.rounds} rounds each (medians; failed = no 3 perfect episodes in "
        f"{MAX_EPISODES})"
    )
    print(
        f"{'task':<5} {'learner':<18} {'theta':>5} {'episodes to perfect':>20} "
        f"{'feedback/episode':>17} {'feedback/round':>15} {'to learn':>9} {'failed':>7}"
    )
    for task, name, theta, results in rows:
        print(
            f"{task:<5} {name:<18} {theta:>5.3f} "
            f"{statistics.median(r.episodes_to_perfect for r in results):>20.1f} "
            f"{statistics.median(r.feedback / r.episodes for r in results):>17.1f} "
            f"{statistics.median(r.feedback for r in results):>15.1f} "
            f"{statistics.median(r.to_learn for r in results):>9.1f} "
            f"{sum(not r.finished for r in results):>7}"
        )
    if rows:
        plot_feedback(rows)
    print(f"({time.perf_counter() - started:.0f} s)")
    if args.skip_missions:
        return
    rules = {
        "restarts only (before)": (False, 0.0),
        "asks, right answers": (True, 0.0),
        f"asks, {args.answer_error:.0%} answered wrong": (True, args.answer_error),
    }
    print(
        f"\nMissions through curricula, theta = 0.327, {args.trainers} simulated trainers each, "
        "by how the round ends"
    )
    print(
        f"{'mission':<8} {'rule':<24} {'sim >= 0.9':>11} {'sim >= 0.7':>11} {'median':>7} "
        f"{'questions':>10} {'feedback':>9} {'ambiguity at the end, sim >= / < 0.9':>38}"
    )
    for mission in args.missions:
        formula = MISSIONS[mission][0]
        for rule, (ask, error) in rules.items():
            ends = [
                teach_mission(mission, args.seed * 1000 + i, 0.327, ask, error)
                for i in range(args.trainers)
            ]
            sims = [e.similarity for e in ends]
            right = [e.ambiguity for e in ends if e.similarity >= 0.9] or [math.nan]
            wrong = [e.ambiguity for e in ends if e.similarity < 0.9] or [math.nan]
            print(
                f"{mission:<8} {rule:<24} {sum(s >= 0.9 for s in sims) / len(sims):>11.0%} "
                f"{sum(s >= 0.7 for s in sims) / len(sims):>11.0%} "
                f"{statistics.median(sims):>7.2f} "
                f"{statistics.mean(e.questions for e in ends):>10.1f} "
                f"{statistics.mean(e.feedback for e in ends):>9.0f} "
                f"{statistics.mean(right):>30.2f} / {statistics.mean(wrong):.2f}"
            )
        print(f"  ({formula}; {time.perf_counter() - started:.0f} s)")


def plot_feedback(rows: list[tuple[str, str, float, list[RoundResult]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, theta in zip(axes, (0.0, 0.327), strict=True):
        names = list(dict.fromkeys(name for _, name, _, _ in rows))
        for k, name in enumerate(names):
            values = [
                statistics.median(r.feedback for r in results)
                for _, n, t, results in rows
                if n == name and t == theta
            ]
            tasks = [task for task, n, t, _ in rows if n == name and t == theta]
            ax.bar([i + 0.27 * (k - 1) for i in range(len(tasks))], values, width=0.27, label=name)
            ax.set_xticks(range(len(tasks)), tasks)
        ax.set_yscale("log")
        ax.set_title(f"feedback per round, theta = {theta}")
    axes[0].set_ylabel("median feedback signals (log)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(OUT / "ch4_feedback_per_round.png", dpi=120)


if __name__ == "__main__":
    main()
