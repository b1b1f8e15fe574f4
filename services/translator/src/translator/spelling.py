"""What people type, made into words the model and the environment know, before lifting.

Three steps over the lowercase words of a command (``lifting.words``):
- **Contractions** become the words the corpus writes ("don't", "dont" -> "do not"; "you're"
  -> "you are"): the corpus has no contraction at all, so "don't go to the oven" read as
  unknown words and lost its negation.
- **Shorthand** of chat (``CHAT``: "pls", "u", "n" for "and") is written out, unless the
  environment names a place so.
- **Spelling**: a word that neither the model's vocabulary nor the environment's place names
  (with synonyms and plurals) hold becomes the known word one edit away (two for words of eight
  letters or more): a letter left out, added, changed, or two swapped (Damerau's four kinds of
  single error). Of equally near words a negation wins (misread, "nevar" as "near" would send
  the robot where it was told never to go), then a place name (a command is about places),
  then the likelier error: two letters swapped, then a letter left out, added, changed. A
  change of the first letter is not tried (people rarely get it wrong), so "couch" never
  becomes "touch". Words of their own (``OWN_WORDS``: every place name and synonym of any
  environment, household things and rooms, directions, numbers) are never changed, so that a
  place the environment lacks stays unknown ("oven" in grid5 does not become "over"); nor is a
  word with no known word near.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

from ling.env import BUILTIN
from translator.lifting import SYNONYMS, words

#: Contractions whose negation is not simply the stem and "not".
_IRREGULAR = {"can": "can not", "won": "will not", "shan": "shall not", "ain": "is not"}
#: A contraction's suffix after the apostrophe, and the word it stands for.
_SUFFIXES = {"re": "are", "ve": "have", "ll": "will", "d": "would", "m": "am"}
#: Words whose "'s" is "is" ("it's"); another "'s" is a possessive and is dropped.
_IS = {"it", "that", "there", "here", "what", "where", "who", "he", "she"}
_APOSTROPHES = re.compile(r"[\u2018\u2019`]")
_CONTRACTION = re.compile(r"\b([a-z]+)'(t|re|ve|ll|d|m|s)\b")
#: Negations typed without the apostrophe ("dont", "doesnt", "cant").
_BARE = {
    **{
        f"{stem}nt": f"{stem} not"
        for stem in (
            "do",
            "does",
            "did",
            "is",
            "are",
            "was",
            "were",
            "should",
            "would",
            "could",
            "must",
            "have",
            "has",
            "had",
            "need",
        )
    },
    "cant": "can not",
    "wont": "will not",
    "goto": "go to",  # not a negation, but typed as one word the same way
}
_BARE_NEGATION = re.compile(r"\b(" + "|".join(_BARE) + r")\b")
#: Shorthand typed with a slash: "w/o the oven", "w/ care".
_SLASHED = {"w/o": "without", "w/out": "without", "w/": "with "}
_SLASH = re.compile(r"\b(w/out\b|w/o\b|w/)")
#: An arrow between two places: "table -> fridge -> chair", "a --> b", "a => b".
_ARROW = re.compile(r"\s*(?:-+>|=+>|\u2192)\s*")


def expand_contractions(text: str) -> str:
    """Lowercase ``text`` with its contractions and shorthand written out."""
    text = _APOSTROPHES.sub("'", text.lower())
    text = _BARE_NEGATION.sub(lambda match: _BARE[match[1]], text)
    text = _SLASH.sub(lambda match: _SLASHED[match[1]], text)
    text = _ARROW.sub(" then ", text)
    return _CONTRACTION.sub(_expanded, text)


def _expanded(match: re.Match[str]) -> str:
    word, suffix = match[1], match[2]
    if suffix == "t":  # "don't": the word is "don", its stem "do"
        return _IRREGULAR.get(word, f"{word.removesuffix('n')} not")
    if suffix == "s":
        if word == "let":
            return "let us"
        return f"{word} is" if word in _IS else word
    return f"{word} {_SUFFIXES[suffix]}"


#: Shorthand of chat and texting, one word each: "pls", "u", "n" ("the fridge n the table").
CHAT = {"pls": "please", "plz": "please", "u": "you", "ur": "your", "n": "and", "b4": "before"}
#: Negations, which win a tie between equally near words.
NEGATIONS = frozenset({"never", "not", "no", "none", "nowhere", "without", "neither", "nor"})
#: Words that are words of their own, never corrected into a word the model knows.
OWN_WORDS = frozenset(
    {word for name in SYNONYMS for word in name.split("_")}
    | {word for phrases in SYNONYMS.values() for phrase in phrases for word in words(phrase)}
    | {word for env in BUILTIN.values() for name in env.propositions for word in name.split("_")}
    | {
        "bath", "bathroom", "bed", "bedroom", "kitchen", "garage", "garden", "yard", "porch",
        "hall", "hallway", "stairs", "closet", "office", "attic", "basement", "balcony", "deck",
        "desk", "shelf", "bookshelf", "sink", "tub", "shower", "toilet", "lamp", "rug", "mat",
        "bin", "box", "bag", "toy", "toys", "plant", "plants", "cat", "dog", "crib", "wall",
        "door", "dishwasher", "washer", "dryer", "microwave", "freezer", "cupboard", "pantry",
        "left", "right", "last", "bring", "alone", "roam", "note", "newer", "nay", "seven",
        "eight", "nine", "ten",
    }
)  # fmt: skip


class Speller:
    """Corrects words against the known ones: the model's vocabulary and, per call, the
    environment's place words."""

    def __init__(self, vocabulary: Iterable[str]) -> None:
        self.vocabulary = frozenset(w for w in vocabulary if w.isalpha())

    def correct(self, tokens: Sequence[str], places: Iterable[str] = ()) -> list[str]:
        """``tokens`` with chat shorthand written out and every unknown word that is near a
        known one replaced by it; the words of ``places`` stay as they are (a cell "n")."""
        place_words = frozenset(places)
        known = self.vocabulary | place_words
        return [_corrected(w, known, place_words) for w in tokens]


