"""The training corpus: Lang2LTL's commands converted to our syntax and lifted, plus phrasings.

The Lang2LTL data ships inside this package (``translator/data/lang2ltl``: MIT licence,
``LICENSE.txt`` and ``NOTICE.md`` beside the files). It holds commands over placeholder
propositions (``a b c d h``) and over coloured rooms; both become lifted pairs (utterance
tokens, prefix formula over p0..p4). Generated augmentation adds phrasings of the basic tasks
of the seed (sec. 4.3.5, 5.5) over every order of placeholders. Nothing is downloaded.
"""

from __future__ import annotations

import csv
import itertools
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ling.gltl.formula import Formula, Prop, map_children, normal_form, prefix_tokens
from ling.gltl.parser import from_lang2ltl, parse
from translator.lifting import PLACEHOLDERS, lift
from translator.phrasings import composed

_SYMBOLS = ("a", "b", "c", "d", "h")
_ROOMS = ("blue_room", "green_room", "red_room", "yellow_room")


@dataclass(frozen=True)
class Pair:
    source: tuple[str, ...]  # lifted utterance tokens
    target: tuple[str, ...]  # prefix tokens over placeholders
    pattern: str  # the Lang2LTL pattern type, "cleanup", or "generated:<task>"


def data_dir() -> Path:
    """The Lang2LTL files shipped with the package (a folder on disk: wheels install unzipped)."""
    return Path(str(resources.files("translator") / "data" / "lang2ltl"))


def rename(formula: Formula, names: dict[str, str]) -> Formula:
    """The formula with propositions renamed (unmapped ones kept)."""
    if isinstance(formula, Prop):
        return Prop(names.get(formula.name, formula.name))
    return map_children(formula, lambda operand: rename(operand, names))


def lifted_pair(
    utterance: str,
    formula: Formula,
    propositions: Iterable[str],
    pattern: str,
    synonyms: dict[str, tuple[str, ...]] | None = None,
    plurals: bool = False,
) -> Pair | None:
    """Lift an utterance and the formula alike; None when a proposition is never mentioned.

    The target is in normal form (``&`` and ``|`` operands in one order), as the translator
    writes its candidates. The corpus lifts exact names only (its placeholder "a" must not
    catch "as"); taught commands lift as requests do, with plurals and synonyms.
    """
    lifted = lift(utterance, propositions, synonyms=synonyms or {}, plurals=plurals)
    names = {p: ph for ph, p in lifted.placeholders.items()}
    renamed = normal_form(rename(formula, names))
    tokens = prefix_tokens(renamed)
    if any(t.islower() and t not in PLACEHOLDERS and t not in ("true", "false") for t in tokens):
        return None
    return Pair(lifted.tokens, tuple(tokens), pattern)


def lang2ltl_pairs(folder: Path | None = None) -> list[Pair]:
    folder = folder or data_dir()
    pairs = []
    with (folder / "symbolic_batch12_noperm.csv").open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            pair = lifted_pair(
                row["utterance"], from_lang2ltl(row["ltl_formula"]), _SYMBOLS, row["pattern_type"]
            )
            if pair is not None:
                pairs.append(pair)
    with (folder / "cleanup_corlw.csv").open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            pair = lifted_pair(
                row["Language Command"],
                from_lang2ltl(row["LTL Formula"]),
                _ROOMS,
                "cleanup",
                {r: (r.split("_")[0],) for r in _ROOMS},
            )
            if pair is not None:
                pairs.append(pair)
    return pairs


# Phrasings of the seed's basic tasks; {0} and {1} are placeholders.
_PHRASINGS: dict[str, tuple[str, ...]] = {
    "F {0}": (
        "go to the {0}",
        "go to {0}",
        "reach the {0}",
        "find the {0}",
        "visit the {0}",
        "head to the {0}",
        "get to the {0}",
        "move to the {0}",
        "walk to the {0}",
        "go back to the {0}",
        "come to the {0}",
        "go directly to the {0}",
    ),
    "G {0}": (
        "stay at the {0}",
        "stay at the {0} and do not move",
        "remain at the {0}",
        "start at the {0} and stay there",
        "keep staying at the {0}",
    ),
    "G !{0}": (
        "never go to the {0}",
        "avoid the {0}",
        "do not touch the {0}",
        "stay away from the {0}",
        "move all around but do not bump into the {0}",
        "never touch the {0}",
        "keep away from the {0}",
    ),
    "!{0} U {1}": (
        "go to the {1} without touching the {0}",
        "do not touch the {0} on your way to the {1}",
        "never touch the {0} until you arrive at the {1}",
        "go to the {1} but avoid the {0}",
        "reach the {1} without going through the {0}",
        "avoid the {0} until you reach the {1}",
    ),
    "F ({0} & F {1})": (
        "go to the {0} then go to the {1}",
        "go to the {0} and then the {1}",
        "go to the {0} then the {1}",
        "visit the {0} and then the {1}",
        "first go to the {0} then go to the {1}",
        "go to the {1} after the {0}",
    ),
    "G F ({0} & F {1})": (
        "go between the {0} and the {1}",
        "go back and forth between the {0} and the {1}",
        "patrol between the {0} and the {1}",
        "keep going between the {0} and the {1}",
    ),
    "F ({0} & F G {1})": (
        "go to the {0} and then go to the {1} and stay there",
        "go to the {0} then stay at the {1}",
    ),
}


def generated_pairs() -> Iterator[Pair]:
    """The phrasings over every ordered choice of placeholders (permutation augmentation)."""
    for template, phrasings in _PHRASINGS.items():
        arity = 2 if "{1}" in template else 1
        for names in itertools.permutations(PLACEHOLDERS[:3], arity):
            formula = parse(template.format(*names))
            for phrasing in phrasings:
                pair = lifted_pair(phrasing.format(*names), formula, names, f"generated:{template}")
                if pair is not None:
                    yield pair


def composed_pairs() -> Iterator[Pair]:
    """The commands ``phrasings.py`` composes, lifted."""
    for text, formula, places, pattern in composed():
        pair = lifted_pair(text, formula, places, pattern)
        if pair is not None:
            yield pair


def corpus(folder: Path | None = None) -> list[Pair]:
    """Every pair once: the first of those with one source and target (Lang2LTL files name a
    few commands, "reach a" among them, under two pattern types; both copies could otherwise
    land on the two sides of a held-out split)."""
    unique: dict[tuple[tuple[str, ...], tuple[str, ...]], Pair] = {}
    for pair in [*lang2ltl_pairs(folder), *generated_pairs(), *composed_pairs()]:
        unique.setdefault((pair.source, pair.target), pair)
    return list(unique.values())
