"""The translator on commands as people say them (issue 20): the natural set, by kind, over seeds.

``bench/data/natural_commands.jsonl`` was written apart from the corpus and its generator, by a
writer who saw only the environments' places and what each formula means
(``bench/data/README.md``); nothing trains or tunes on it. Each model (``--seeds`` bootstrap
models, trained on the whole corpus as ``make model`` trains one, a seed each; or the
``--checkpoint`` files) translates every command as the service does (``Translator.translate``
with the environment's propositions, the shipped synonyms, five candidates). A command is right
at top-1 / top-5 when its formula's normal form is the first / among the first five.

A command that names a place its environment lacks (kind ``unknown_place``) is right only when
the answer says so. Today's translator has no such answer, so what it says instead is counted:
every candidate over true/false only (nothing placed), or a top-1 naming known places only (the
unknown part silently dropped). Reported per kind: the mean over the models, and the lowest and
highest of them.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ling.env import environment
from ling.gltl.formula import normal_form, propositions, to_infix
from ling.gltl.parser import parse
from translator.bootstrap import bootstrap
from translator.engine import Translator

DATA = Path(__file__).parent / "data" / "natural_commands.jsonl"
UNKNOWN = "unknown_place"


@dataclass(frozen=True)
class Item:
    env: str
    command: str
    kind: str
    formula: str  # the expected formula's canonical printing; "" for an unknown place

    @classmethod
    def of(cls, line: dict[str, Any]) -> Item:
        formula = line.get("formula", "")
        canonical = to_infix(normal_form(parse(formula))) if formula else ""
        return cls(line["env"], line["command"], line["kind"], canonical)


def items(path: Path) -> list[Item]:
    return [Item.of(json.loads(line)) for line in path.read_text().splitlines() if line.strip()]


@dataclass
class Tally:
    """One model's outcomes for one kind."""

    n: int = 0
    top1: int = 0
    top5: int = 0
    unplaced: int = 0  # unknown place: every candidate over true/false only
    dropped: int = 0  # unknown place: a top-1 over known places only (a guess)


def evaluate(translator: Translator, data: Sequence[Item]) -> dict[str, Tally]:
    """Tallies by kind, and by environment as ``env:<name>`` (known places only)."""
    tallies: dict[str, Tally] = defaultdict(Tally)
    for item in data:
        places = sorted(environment(item.env).propositions)
        got = [c.text for c in translator.translate(item.command, places, k=5)]
        count(tallies[item.kind], item, got)
        if item.kind != UNKNOWN:
            count(tallies[f"env:{item.env}"], item, got)
    return tallies


def count(tally: Tally, item: Item, got: list[str]) -> None:
    tally.n += 1
    if item.kind == UNKNOWN:
        named = [propositions(parse(text)) for text in got]
        tally.unplaced += not any(named)
        tally.dropped += bool(named and named[0])
    else:
        tally.top1 += got[:1] == [item.formula]
        tally.top5 += item.formula in got[:5]


def spread(values: Sequence[float]) -> str:
    return f"{statistics.mean(values):.1%} ({min(values):.0%}-{max(values):.0%})"


def table(runs: Sequence[dict[str, Tally]], data: Sequence[Item]) -> None:
    kinds = sorted({item.kind for item in data} - {UNKNOWN})
    print(f"{len(data)} commands, {len(runs)} model(s); mean over the models (lowest-highest)\n")
    print("| kind | commands | top-1 | top-5 |")
    print("|---|---|---|---|")
    envs = sorted({f"env:{item.env}" for item in data if item.kind != UNKNOWN})
    for kind in [*kinds, *envs]:
        n = runs[0][kind].n
        one = [run[kind].top1 / n for run in runs]
        five = [run[kind].top5 / n for run in runs]
        print(f"| {kind} | {n} | {spread(one)} | {spread(five)} |")
    total = sum(runs[0][kind].n for kind in kinds)
    one = [sum(run[k].top1 for k in kinds) / total for run in runs]
    five = [sum(run[k].top5 for k in kinds) / total for run in runs]
    print(f"| **every kind** | {total} | {spread(one)} | {spread(five)} |")
    if UNKNOWN in runs[0]:
        n = runs[0][UNKNOWN].n
        print("\n| unknown place | commands | said so | nothing placed | unknown part dropped |")
        print("|---|---|---|---|---|")
        unplaced = [run[UNKNOWN].unplaced / n for run in runs]
        dropped = [run[UNKNOWN].dropped / n for run in runs]
        print(f"| {UNKNOWN} | {n} | 0% (no such answer) | {spread(unplaced)} | {spread(dropped)} |")


def models(args: argparse.Namespace) -> list[Path]:
    if args.checkpoint:
        return list(args.checkpoint)
    paths = []
    for seed in range(args.seeds):
        path = args.var / f"seed-{seed}.pt"
        print(f"training the bootstrap model, seed {seed}", file=sys.stderr, flush=True)
        paths.append(bootstrap(path, seed=seed, progress=None))
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument(
        "--seeds", type=int, default=3, help="bootstrap models trained, a seed each"
    )
    parser.add_argument(
        "--checkpoint", type=Path, action="append", help="evaluate this model instead (repeatable)"
    )
    parser.add_argument("--var", type=Path, default=Path("var/bench-natural"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = items(args.data)
    runs = [evaluate(Translator.load(path), data) for path in models(args)]
    table(runs, data)


if __name__ == "__main__":
    main()