def _corrected(word: str, known: frozenset[str], places: frozenset[str]) -> str:
    if word in places:
        return word
    if word in CHAT:
        return CHAT[word]
    if word in known or word in OWN_WORDS or not word.isalpha():
        return word
    return _nearest(word, known, places)


def _nearest(word: str, known: frozenset[str], places: frozenset[str]) -> str:
    """The known word nearest ``word`` (the module's docstring), or ``word`` when none is."""
    limit = 2 if len(word) >= 8 else 1 if len(word) >= 4 else 0
    best: tuple[int, bool, bool, int, str] | None = None
    for candidate in known:
        if abs(len(candidate) - len(word)) > limit or not _same_start(word, candidate):
            continue
        found = _edit(word, candidate, limit)
        if found is not None:
            rank = (
                found[0],
                candidate not in NEGATIONS,
                candidate not in places,
                found[1],
                candidate,
            )
            best = rank if best is None else min(best, rank)
    return word if best is None else best[-1]


def _same_start(typed: str, known: str) -> bool:
    """The first letter right, or the first two swapped ("hte")."""
    return typed[0] == known[0] or typed[1::-1] == known[:2]


#: The likelier single errors first: swapped, left out (the known word is longer), added, changed.
_SWAP, _LEFT_OUT, _ADDED, _CHANGED = range(4)


def _edit(typed: str, known: str, limit: int) -> tuple[int, int] | None:
    """The optimal-string-alignment distance from ``typed`` to ``known`` if within ``limit``
    (a lone transposition even at limit 0), and the kind of its likeliest single error."""
    if limit == 0:
        swapped = len(typed) == len(known) and _one_swap(typed, known)
        return (1, _SWAP) if swapped else None
    rows, cols = len(typed) + 1, len(known) + 1
    d = [[0] * cols for _ in range(rows)]
    for i in range(rows):
        d[i][0] = i
    for j in range(cols):
        d[0][j] = j
    for i in range(1, rows):
        for j in range(1, cols):
            cost = typed[i - 1] != known[j - 1]
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost)
            if i > 1 and j > 1 and typed[i - 1] == known[j - 2] and typed[i - 2] == known[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
        if min(d[i]) > limit and min(d[i - 1]) > limit:  # a swap reaches back two rows
            return None
    distance = d[-1][-1]
    if distance == 0 or distance > limit:
        return None
    if len(known) > len(typed):
        kind = _LEFT_OUT
    elif len(known) < len(typed):
        kind = _ADDED
    else:
        kind = _SWAP if _one_swap(typed, known) else _CHANGED
    return distance, kind


def _one_swap(typed: str, known: str) -> bool:
    differ = [i for i, (a, b) in enumerate(zip(typed, known, strict=True)) if a != b]
    return (
        len(differ) == 2
        and differ[1] == differ[0] + 1
        and typed[differ[0]] == known[differ[1]]
        and typed[differ[1]] == known[differ[0]]
    )
