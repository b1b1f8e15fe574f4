"""Macros: one target token for a counting formula or for a pattern over a list of places.

Lang2LTL writes "visit a at least three times" as 24 prefix tokens of near-repetition, and
"exactly five times" as 105; a decoder that writes them token by token loses count (most of
its errors were one repetition too few). Here each such formula is one macro token followed by
its atom (``#ge3 p0``). Patterns over several places are the same story at their own scale: "go
to a, b, c and d in strict order" is 47 tokens in which the model would drop one step or pick
the wrong operator for a whole list; as a list macro it is ``#strict p0 p1 p2 p3 #end``, the
pattern decided once and the places written in their order. The model learns the short forms
and ``expand`` writes the formulas out, in normal form, after decoding.

The decoder (``decode.py``) treats a macro as its expansion against the formula limits and
lets it take atoms only (counting macros one, list macros two to five distinct placeholders),
so an expanded candidate is as well-formed as any other.

Source side, ``normalise_numbers`` makes "twice", "two times" and "2 times" the same tokens
(applied as the encoder reads, ``training.source_ids``; the corpus keeps the words).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Sequence

from ling.gltl.formula import depth, normal_form, prefix_tokens, to_prefix
from ling.gltl.parser import parse_prefix
from translator.lifting import PLACEHOLDERS

_ATOM = "x"
COUNTS = range(1, 6)  # the corpus counts 1 to 5


def _at_least(n: int) -> str:
    """F (x & (x U (!x & (!x U F (x & ...))))): n separate visits."""
    return "F & x U x & ! x U ! x " * (n - 1) + "F x"


def _exactly(n: int) -> str:
    leave = "| ! x G | x G " * (n - 1) + "| ! x G | x G ! x"
    visits = "& x F & ! x F " * (n - 1) + "x"
    return f"U {leave} & {visits} {leave}"


_WRITTEN = {
    **{f"#ge{n}": _at_least(n) for n in COUNTS if n > 1},  # at least once is F x
    **{f"#le{n}": "! " + _at_least(n + 1) for n in COUNTS},
    **{f"#eq{n}": _exactly(n) for n in COUNTS},
}
#: counting macro token -> prefix template over the atom ``x``, in the normal form the model
#: learns (``ling.gltl.formula.normal_form``; the operand order it picks is the same for any atom)
TEMPLATES = {m: to_prefix(normal_form(parse_prefix(t))) for m, t in _WRITTEN.items()}
_TOKENS = {m: tuple(t.split()) for m, t in TEMPLATES.items()}
#: expanded length (atom occurrences included) and nesting depth of each counting macro
LENGTH = {m: len(t) for m, t in _TOKENS.items()}
DEPTH = {m: depth(parse_prefix(TEMPLATES[m])) for m in TEMPLATES}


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
_PATTERNS: dict[str, Callable[[Sequence[str]], str]] = {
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
LISTS = tuple(_PATTERNS)
MACROS = (*TEMPLATES, *LISTS, END)


@functools.cache
def written(macro: str, places: tuple[str, ...]) -> tuple[str, ...]:
    """A list macro over these places as prefix tokens in normal form."""
    return tuple(prefix_tokens(normal_form(parse_prefix(_PATTERNS[macro](places)))))


def _largest(measure: Callable[[tuple[str, ...]], int], macro: str, n: int) -> int:
    # over every choice of placeholders: normal form orders the operands by their names
    return max(measure(written(macro, ps)) for ps in itertools.permutations(PLACEHOLDERS, n))


#: list macro -> number of places -> expanded length, and largest nesting depth
LIST_LENGTH = {m: {n: _largest(len, m, n) for n in ITEMS} for m in LISTS}
LIST_DEPTH = {
    m: {n: _largest(lambda t: depth(parse_prefix(" ".join(t))), m, n) for n in ITEMS} for m in LISTS
}


def expansion(macro: str, atom: str) -> tuple[str, ...]:
    return tuple(atom if t == _ATOM else t for t in _TOKENS[macro])


def expand(tokens: Sequence[str]) -> tuple[str, ...]:
    """Prefix tokens with every ``macro atom`` and ``macro places... #end`` written out."""
    out: list[str] = []
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if token in TEMPLATES and i + 1 < len(tokens):
            out += expansion(token, tokens[i + 1])
            i += 2
        elif token in _PATTERNS and END in tokens[i:]:
            close = tokens.index(END, i)
            out += written(token, tuple(tokens[i + 1 : close]))
            i = close + 1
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
        if m in TEMPLATES:
            for a in atoms:
                out.setdefault(expansion(m, a), (m, a))
        elif m in _PATTERNS:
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


def normalise_numbers(tokens: Sequence[str]) -> tuple[str, ...]:
    """Number words as digits; "once", "twice", "thrice" as "1 times" and so on."""
    out: list[str] = []
    for token in tokens:
        out += _NUMBERS.get(token, token).split()
    return tuple(out)
