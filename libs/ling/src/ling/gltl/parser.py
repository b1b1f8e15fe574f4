"""Parsers for the infix and prefix forms of formulas, and the Lang2LTL prefix notation.

Every parser is iterative or depth-bounded and checks the limits of ``ling.limits.MAX_NODES`` and
``MAX_DEPTH``, so hostile input gives a ``FormulaError`` that says where and why, never a
``RecursionError``.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from ling.errors import InvalidArgument, quote
from ling.gltl.formula import (
    FALSE,
    TRUE,
    Always,
    And,
    Eventually,
    Formula,
    FormulaError,
    Implies,
    Next,
    Not,
    Or,
    Prop,
    Until,
    check_limits,
    check_probability,
)
from ling.limits import MAX_DEPTH, MAX_FORMULA_TEXT, MAX_NODES

#: Proposition names: lowercase, digits and underscores, starting with a letter.
PROPOSITION = re.compile(r"[a-z][a-z0-9_]*")

_TOKEN = re.compile(
    r"\s*(?:(?P<op>->|[!&|()]|[XFGU](?![A-Za-z0-9_]))(?:\[(?P<p>[^\]]*)\])?"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*))"
)

_UNARY: dict[str, Callable[[Formula, float | None], Formula]] = {
    "!": lambda a, p: Not(a),
    "X": lambda a, p: Next(a),
    "F": Eventually,
    "G": Always,
}
_PRECEDENCE = {"U": 4, "&": 3, "|": 2, "->": 1}
_RIGHT_ASSOCIATIVE = {"U", "->"}
_TAKES_PROBABILITY = {"F", "G", "U"}


@dataclass(frozen=True)
class Token:
    text: str  # operator symbol, "(" / ")", or a name
    p: float | None
    position: int  # 0-based character offset in the input


def _error(text: str, position: int, reason: str) -> FormulaError:
    return FormulaError(f"{reason} at column {position + 1}: {quote(text)}")


def _check_text(text: str) -> None:
    if not isinstance(text, str):
        raise FormulaError(f"a formula must be text, not {type(text).__name__}")
    if len(text) > MAX_FORMULA_TEXT:  # refused before tokenizing
        raise FormulaError(
            f"formula text is {len(text):,} characters, more than {MAX_FORMULA_TEXT:,}"
        )
    if not text.strip():
        raise FormulaError("empty formula")


def tokenize(text: str) -> list[Token]:
    _check_text(text)
    tokens: list[Token] = []
    pos = 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        match = _TOKEN.match(text, pos)
        if match is None:
            start = len(text) - len(text[pos:].lstrip())
            raise _error(text, start, f"unexpected character {text[start]!r}")
        start = match.start("op") if match.group("op") else match.start("name")
        if match.group("op"):
            symbol = match.group("op")
            raw_p = match.group("p")
            p = _probability(text, match.start("p"), raw_p) if raw_p is not None else None
            if p is not None and symbol not in _TAKES_PROBABILITY:
                raise _error(text, start, f"operator {symbol!r} takes no continuation probability")
            tokens.append(Token(symbol, p, start))
        else:
            tokens.append(Token(match.group("name"), None, start))
        pos = match.end()
    return tokens


def _probability(text: str, position: int, raw: str) -> float:
    try:
        p = float(raw)
    except ValueError:
        raise _error(
            text, position, f"continuation probability {quote(raw)} is not a number"
        ) from None
    try:
        check_probability(p)
    except FormulaError as exc:
        raise _error(text, position, str(exc)) from None
    return p


def _atom(text: str, token: Token, allowed: frozenset[str] | None) -> Formula:
    name = token.text
    if name == "true":
        return TRUE
    if name == "false":
        return FALSE
    if not PROPOSITION.fullmatch(name):
        raise _error(
            text,
            token.position,
            f"{quote(name)} is not a proposition (lowercase letters, digits, _)",
        )
    if allowed is not None and name not in allowed:
        known = ", ".join(sorted(allowed)) or "none"
        raise _error(text, token.position, f"unknown proposition {quote(name)} (known: {known})")
    return Prop(name)


class _InfixParser:
    """Precedence climbing with an explicit depth counter."""

    def __init__(self, text: str, allowed: frozenset[str] | None) -> None:
        self.text = text
        self.tokens = tokenize(text)
        self.i = 0
        self.allowed = allowed
        self.depth = 0  # operators on the way down: the formula's depth
        self.parens = 0  # open parentheses on the way down: bounds the recursion only
        self.nodes = 0

    def parse(self) -> Formula:
        if not self.tokens:
            raise FormulaError("empty formula")
        formula = self.binary(0)
        if self.i < len(self.tokens):
            token = self.tokens[self.i]
            raise _error(self.text, token.position, f"unexpected {token.text!r} after a formula")
        return check_limits(formula)

    def peek(self) -> Token | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def enter(self, position: int) -> None:
        self.depth += 1
        self.nodes += 1
        if self.depth > MAX_DEPTH:
            raise _error(self.text, position, f"formula nested more than {MAX_DEPTH} deep")
        if self.nodes > MAX_NODES:
            raise _error(self.text, position, f"formula has more than {MAX_NODES} nodes")

    def binary(self, min_level: int) -> Formula:
        left = self.unary()
        while (token := self.peek()) is not None and token.text in _BINARY:
            level = _PRECEDENCE[token.text]
            if level < min_level:
                break
            self.i += 1
            self.enter(token.position)
            next_level = level if token.text in _RIGHT_ASSOCIATIVE else level + 1
            right = self.binary(next_level)
            self.depth -= 1
            left = _BINARY[token.text](left, right, token.p)
        return left

    def unary(self) -> Formula:
        token = self.peek()
        if token is None:
            end = len(self.text.rstrip())
            raise _error(self.text, end, "formula ends where an operand was expected")
        self.i += 1
        if token.text == "(":  # grouping: neither a node nor a level of the formula
            self.parens += 1
            try:
                if self.parens > MAX_DEPTH:
                    raise _error(
                        self.text, token.position, f"formula nested more than {MAX_DEPTH} deep"
                    )
                inner = self.binary(0)
                closing = self.peek()
                if closing is None or closing.text != ")":
                    where = closing.position if closing else len(self.text.rstrip())
                    raise _error(
                        self.text,
                        where,
                        f"missing ')' to close the '(' of column {token.position + 1}",
                    )
                self.i += 1
                return inner
            finally:
                self.parens -= 1
        self.enter(token.position)
        try:
            if token.text in _UNARY:
                return _UNARY[token.text](self.unary(), token.p)
            if token.text in _BINARY or token.text == ")":
                raise _error(
                    self.text, token.position, f"expected an operand, found {token.text!r}"
                )
            return _atom(self.text, token, self.allowed)
        finally:
            self.depth -= 1


#: Distinct texts whose parses ``parse`` keeps, and the longest text kept. A learner holds a
#: hundred-odd hypotheses per session, mostly the same templates in every session: one shared
#: tree per text (formulas are immutable) instead of a copy each, which at a thousand sessions
#: is 400,000 objects fewer for the memory and for every full pass of the garbage collector.
#: Long texts (a caller's, not a template) are parsed afresh, so the cache stays a few MiB.
SHARED_PARSES, SHARED_TEXT = 4096, 512


def parse(text: str, propositions: Iterable[str] | None = None) -> Formula:
    """Parse the infix form, e.g. ``F (window & F fridge)``.

    With ``propositions``, any other proposition name is refused.
    """
    if propositions is None and len(text) <= SHARED_TEXT:
        return _shared_parse(text)
    if propositions is None:
        return _InfixParser(text, None).parse()
    return _InfixParser(text, frozenset(propositions)).parse()


@functools.lru_cache(maxsize=SHARED_PARSES)
def _shared_parse(text: str) -> Formula:
    return _InfixParser(text, None).parse()


def parse_field(text: str, field: str = "formula") -> Formula:
    """``parse`` for a request's field: a formula that does not parse is an InvalidArgument
    naming the field, with the parser's reason."""
    try:
        return parse(text)
    except FormulaError as exc:
        raise InvalidArgument(field, f"does not parse: {exc}") from None


