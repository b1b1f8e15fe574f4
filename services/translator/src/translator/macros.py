"""Macros: one target token for a counting formula or for a pattern over a list of places.

Lang2LTL writes "visit a at least three times" as 24 prefix tokens of near-repetition, and
"exactly five times" as 105; a decoder that writes them token by token loses count (most of
its errors were one repetition too few). Here such a formula is a counting macro, its count
and its atom (``#ge 3 p0``); the count is a target token the model can copy from the command
as it copies placeholders (the source reads "three times" as "3 times"). Patterns over several
places are the same story at their own scale: "go to a, b, c and d in strict order" is 47
tokens in which the model would drop one step or pick the wrong operator for a whole list; as
a list macro it is ``#strict p0 p1 p2 p3 #end``, the pattern decided once and the places
written in their order. The model learns the short forms and ``expand`` writes the formulas
out, in normal form, after decoding.

The decoder (``decode.py``) treats a macro as its expansion against the formula limits and
lets it take only its arguments (a count and an atom; two to five distinct placeholders), so
an expanded candidate is as well-formed as any other.

Source side, ``normalise_numbers`` makes "twice", "two times" and "2 times" the same tokens
(applied as the encoder reads, ``training.source_ids``; the corpus keeps the words).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Sequence

from ling.gltl.formula import depth, normal_form, prefix_tokens
from ling.gltl.parser import parse_prefix
from translator.lifting import PLACEHOLDERS


def _at_least(n: int, x: str) -> str:
    """F (x & (x U (!x & (!x U F (x & ...))))): n separate visits."""
    return f"F & {x} U {x} & ! {x} U ! {x} " * (n - 1) + f"F {x}"


def _exactly(n: int, x: str) -> str:
    leave = f"| ! {x} G | {x} G " * (n - 1) + f"| ! {x} G | {x} G ! {x}"
    visits = f"& {x} F & ! {x} F " * (n - 1) + x
    return f"U {leave} & {visits} {leave}"


#: counting macro -> the counts it takes (the corpus counts 1 to 5; at least once is F x)
#: and its formula over a count and an atom
_COUNTING: dict[str, tuple[range, Callable[[int, str], str]]] = {
    "#ge": (range(2, 6), _at_least),
    "#le": (range(1, 6), lambda n, x: "! " + _at_least(n + 1, x)),
    "#eq": (range(1, 6), _exactly),
}
COUNTS = tuple(str(n) for n in range(1, 6))  # count tokens, as the source writes numbers


def _all(parts: Sequence[str]) -> str:
    return "& " * (len(parts) - 1) + " ".join(parts)


def _strictly_ordered(places: Sequence[str]) -> str:
    """Each place before the next, none of the next before it, and each left before the next
    is first reached (Lang2LTL's strictly ordered visit)."""
    steps = itertools.pairwise(places)
    return _all(
        [part for a, b in steps for part in (f"U ! {b} {a}", f"U ! {a} U {a} U ! {a} {b}")]
        + [f"F {places[-1]}"]
    )


#: list macro -> its formula over places in order, Lang2LTL's pattern types
_LISTS: dict[str, Callable[[Sequence[str]], str]] = {
    "#visit": lambda places: _all([f"F {p}" for p in places]),
    "#patrol": lambda places: _all([f"G F {p}" for p in places]),
    "#avoid": lambda places: _all([f"G ! {p}" for p in places]),
    "#sequence": lambda places: "".join(f"F & {p} " for p in places[:-1]) + f"F {places[-1]}",
    "#ordered": lambda places: _all(
        [f"U ! {b} {a}" for a, b in itertools.pairwise(places)] + [f"F {places[-1]}"]
    ),
    "#strict": _strictly_ordered,
}
END = "#end"  # closes a list macro's places
ITEMS = range(2, len(PLACEHOLDERS) + 1)  # a list names two to five places
COUNTING, LISTS = tuple(_COUNTING), tuple(_LISTS)
MACROS = (*COUNTING, *LISTS, END, *COUNTS)  # the target tokens they add


@functools.cache
def written(macro: str, args: tuple[str, ...]) -> tuple[str, ...]:
    """A macro over its arguments (a count and an atom, or the places) as prefix tokens in
    normal form."""
    if macro in _COUNTING:
        count, atom = args
        prefix = _COUNTING[macro][1](int(count), atom)
    else:
        prefix = _LISTS[macro](args)
    return tuple(prefix_tokens(normal_form(parse_prefix(prefix))))


def _examples(macro: str, n: int) -> list[tuple[str, ...]]:
    """Arguments of a macro with count or number of places n, over every placeholder choice
    (normal form orders operands by their names, so a list's depth can depend on them)."""
    if macro in _COUNTING:
        return [(str(n), PLACEHOLDERS[0])]
    return list(itertools.permutations(PLACEHOLDERS, n))


def _sizes(measure: Callable[[tuple[str, ...]], int]) -> dict[str, dict[int, int]]:
    sizes = {m: _COUNTING[m][0] for m in COUNTING} | {m: ITEMS for m in LISTS}
    return {
        m: {n: max(measure(written(m, args)) for args in _examples(m, n)) for n in ns}
        for m, ns in sizes.items()
    }


#: macro -> count or number of places -> expanded length, and (largest) nesting depth
LENGTH = _sizes(len)
DEPTH = _sizes(lambda tokens: depth(parse_prefix(" ".join(tokens))))


def _places(tokens: Sequence[str]) -> bool:
    """Whether these are a list macro's places: two to five distinct placeholders."""
    distinct = len(set(tokens)) == len(tokens)
    return len(tokens) in ITEMS and distinct and all(t in PLACEHOLDERS for t in tokens)


def _atom(token: str) -> bool:
    return token[:1].isalpha() and token.islower()


def expand(tokens: Sequence[str]) -> tuple[str, ...]:
    """Prefix tokens with every ``#macro count atom`` and ``#macro places... #end`` written
    out (a macro without the arguments it takes is left as it is, and will not parse)."""
    out: list[str] = []
    i = 0
    while i < len(tokens):
        token, rest = tokens[i], tokens[i + 1 :]
        if token in _COUNTING and len(rest) > 1 and rest[0] in COUNTS and _atom(rest[1]):
            out += written(token, (rest[0], rest[1]))
            i += 3
        elif token in _LISTS and END in rest and _places(rest[: rest.index(END)]):
            places = tuple(rest[: rest.index(END)])
            out += written(token, places)
            i += len(places) + 2
        else:
            out.append(token)
            i += 1
    return tuple(out)


@functools.lru_cache(maxsize=64)
def _shorthands(
    atoms: tuple[str, ...], macros: tuple[str, ...]
) -> dict[tuple[str, ...], tuple[str, ...]]:
    """Expansion -> macro form, for the given macros over these atoms."""
    out: dict[tuple[str, ...], tuple[str, ...]] = {}
    places = [a for a in atoms if a in PLACEHOLDERS]
    for m in macros:
        if m in _COUNTING:
            for n, a in itertools.product(LENGTH[m], atoms):
                out.setdefault(written(m, (str(n), a)), (m, str(n), a))
        elif m in _LISTS:
            for n in ITEMS:
                # permutations of sorted places come sorted first: an order-free pattern
                # (visit, patrol, avoid) keeps its places sorted
                for ps in itertools.permutations(sorted(places), n):
                    out.setdefault(written(m, ps), (m, *ps, END))
    return out


@functools.lru_cache(maxsize=4096)
def compress(
    tokens: tuple[str, ...], atoms: tuple[str, ...], macros: tuple[str, ...] = MACROS
) -> tuple[str, ...]:
    """The inverse of ``expand``: the longest expansions of the given macros over the atoms
    replaced by their macro forms."""
    shorthands = _shorthands(atoms, macros)
    lengths = sorted({len(k) for k in shorthands}, reverse=True)
    out: list[str] = []
    i = 0
    while i < len(tokens):
        for n in lengths:
            short = shorthands.get(tokens[i : i + n])
            if short is not None:
                out += short
                i += n
                break
        else:
            out.append(tokens[i])
            i += 1
    return tuple(out)


_NUMBERS = {
    "one": "1",
    "two": "2",
    "three": "3",
    "four": "4",
    "five": "5",
    "six": "6",
    "once": "1 times",
    "twice": "2 times",
    "thrice": "3 times",
}


#: The number words the encoder reads as digits: words of commands, though no vocabulary's.
NUMBER_WORDS = frozenset(_NUMBERS)


def normalise_numbers(tokens: Sequence[str]) -> tuple[str, ...]:
    """Number words as digits; "once", "twice", "thrice" as "1 times" and so on."""
    out: list[str] = []
    for token in tokens:
        out += _NUMBERS.get(token, token).split()
    return tuple(out)
