"""Chapter 3 on cliff: Q-learning, TAMER and COACH under task, action and improvement feedback.

Sec. 3.4: the robot starts at (0, 0) and must reach (7, 0) (+5); (1..6, 0) cost -1 and do not
end the episode. Feedback strategies (sec. 3.4.1), given on every step:
* task: +5 on reaching the goal, -1 on entering a cliff cell, 0 otherwise;
* action: +5 on reaching the goal, +1 for an action of an optimal policy, -1 on entering a cliff
  cell, 0 otherwise;
* improvement: the advantage A^pi(s, a) = Q^pi(s, a) - V^pi(s) of the learner's *current*
  policy under the task rewards (gamma 0.99), given with probability rho = 0.5 (else silence).
Learners as in sec. 3.4.1: Q-learning (alpha 0.2, gamma 0.99), TAMER (alpha 0.2, epsilon 0.2),
COACH (softmax, beta 1, alpha 0.05) with lambda 0 and 0.9. ``runs`` runs of 100 episodes, an
episode capped at 1,000 steps; the figure is the median number of steps to the goal per episode.
Also: the share of runs whose last episode still timed out (the seed: TAMER 29%, Q 14% with
improvement feedback), and the feedback-density sweep of sec. 3.4.2.
Prints tables, saves ``bench/out/ch3_*.png``.
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from learner.algorithms.coach import Coach
from learner.algorithms.qlearning import QLearning
from learner.algorithms.tabular import TabularLearner
from learner.algorithms.tamer import Tamer
from ling.env import ACTIONS, CLIFF, Action, Cell

OUT = Path(__file__).parent / "out"
EPISODES = 100
CAP = 1_000
GAMMA = 0.99
CELLS = CLIFF.cells
INDEX = {c: i for i, c in enumerate(CELLS)}
GOAL = INDEX[(7, 0)]
# Task reward on entering each cell, and the successor of every (action, cell).
REWARD = np.array([CLIFF.rewards.get(c, 0.0) for c in CELLS])
NEXT = np.array([[INDEX[CLIFF.move(c, a)] for c in CELLS] for a in ACTIONS])

LEARNERS: dict[str, Callable[[int], TabularLearner]] = {
    "Q-learning": lambda s: QLearning(env=CLIFF, alpha=0.2, gamma=GAMMA, epsilon=0.1, seed=s),
    "TAMER": lambda s: Tamer(env=CLIFF, alpha=0.2, epsilon=0.2, seed=s),
    "COACH l=0": lambda s: Coach(env=CLIFF, alpha=0.05, beta=1.0, traces=(0.0,), seed=s),
    "COACH l=0.9": lambda s: Coach(env=CLIFF, alpha=0.05, beta=1.0, traces=(0.9,), seed=s),
}


def q_values(policy: np.ndarray | None) -> np.ndarray:
    """Q of a policy (cells, actions), or Q* when ``policy`` is None; the goal is terminal."""
    q = np.zeros((len(CELLS), len(ACTIONS)))
    if policy is None:
        for _ in range(2_000):
            v = q.max(axis=1)
            v[GOAL] = 0.0
            new = (REWARD[NEXT] + GAMMA * v[NEXT]).T
            if np.abs(new - q).max() < 1e-10:
                break
            q = new
        return q
    # V = r_pi + gamma P_pi V, solved exactly; the goal's value is 0.
    n = len(CELLS)
    P = np.zeros((n, n))
    r = np.zeros(n)
    for a in range(len(ACTIONS)):
        P[np.arange(n), NEXT[a]] += policy[:, a]
        r += policy[:, a] * REWARD[NEXT[a]]
    P[GOAL] = 0.0
    r[GOAL] = 0.0
    v = np.linalg.solve(np.eye(n) - GAMMA * P, r)
    result: np.ndarray = (REWARD[NEXT] + GAMMA * v[NEXT]).T
    return result


OPTIMAL = (lambda q: q >= q.max(axis=1, keepdims=True) - 1e-9)(q_values(None))


def feedback_for(
    strategy: str,
    learner: TabularLearner,
    cell: Cell,
    action: Action,
    nxt: Cell,
    rng: random.Random,
    rho: float,
) -> float | None:
    entered = INDEX[nxt]
    if strategy == "task":
        return float(REWARD[entered])
    if strategy == "action":
        if entered == GOAL:
            return 5.0
        if REWARD[entered] < 0:
            return -1.0
        return 1.0 if OPTIMAL[INDEX[cell], action] else 0.0
    if rng.random() >= rho:
        return None  # silence
    policy = learner.policy_matrix([(c, ()) for c in CELLS])
    q = q_values(policy)
    s = INDEX[cell]
    return float(q[s, action] - policy[s] @ q[s])


def run(name: str, strategy: str, seed: int, rho: float = 0.5) -> list[int]:
    """Steps to the goal in each of the episodes of one run."""
    learner = LEARNERS[name](seed)
    rng = random.Random(seed + 7)
    steps_per_episode = []
    for _ in range(EPISODES):
        learner.begin_episode((0, 0))
        steps = 0
        while steps < CAP:
            cell = learner.cell
            action = learner.choose()
            nxt = CLIFF.move(cell, action)
            said = feedback_for(strategy, learner, cell, action, nxt, rng, rho)
            learner.observe(action, nxt)
            if said is not None:
                learner.feedback(said)
            steps += 1
            if nxt == (7, 0):
                break
        learner.end_episode()
        steps_per_episode.append(steps)
    return steps_per_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=99)
    parser.add_argument("--sweep-runs", type=int, default=21, help="runs per density")
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    started = time.perf_counter()
    curves: dict[tuple[str, str], list[float]] = {}
    print(f"cliff, {args.runs} runs x {EPISODES} episodes, cap {CAP} steps")
    print(
        f"{'strategy':<12} {'learner':<12} {'median ep 1':>11} {'ep 10':>6} {'ep 50':>6} "
        f"{'ep 100':>7} {'last ep timed out':>18} {'seconds':>8}"
    )
    for strategy in ("task", "action", "improvement"):
        for name in LEARNERS:
            t = time.perf_counter()
            runs = [run(name, strategy, seed) for seed in range(args.runs)]
            median = [statistics.median(r[e] for r in runs) for e in range(EPISODES)]
            curves[(strategy, name)] = median
            failed = sum(r[-1] >= CAP for r in runs) / len(runs)
            print(
                f"{strategy:<12} {name:<12} {median[0]:>11.0f} {median[9]:>6.0f} "
                f"{median[49]:>6.0f} {median[99]:>7.0f} {failed:>18.0%} "
                f"{time.perf_counter() - t:>8.1f}",
                flush=True,
            )
    plot(curves)
    print("\nfeedback density sweep, improvement feedback: median steps over episodes 91-100")
    densities = (0.1, 0.3, 0.5, 0.6, 0.8, 1.0)
    print(f"{'learner':<12} " + " ".join(f"{f'rho={d}':>8}" for d in densities))
    for name in LEARNERS:
        cells = []
        for rho in densities:
            runs = [run(name, "improvement", seed, rho) for seed in range(args.sweep_runs)]
            cells.append(statistics.median(s for r in runs for s in r[-10:]))
        print(f"{name:<12} " + " ".join(f"{c:>8.0f}" for c in cells), flush=True)
    print(f"({time.perf_counter() - started:.0f} s)")


def plot(curves: dict[tuple[str, str], list[float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for strategy in ("task", "action", "improvement"):
        fig, ax = plt.subplots(figsize=(6, 4))
        for (s, name), median in curves.items():
            if s == strategy:
                ax.plot(range(1, EPISODES + 1), median, label=name)
        ax.set_yscale("log")
        ax.set_xlabel("episode")
        ax.set_ylabel("median steps to goal (log)")
        ax.set_title(f"cliff, {strategy} feedback")
        ax.legend()
        fig.tight_layout()
        fig.savefig(OUT / f"ch3_{strategy}.png", dpi=120)
        plt.close(fig)


if __name__ == "__main__":
    main()