def parse_prefix(text: str, propositions: Iterable[str] | None = None) -> Formula:
    """Parse the prefix token form, e.g. ``F & window F fridge``."""
    allowed = frozenset(propositions) if propositions is not None else None
    return _from_prefix(text, tokenize(text), allowed, _BINARY)


# Lang2LTL's prefix notation: our operators plus i (implies), e (equivalent), M (strong release).
_LANG2LTL_OPERATORS = {"i": "->", "e": "e", "M": "M"}


def from_lang2ltl(text: str, propositions: Iterable[str] | None = None) -> Formula:
    """Convert a formula in the Lang2LTL corpus's prefix notation to ours.

    ``i`` becomes ``->``; ``e`` (equivalence) becomes ``(a -> b) & (b -> a)``; ``M`` (strong
    release, ``a M b``: b holds up to and including the moment a first holds, which must happen)
    becomes ``b U (a & b)``.
    """
    allowed = frozenset(propositions) if propositions is not None else None
    _check_text(text)
    tokens: list[Token] = []
    position = 0
    for word in text.split():
        position = text.index(word, position)
        tokens.append(Token(_LANG2LTL_OPERATORS.get(word, word), None, position))
        position += len(word)
    return _from_prefix(text, tokens, allowed, _LANG2LTL_BINARY)


def _equivalent(a: Formula, b: Formula, p: float | None) -> Formula:
    return And(Implies(a, b), Implies(b, a))


def _strong_release(a: Formula, b: Formula, p: float | None) -> Formula:
    return Until(b, And(a, b), p)


_Builder = Callable[[Formula, Formula, float | None], Formula]
_BINARY: dict[str, _Builder] = {
    "U": lambda a, b, p: Until(a, b, p),
    "&": lambda a, b, p: And(a, b),
    "|": lambda a, b, p: Or(a, b),
    "->": lambda a, b, p: Implies(a, b),
}
_LANG2LTL_BINARY: dict[str, _Builder] = {**_BINARY, "e": _equivalent, "M": _strong_release}


def _from_prefix(
    text: str, tokens: list[Token], allowed: frozenset[str] | None, binary: dict[str, _Builder]
) -> Formula:
    """Read prefix tokens right to left with an operand stack: no recursion at all."""
    if not tokens:
        raise FormulaError("empty formula")
    if len(tokens) > MAX_NODES:
        raise FormulaError(f"formula has {len(tokens)} tokens, more than the limit of {MAX_NODES}")
    stack: list[Formula] = []
    for token in reversed(tokens):
        if token.text in ("(", ")"):
            raise _error(text, token.position, "parentheses are not used in prefix form")
        if token.text in _UNARY:
            if not stack:
                raise _error(text, token.position, f"operator {token.text!r} lacks its operand")
            stack.append(_UNARY[token.text](stack.pop(), token.p))
        elif token.text in binary:
            if len(stack) < 2:
                raise _error(text, token.position, f"operator {token.text!r} lacks an operand")
            left = stack.pop()
            right = stack.pop()
            stack.append(binary[token.text](left, right, token.p))
        else:
            stack.append(_atom(text, token, allowed))
    if len(stack) != 1:
        raise _error(text, tokens[0].position, f"{len(stack)} formulas where one was expected")
    return check_limits(stack[0])
