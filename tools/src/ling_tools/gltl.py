"""``ling gltl``: the GLTL core alone: solve a formula, list hypotheses, the foundation demo.

ling gltl solve living_room "F (window & F fridge)" --start 3,0
ling gltl hypotheses grid5
ling gltl demo
"""

from __future__ import annotations

import argparse
import sys

from ling.env import GRID5, Cell, Environment, EnvironmentSpecError, environment
from ling.gltl.formula import FormulaError, to_infix
from ling.gltl.parser import parse
from ling.gltl.solve import Solution, solve
from ling.gltl.templates import basic_knowledge, hypotheses
from ling_tools.similarity import similarity

ARROWS = {"UP": "^", "RIGHT": ">", "DOWN": "v", "LEFT": "<", "STAY": "o"}


def policy_grid(solution: Solution, state_of: dict[Cell, int]) -> str:
    """One row of text per grid row, top first: the optimal actions of each cell."""
    env = solution.env
    rows = []
    for y in reversed(range(env.height)):
        cells = []
        for x in range(env.width):
            state = state_of[(x, y)]
            if solution.ended(state):
                text = "acc" if state == solution.automaton.accept else "rej"
            else:
                acts = sorted(solution.actions((x, y), state))
                text = "".join(ARROWS[a.name] for a in acts) or "-"
            cells.append(f"{text:>5}")
        rows.append(" ".join(cells))
    return "\n".join(rows)


def show(formula_text: str, env: Environment, start: Cell | None) -> None:
    solution = solve(parse(formula_text, env.propositions), env)
    automaton = solution.automaton
    print(
        f"{to_infix(solution.formula)} in {env.name}: {automaton.n_states} spec states, "
        f"solved in {solution.iterations} sweeps"
    )
    for q in range(automaton.n_states):
        print(f"  state {q}: {automaton.describe(q)}")
    print("optimal actions on arriving at each cell ('-': none can succeed):")
    print(policy_grid(solution, {c: solution.start(c) for c in env.cells}))
    if start is not None:
        walk(solution, start)


def walk(solution: Solution, start: Cell, limit: int = 30) -> None:
    """Follow one optimal policy from ``start``, showing the spec state at each step."""
    cell, state = start, solution.start(start)
    print(f"from {start}: P(accept) = {solution.start_value(start):.4f}")
    for _ in range(limit):
        print(f"  at {cell}: {solution.automaton.describe(state)}")
        if solution.ended(state):
            return
        actions = sorted(solution.actions(cell, state))
        if not actions:
            print("  no action can still satisfy the task")
            return
        cell = solution.env.move(cell, actions[0])
        print(f"    {actions[0].name}")
        state = solution.progress(state, cell)


def demo() -> None:
    print("== Sec. 2.5: the 1 x 3 grid, F (a & F b), from the centre ==")
    line = Environment(
        name="line",
        width=3,
        height=1,
        propositions={"a": frozenset({(0, 0)}), "b": frozenset({(2, 0)})},
    )
    walk(solve(parse("F (a & F b)"), line), (1, 0))
    print("\n== Sec. 5.5: the living-room missions ==")
    living_room = environment("living_room")
    for text in (
        "F (window & F fridge)",
        "!oven U window",
        "G F (window & F fridge)",
        "!window U oven",
    ):
        print()
        show(text, living_room, None)
    print("\n== Sec. 4.3.7: similarity examples on grid5 (learned -> target) ==")
    pairs = [
        ("F charger", "G fridge"),
        ("F charger", "F fridge"),
        ("!table U charger", "F charger"),
    ]
    for learned, target in pairs:
        value = similarity(solve(parse(learned), GRID5), solve(parse(target), GRID5))
        print(f"  {learned:>18} -> {target:<10} {value:.2f}")
    h0 = hypotheses(basic_knowledge(GRID5.propositions))
    print(
        f"\nH0 = tau(K0) on grid5 has {len(h0)} hypotheses, e.g. "
        + ", ".join(map(to_infix, h0[::12]))
    )


DESCRIPTION = "solve GLTL task formulas on grid environments (seed ch. 2 and 4)"


def add_commands(parser: argparse.ArgumentParser) -> None:
    """``solve``, ``hypotheses`` and ``demo`` under ``parser`` (``ling gltl``)."""
    parser.epilog = "Environments: living_room, grid5, cliff, or a JSON file (see docs/gltl.md)."
    sub = parser.add_subparsers(dest="gltl_command", required=True, metavar="COMMAND")
    p_solve = sub.add_parser("solve", help="show a formula's spec states and optimal actions")
    p_solve.add_argument("environment", help="environment name or JSON file")
    p_solve.add_argument("formula", help='infix formula, e.g. "F (window & F fridge)"')
    p_solve.add_argument("--start", help="x,y: also follow the policy from this cell")
    p_hyp = sub.add_parser("hypotheses", help="list H0 = tau(K0), the first-round hypotheses")
    p_hyp.add_argument("environment", help="environment name or JSON file")
    sub.add_parser("demo", help="the 1x3 example, the living-room missions, similarity examples")


def run(args: argparse.Namespace) -> int:
    try:
        if args.gltl_command == "solve":
            start = tuple(int(v) for v in args.start.split(",")) if args.start else None
            show(args.formula, environment(args.environment), start)  # type: ignore[arg-type]
        elif args.gltl_command == "hypotheses":
            for h in hypotheses(basic_knowledge(environment(args.environment).propositions)):
                print(to_infix(h))
        else:
            demo()
    except (FormulaError, EnvironmentSpecError, ValueError) as exc:
        print(f"ling gltl: {exc}", file=sys.stderr)
        return 2
    return 0
