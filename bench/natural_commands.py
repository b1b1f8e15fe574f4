"""The translator on commands as people say them (issue 20): the natural set, by kind, over seeds.

``bench/data/natural_commands.jsonl`` was written apart from the corpus and its generator, by a
writer who saw only the environments' places and what each formula means
(``bench/data/README.md``); nothing trains or tunes on it. Each model (``--seeds`` bootstrap
models, trained on the whole corpus as ``make model`` trains one, a seed each; or the
``--checkpoint`` files) answers every command as the service does (``servicer.translate``: a
TranslateRequest with the environment's propositions, five candidates). A command is right at
top-1 / top-5 when its formula's normal form is the first / among the first five; one the
translator refused as naming an unknown place is wrong, and counted. The top-1's confidence
(fitted on the development set, never this one) is compared with how often it is right: the
expected calibration error of each model and the reliability table.

A command that names a place its environment lacks (kind ``unknown_place``) is right when the
answer says so (TRANSLATION_STATUS_UNKNOWN_PLACE) with each of its unknown places; otherwise
what it said instead is counted: every candidate over true/false only (nothing placed), or a
top-1 naming known places only (the unknown part silently dropped). Reported per kind: the mean
over the models, and the lowest and highest of them.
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
from ling.translator.v1 import translator_pb2
from translator.bootstrap import bootstrap
from translator.calibration import BINS, expected_calibration_error, reliability
from translator.engine import Translator
from translator.served import ServedModel
from translator.servicer import translate

DATA = Path(__file__).parent / "data" / "natural_commands.jsonl"
UNKNOWN = "unknown_place"


@dataclass(frozen=True)
class Item:
    env: str
    command: str
    kind: str
    formula: str  # the expected formula's canonical printing; "" for an unknown place
    unknown: tuple[str, ...]  # the places it names that the environment lacks

    @classmethod
    def of(cls, line: dict[str, Any]) -> Item:
        formula = line.get("formula", "")
        canonical = to_infix(normal_form(parse(formula))) if formula else ""
        return cls(
            line["env"], line["command"], line["kind"], canonical, tuple(line.get("unknown", ()))
        )


def items(path: Path) -> list[Item]:
    return [Item.of(json.loads(line)) for line in path.read_text().splitlines() if line.strip()]


@dataclass
class Tally:
    """One model's outcomes for one kind."""

    n: int = 0
    top1: int = 0
    top5: int = 0
    refused: int = 0  # known places only, answered as naming an unknown place
    said: int = 0  # unknown place: answered so, with every unknown place
    unplaced: int = 0  # unknown place: every candidate over true/false only
    dropped: int = 0  # unknown place: a top-1 over known places only (a guess)


@dataclass
class Run:
    """One model's tallies by kind (and by environment as ``env:<name>``, known places only),
    and its (confidence, right) of each top-1 over known places."""

    tallies: dict[str, Tally]
    answers: list[tuple[float, bool]]


def evaluate(served: ServedModel, data: Sequence[Item]) -> Run:
    run = Run(defaultdict(Tally), [])
    for item in data:
        places = sorted(environment(item.env).propositions)
        request = translator_pb2.TranslateRequest(text=item.command, propositions=places, top_k=5)
        answer = translate(served, request, 5)
        count(run.tallies[item.kind], item, answer)
        if item.kind != UNKNOWN:
            count(run.tallies[f"env:{item.env}"], item, answer)
            if answer.candidates:
                top = answer.candidates[0]
                run.answers.append((top.confidence, top.formula == item.formula))
    return run


def count(tally: Tally, item: Item, answer: translator_pb2.TranslateResponse) -> None:
    tally.n += 1
    got = [c.formula for c in answer.candidates]
    said = answer.status == translator_pb2.TRANSLATION_STATUS_UNKNOWN_PLACE
    if item.kind == UNKNOWN:
        named = [propositions(parse(text)) for text in got]
        named_unknown = {word for found in answer.unknown_places for word in found.split()}
        tally.said += said and all(
            set(place.lower().split()) & named_unknown for place in item.unknown
        )
        tally.unplaced += not said and not any(named)
        tally.dropped += bool(named and named[0])
    else:
        tally.refused += said
        tally.top1 += got[:1] == [item.formula]
        tally.top5 += item.formula in got[:5]


def spread(values: Sequence[float]) -> str:
    return f"{statistics.mean(values):.1%} ({min(values):.0%}-{max(values):.0%})"


def table(done: Sequence[Run], data: Sequence[Item]) -> None:
    runs = [run.tallies for run in done]
    kinds = sorted({item.kind for item in data} - {UNKNOWN})
    print(f"{len(data)} commands, {len(runs)} model(s); mean over the models (lowest-highest)\n")
    print("| kind | commands | top-1 | top-5 | refused as an unknown place |")
    print("|---|---|---|---|---|")
    envs = sorted({f"env:{item.env}" for item in data if item.kind != UNKNOWN})
    for kind in [*kinds, *envs]:
        n = runs[0][kind].n
        one = [run[kind].top1 / n for run in runs]
        five = [run[kind].top5 / n for run in runs]
        refused = [run[kind].refused / n for run in runs]
        print(f"| {kind} | {n} | {spread(one)} | {spread(five)} | {spread(refused)} |")
    total = sum(runs[0][kind].n for kind in kinds)
    one = [sum(run[k].top1 for k in kinds) / total for run in runs]
    five = [sum(run[k].top5 for k in kinds) / total for run in runs]
    refused = [sum(run[k].refused for k in kinds) / total for run in runs]
    print(f"| **every kind** | {total} | {spread(one)} | {spread(five)} | {spread(refused)} |")
    if UNKNOWN in runs[0]:
        n = runs[0][UNKNOWN].n
        print("\n| unknown place | commands | said so | nothing placed | unknown part dropped |")
        print("|---|---|---|---|---|")
        said, unplaced, dropped = (
            [getattr(run[UNKNOWN], name) / n for run in runs]
            for name in ("said", "unplaced", "dropped")
        )
        print(f"| {UNKNOWN} | {n} | {spread(said)} | {spread(unplaced)} | {spread(dropped)} |")


def calibration(runs: Sequence[Run]) -> None:
    """Expected calibration error per model, and the reliability table of them all."""
    errors = [expected_calibration_error(run.answers) for run in runs]
    print(
        f"\nTop-1 confidence: expected calibration error {statistics.mean(errors):.3f} "
        f"({min(errors):.3f}-{max(errors):.3f}) over {BINS} bins, mean over the models; "
        "every model's answers:\n"
    )
    print("| confidence | answers | mean confidence | right |")
    print("|---|---|---|---|")
    for b in reliability([a for run in runs for a in run.answers]):
        print(f"| {b.low:.1f}-{b.high:.1f} | {b.n} | {b.confidence:.1%} | {b.accuracy:.1%} |")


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
    runs = []
    for path in models(args):
        served = ServedModel(Translator.load(path))
        runs.append(evaluate(served, data))
        served.stop()
    table(runs, data)
    calibration(runs)


if __name__ == "__main__":
    main()
