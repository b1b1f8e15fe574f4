"""The translator on held-out data, its speed, and learning one taught pair (issue 4).

Three splits of the deduplicated lifted corpus, a model (an ensemble, as the service's) trained
for each: by sentence (10% of pairs), by formula (10% of the distinct formulas, all their
sentences), by pattern type (whole Lang2LTL pattern types). Exact match of the canonical
printing of the normal form (& and | operands in one order: the corpus writes "visit a and b"
both ways), top-1 and top-5; malformed candidates over the whole evaluation; then one taught
pair: seconds until it is top-1, and by-sentence top-1 before and after. Translate latency and
the service's memory: ``bench/translator_service.py``. Training progress goes to stderr.
"""

from __future__ import annotations

import argparse
import functools
import random
import sys
import time

import torch

from ling.gltl.formula import Formula, normal_form, to_infix
from ling.gltl.parser import parse, parse_prefix
from translator.bootstrap import EPOCHS
from translator.corpus import Pair, corpus
from translator.decode import Grammar, beam_search
from translator.engine import Translator, beam_width, learn
from translator.ensemble import Ensemble
from translator.model import Seq2Seq, Vocabulary
from translator.training import MEMBERS, source_ids, train_ensemble

HELD_OUT_PATTERNS = ("sequenced_visit", "global_avoidance", "future_avoidance")
SPLITS = ("by sentence", "by formula", "by pattern type")


def splits(pairs: list[Pair], seed: int) -> dict[str, tuple[list[Pair], list[Pair]]]:
    rng = random.Random(seed)
    shuffled = pairs[:]
    rng.shuffle(shuffled)
    cut = len(shuffled) // 10
    formulas = sorted({p.target for p in pairs})
    rng.shuffle(formulas)
    held = set(formulas[: len(formulas) // 10])
    unseen = {p.target for p in pairs if p.pattern in HELD_OUT_PATTERNS}
    return {
        "by sentence": (shuffled[cut:], shuffled[:cut]),
        "by formula": (
            [p for p in pairs if p.target not in held],
            [p for p in pairs if p.target in held],
        ),
        # generated phrasings of a held-out pattern's formulas are held out too
        "by pattern type": (
            [p for p in pairs if p.pattern not in HELD_OUT_PATTERNS and p.target not in unseen],
            [p for p in pairs if p.pattern in HELD_OUT_PATTERNS],
        ),
    }


def evaluate(
    models: list[Seq2Seq], source: Vocabulary, target: Vocabulary, test: list[Pair]
) -> dict[str, float]:
    """Exact match of the normal form's canonical printing; candidates as the service ranks
    them (a beam of ``beam_width(5)``, unique after normal form, the first five)."""
    grammar, ensemble = Grammar(target), Ensemble(models)
    top1 = top5 = malformed = total = 0
    for pair in test:
        atoms = {t for t in pair.source if t[:1] == "p" and t[1:].isdigit()} | {"true", "false"}
        ids = source_ids(source, pair.source)
        hyps = beam_search(ensemble, ids, target, grammar, atoms, width=beam_width(5))
        want = normal_form(parse_prefix(" ".join(pair.target)))
        got: list[Formula] = []
        for hyp in hyps:
            total += 1
            try:
                formula = normal_form(parse_prefix(" ".join(hyp.tokens)))
            except ValueError:
                malformed += 1
                continue
            if formula not in got:
                got.append(formula)
        top1 += got[:1] == [want]
        top5 += want in got[:5]
    n = len(test)
    return {"top1": top1 / n, "top5": top5 / n, "malformed": malformed, "candidates": total, "n": n}


def report(split: str, line: str) -> None:
    print(f"  {split}: {line}", file=sys.stderr, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=EPOCHS)  # as the bootstrap model
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--members", type=int, default=MEMBERS, help="models per ensemble")
    parser.add_argument(
        "--split",
        choices=SPLITS,
        action="append",
        help="evaluate only this split (repeatable); the taught pair needs by sentence",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    pairs = corpus()
    print(f"{len(pairs)} deduplicated lifted pairs, {len({p.target for p in pairs})} formulas")
    print(f"{'split':<16} {'test':>5} {'top-1':>6} {'top-5':>6} {'malformed':>10} {'train s':>8}")
    trained = {}
    for name, (train_pairs, test) in splits(pairs, args.seed).items():
        if args.split and name not in args.split:
            continue
        started = time.perf_counter()
        members, source, target = train_ensemble(
            train_pairs,
            args.members,
            epochs=args.epochs,
            seed=args.seed,
            progress=functools.partial(report, name),
        )
        seconds = time.perf_counter() - started
        m = evaluate(members, source, target, test)
        trained[name] = (members, source, target, test, train_pairs, m["top1"])
        print(
            f"{name:<16} {m['n']:>5} {m['top1']:>6.1%} {m['top5']:>6.1%} "
            f"{m['malformed']:>5}/{m['candidates']:<4} {seconds:>8.0f}",
            flush=True,
        )
    if "by sentence" not in trained:
        return
    members, source, target, test, train_pairs, before = trained["by sentence"]
    translator = Translator(members, source, target, {"version": 1})
    taught = (
        "circle the kitchen island twice and then rest by the charger",
        parse("F (table & F (table & F G charger))"),
        ["table", "charger"],
    )
    started = time.perf_counter()
    updated = learn(translator, [taught], train_pairs, seed=args.seed)
    seconds = time.perf_counter() - started
    first = updated.translate(taught[0], taught[2], k=1)[0].text
    reached = first == to_infix(normal_form(taught[1]))
    after = evaluate(updated.models, source, target, test)["top1"]
    print(
        f"one taught pair: top-1 {'reached' if reached else 'NOT reached'} "
        f"after {seconds:.1f} s; by-sentence top-1 {before:.1%} before, {after:.1%} after"
    )


if __name__ == "__main__":
    main()
