"""Sec. 4.3.7's similarity examples on grid5 beside the seed's figures, and random pairs.

Prints both directions of each example (learned -> target), and the mean similarity of random
pairs of distinct first-round hypotheses H0; run with ``make bench``.
"""

from __future__ import annotations

import argparse
import random
import statistics

from ling.env import GRID5
from ling.gltl.formula import to_infix
from ling.gltl.parser import parse
from ling.gltl.solve import Solution, solve
from ling.gltl.templates import basic_knowledge, hypotheses
from ling_tools.similarity import similarity

EXAMPLES = [
    ("G fridge", "F charger", 0.0),
    ("F charger", "F fridge", 0.35),
    ("!table U charger", "F charger", 0.98),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=300, help="random pairs of H0 formulas")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"{'formula X':>18} {'formula Y':<10} {'seed':>5} {'sim(X->Y)':>10} {'sim(Y->X)':>10}")
    for x, y, seed_value in EXAMPLES:
        sx, sy = solve(parse(x), GRID5), solve(parse(y), GRID5)
        print(
            f"{x:>18} {y:<10} {seed_value:>5.2f} {similarity(sx, sy, seed=args.seed):>10.3f} "
            f"{similarity(sy, sx, seed=args.seed):>10.3f}"
        )
    h0 = [solve(f, GRID5) for f in hypotheses(basic_knowledge(GRID5.propositions))]
    rng = random.Random(args.seed)

    def pair(pool: list[Solution]) -> tuple[Solution, Solution]:
        a, b = rng.sample(pool, 2)
        return a, b

    values = [similarity(*pair(h0), seed=i) for i in range(args.pairs)]
    zero = sum(v < 0.05 for v in values) / len(values)
    print(
        f"\nrandom pairs of H0 (|H0| = {len(h0)}, {args.pairs} pairs): mean "
        f"{statistics.mean(values):.3f}, median {statistics.median(values):.3f}, "
        f"below 0.05: {zero:.0%} (seed: 0.16)"
    )
    # Many H0 formulas are decided on arrival almost everywhere (fridge U !chair holds at once
    # wherever the chair is not): keep those that still need acting from most cells.
    acting = [s for s in h0 if sum(not s.ended(s.start(c)) for c in GRID5.cells) > 12]
    values = [similarity(*pair(acting), seed=i) for i in range(args.pairs)]
    print(
        f"random pairs of the {len(acting)} H0 formulas undecided on arrival in most cells: "
        f"mean {statistics.mean(values):.3f}, median {statistics.median(values):.3f}"
    )
    print("such as:", ", ".join(to_infix(s.formula) for s in acting[::6]))


if __name__ == "__main__":
    main()
