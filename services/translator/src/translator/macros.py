"""Counting macros: one target token for "at least / at most / exactly n times".

Lang2LTL writes "visit a at least three times" as 24 prefix tokens of near-repetition, and
"exactly five times" as 105; a decoder that writes them token by token loses count (most of
its errors were one repetition too few). Here each such formula is one macro token followed by
its atom (``#ge3 p0``), the model learns the short form, and ``expand`` writes the formula out
after decoding. The macros take an atom only (the decoder opens their operand slot at the depth
limit, where the grammar allows no operator), so an expanded candidate is as well-formed as any
other, and the decoder counts its expanded length and depth against the formula limits.

Source side, ``normalise_numbers`` makes "twice", "two times" and "2 times" the same tokens
(applied as the encoder reads, ``training.source_ids``; the corpus keeps the words).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

from ling.gltl.formula import depth, normal_form, to_prefix
from ling.gltl.parser import parse_prefix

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
#: macro token -> prefix template over the atom ``x``, in the normal form the model learns
#: (``ling.gltl.formula.normal_form``; the operand order it picks is the same for any atom)
TEMPLATES = {m: to_prefix(normal_form(parse_prefix(t))) for m, t in _WRITTEN.items()}
MACROS = tuple(TEMPLATES)
_TOKENS = {m: tuple(t.split()) for m, t in TEMPLATES.items()}
#: expanded length (atom occurrences included) and nesting depth of each macro
LENGTH = {m: len(t) for m, t in _TOKENS.items()}
DEPTH = {m: depth(parse_prefix(TEMPLATES[m])) for m in MACROS}


def expansion(macro: str, atom: str) -> tuple[str, ...]:
    return tuple(atom if t == _ATOM else t for t in _TOKENS[macro])


def expand(tokens: Sequence[str]) -> tuple[str, ...]:
    """Prefix tokens with every ``macro atom`` written out."""
    out: list[str] = []
    i = 0
    while i < len(tokens):
        if tokens[i] in TEMPLATES and i + 1 < len(tokens):
            out += expansion(tokens[i], tokens[i + 1])
            i += 2
        else:
            out.append(tokens[i])
            i += 1
    return tuple(out)


@functools.lru_cache(maxsize=4096)
def compress(tokens: tuple[str, ...], atoms: tuple[str, ...]) -> tuple[str, ...]:
    """The inverse of ``expand``: the longest macro expansions (over an atom) replaced."""
    patterns = sorted(
        ((expansion(m, a), (m, a)) for m in MACROS for a in atoms),
        key=lambda item: len(item[0]),
        reverse=True,
    )
    out: list[str] = []
    i = 0
    while i < len(tokens):
        for pattern, short in patterns:
            if tokens[i : i + len(pattern)] == pattern:
                out += short
                i += len(pattern)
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
