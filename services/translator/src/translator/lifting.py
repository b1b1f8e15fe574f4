"""Lifting: proposition mentions become placeholders before translation and come back after.

"go to the kitchen island then the fridge" with propositions {table, fridge} (and the synonym
"kitchen island" for table) lifts to ``go to the p0 then the p1`` with p0 = table, p1 = fridge;
the model only ever sees placeholders, so a command about a proposition never seen in training
translates. Placeholders are numbered by first mention.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

#: Placeholders the model knows: p0 .. p4 (the corpus never needs more than five).
PLACEHOLDERS = tuple(f"p{i}" for i in range(5))

#: Words people use for the propositions of our environments (docs/design.md, sec. 5.5).
SYNONYMS: dict[str, tuple[str, ...]] = {
    "table": ("kitchen island", "island", "counter"),
    "fridge": ("refrigerator",),
    "charger": (
        "charging station", "charging dock", "dock", "charging base", "charging pad",
        "base station",
    ),
    "oven": ("stove", "cooker"),
    "couch": ("sofa", "settee"),
    "tv": ("television",),
    "chair": ("seat", "stool", "armchair"),
    "window": ("windowsill", "window sill"),
}  # fmt: skip

_WORD = re.compile(r"[a-z0-9]+")


def words(text: str) -> list[str]:
    """Lowercase word tokens (punctuation and case dropped)."""
    return _WORD.findall(text.lower())


def plural(word: str) -> str:
    if word.endswith(("s", "x", "ch", "sh")):
        return word + "es"
    if word.endswith("y") and word[-2:-1] not in "aeiou":
        return word[:-1] + "ies"
    return word + "s"


def mentions(
    proposition: str, synonyms: Mapping[str, Sequence[str]] = SYNONYMS, plurals: bool = True
) -> list[tuple[str, ...]]:
    """The word sequences that name a proposition: its name, synonyms, their plurals."""
    base = [tuple(proposition.split("_"))]
    base += [tuple(words(s)) for s in synonyms.get(proposition, ())]
    forms = set(base)
    if plurals:
        forms.update((*phrase[:-1], plural(phrase[-1])) for phrase in base)
    return sorted(forms, key=len, reverse=True)


def place_words(
    propositions: Iterable[str], synonyms: Mapping[str, Sequence[str]] = SYNONYMS
) -> set[str]:
    """Every word of every mention of the propositions (``mentions``)."""
    return {word for p in propositions for phrase in mentions(p, synonyms) for word in phrase}


@dataclass(frozen=True)
class Lifted:
    tokens: tuple[str, ...]  # the utterance with placeholders
    placeholders: dict[str, str]  # placeholder -> proposition

    def unlift(self, token: str) -> str:
        return self.placeholders.get(token, token)


def lift(
    text: str,
    propositions: Iterable[str],
    synonyms: Mapping[str, Sequence[str]] = SYNONYMS,
    plurals: bool = True,
) -> Lifted:
    """Replace mentions of the propositions (longest match first) by placeholders."""
    phrases = [(phrase, p) for p in propositions for phrase in mentions(p, synonyms, plurals)]
    phrases.sort(key=lambda item: len(item[0]), reverse=True)
    tokens = words(text)
    out: list[str] = []
    assigned: dict[str, str] = {}  # proposition -> placeholder
    i = 0
    while i < len(tokens):
        for phrase, proposition in phrases:
            if tuple(tokens[i : i + len(phrase)]) == phrase:
                if proposition not in assigned and len(assigned) < len(PLACEHOLDERS):
                    assigned[proposition] = PLACEHOLDERS[len(assigned)]
                out.append(assigned.get(proposition, proposition))
                i += len(phrase)
                break
        else:
            out.append(tokens[i])
            i += 1
    return Lifted(tuple(out), {v: k for k, v in assigned.items()})
