"""The similarity score of sec. 4.3.7: how happy a trainer of one task is with another's policy.

similarity(learned, target) runs the learned formula's policy from every cell, ``runs`` times
each, and averages over these trajectories the fraction of steps an ideal trainer of the target
approves. Both follow their formula's nominal spec state; a trajectory ends when the learned task
is accepted or rejected, when its time runs out (with probability 1 - continuation after each
step, the geometric horizon of GLTL), or after ``max_steps``. Ties between optimal actions are
broken at random, and where the learned policy has no action that can still succeed it moves at
random. Trajectories whose learned task ended on arrival at the start cell have no feedback and
do not count.
"""

from __future__ import annotations

import random
from collections.abc import Iterable

from ling.env import ACTIONS, Cell
from ling.gltl.solve import Solution


def feedback_along(
    learned: Solution, target: Solution, start: Cell, rng: random.Random, max_steps: int
) -> tuple[int, int]:
    """(approved, total) feedback of an ideal target trainer on one learned trajectory."""
    env = learned.env
    cell, state, judged = start, learned.start(start), target.start(start)
    approved = total = 0
    while not learned.ended(state) and total < max_steps:
        action = rng.choice(sorted(learned.actions(cell, state)) or ACTIONS)
        approved += action in target.actions(cell, judged)
        total += 1
        if rng.random() >= env.continuation:
            break
        cell = env.move(cell, action)
        state, judged = learned.progress(state, cell), target.progress(judged, cell)
    return approved, total


def similarity(
    learned: Solution,
    target: Solution,
    runs: int = 20,
    seed: int = 0,
    max_steps: int = 100,
    starts: Iterable[Cell] | None = None,
) -> float:
    """Mean fraction of approved steps over ``runs`` trajectories from each start cell."""
    if learned.env != target.env:
        raise ValueError("similarity compares two formulas solved in the same environment")
    rng = random.Random(seed)
    fractions = []
    for start in starts if starts is not None else learned.env.cells:
        for _ in range(runs):
            approved, total = feedback_along(learned, target, start, rng, max_steps)
            if total:
                fractions.append(approved / total)
    return sum(fractions) / len(fractions) if fractions else 1.0
