"""GLTL formula syntax tree and its one canonical printing (docs/design.md, Formulas).

Formulas are immutable and hashable, so they can key caches and sets. Two formulas are the same
hypothesis exactly when their canonical printings are equal.

Text syntax: atoms are lowercase proposition names and ``true`` / ``false``; unary ``!`` ``X``
``F`` ``G``; binary ``&`` ``|`` ``->`` ``U``. Unary operators bind tightest, then ``U``, ``&``,
``|``, ``->``. ``U`` and ``->`` associate to the right, ``&`` and ``|`` to the left. ``F``, ``G``
and ``U`` take an optional continuation probability: ``F[0.95] window``, ``a U[0.9] b``; without
one the environment's default applies when the formula is solved.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields, replace

# Larger formulas are refused: the hypothesis space never needs them and the specification
# automaton of a formula can grow exponentially with its size; deeper ones long before
# Python's recursion limit.
from ling.limits import MAX_DEPTH, MAX_NODES


class FormulaError(ValueError):
    """A formula is malformed, too large, or uses something the context does not allow."""


@dataclass(frozen=True, slots=True)
class Formula:
    """Base class of all formula nodes."""

    def children(self) -> tuple[Formula, ...]:
        return ()

    def __str__(self) -> str:
        return to_infix(self)


@dataclass(frozen=True, slots=True)
class Const(Formula):
    value: bool


@dataclass(frozen=True, slots=True)
class Prop(Formula):
    name: str


@dataclass(frozen=True, slots=True)
class Not(Formula):
    arg: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, slots=True)
class Next(Formula):
    arg: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, slots=True)
class Eventually(Formula):
    """``F[p] arg``: arg must come true before a geometric deadline (continue with prob. p)."""

    arg: Formula
    p: float | None = None

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, slots=True)
class Always(Formula):
    """``G[p] arg``, defined as ``!F[p] !arg`` (sec. 2.4)."""

    arg: Formula
    p: float | None = None

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, slots=True)
class And(Formula):
    left: Formula
    right: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


@dataclass(frozen=True, slots=True)
class Or(Formula):
    left: Formula
    right: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


@dataclass(frozen=True, slots=True)
class Implies(Formula):
    left: Formula
    right: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


@dataclass(frozen=True, slots=True)
class Until(Formula):
    """``left U[p] right``: left holds until right does, right before a geometric deadline."""

    left: Formula
    right: Formula
    p: float | None = None

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


TRUE = Const(True)
FALSE = Const(False)

UNARY_SYMBOL: dict[type[Formula], str] = {Not: "!", Next: "X", Eventually: "F", Always: "G"}
BINARY_SYMBOL: dict[type[Formula], str] = {Until: "U", And: "&", Or: "|", Implies: "->"}
# Binding strength of binary operators, higher binds tighter (unary operators bind tightest).
PRECEDENCE: dict[type[Formula], int] = {Until: 4, And: 3, Or: 2, Implies: 1}
RIGHT_ASSOCIATIVE: frozenset[type[Formula]] = frozenset({Until, Implies})
TEMPORAL: tuple[type[Formula], ...] = (Eventually, Always, Until)


def probability_suffix(node: Formula) -> str:
    p = getattr(node, "p", None)
    return "" if p is None else f"[{float(p)!r}]"


def to_infix(formula: Formula) -> str:
    """The canonical infix printing: minimal parentheses, one space around binary operators."""
    return _infix(formula)


def _infix(node: Formula) -> str:
    if isinstance(node, Const):
        return "true" if node.value else "false"
    if isinstance(node, Prop):
        return node.name
    symbol = UNARY_SYMBOL.get(type(node))
    if symbol is not None:
        (arg,) = node.children()
        inner = _infix(arg)
        if isinstance(arg, (And, Or, Implies, Until)):
            inner = f"({inner})"
        sep = "" if symbol == "!" and not probability_suffix(node) else " "
        return f"{symbol}{probability_suffix(node)}{sep}{inner}"
    left, right = node.children()
    level = PRECEDENCE[type(node)]
    right_assoc = type(node) in RIGHT_ASSOCIATIVE
    return (
        f"{_operand(left, level, needs_parens_at_equal=right_assoc)} "
        f"{BINARY_SYMBOL[type(node)]}{probability_suffix(node)} "
        f"{_operand(right, level, needs_parens_at_equal=not right_assoc)}"
    )


def _operand(node: Formula, level: int, *, needs_parens_at_equal: bool) -> str:
    text = _infix(node)
    inner = PRECEDENCE.get(type(node))
    if inner is not None and (inner < level or (inner == level and needs_parens_at_equal)):
        return f"({text})"
    return text


def to_prefix(formula: Formula) -> str:
    """The prefix token form the translator model reads and writes: ``F & window F fridge``."""
    return " ".join(prefix_tokens(formula))


def prefix_tokens(formula: Formula) -> list[str]:
    tokens: list[str] = []
    stack: list[Formula] = [formula]
    while stack:
        node = stack.pop()
        if isinstance(node, Const):
            tokens.append("true" if node.value else "false")
        elif isinstance(node, Prop):
            tokens.append(node.name)
        else:
            symbol = UNARY_SYMBOL.get(type(node)) or BINARY_SYMBOL[type(node)]
            tokens.append(symbol + probability_suffix(node))
            stack.extend(reversed(node.children()))
    return tokens


def normal_form(formula: Formula) -> Formula:
    """The formula with every chain of ``&`` (and of ``|``) flattened, its operands ordered and
    rebuilt right-nested. ``a & b`` and ``b & a`` then print alike: the translator ranks them
    as one candidate, and its training targets (the corpus writes "visit a and b" both ways)
    say one thing. Operands that are not temporal (``is_temporal``) come first, so
    ``F (window & F fridge)`` keeps the order people read; then by canonical printing.
    Right-nested, the prefix form interleaves operators and operands (``& a & b c``) as the
    Lang2LTL corpus does, so a decoder need not count a chain's operands before writing the
    first. (Left-nested chains, and operands grouped by shape, each cost the translator about
    a point of held-out top-1.)"""
    children = formula.children()
    if not children:
        return formula
    if isinstance(formula, (And, Or)):
        kind = type(formula)
        operands: list[Formula] = []
        stack: list[Formula] = [formula]
        while stack:
            node = stack.pop()
            if isinstance(node, kind):
                stack += [node.right, node.left]
            else:
                operands.append(normal_form(node))
        operands.sort(key=lambda operand: (is_temporal(operand), to_infix(operand)))
        out = operands[-1]
        for operand in reversed(operands[:-1]):
            out = kind(operand, out)
        return out
    return map_children(formula, normal_form)


def map_children(formula: Formula, function: Callable[[Formula], Formula]) -> Formula:
    """The node with ``function`` applied to each of its operands (a leaf as it is): the one
    way to rebuild a formula below its root, whatever the node's fields."""
    changes = {
        f.name: function(getattr(formula, f.name))
        for f in fields(formula)
        if isinstance(getattr(formula, f.name), Formula)
    }
    return replace(formula, **changes) if changes else formula


def walk(formula: Formula) -> Iterator[Formula]:
    """Every node of the formula, root first."""
    stack = [formula]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(node.children())


def size(formula: Formula) -> int:
    return sum(1 for _ in walk(formula))


def depth(formula: Formula) -> int:
    best = 0
    stack: list[tuple[Formula, int]] = [(formula, 1)]
    while stack:
        node, d = stack.pop()
        best = max(best, d)
        stack.extend((child, d + 1) for child in node.children())
    return best


def propositions(formula: Formula) -> frozenset[str]:
    return frozenset(node.name for node in walk(formula) if isinstance(node, Prop))


def subformulas(formula: Formula) -> frozenset[Formula]:
    """All sub-trees, the formula itself included (the sub-tree filter of sec. 5.4.3)."""
    return frozenset(walk(formula))


def is_temporal(formula: Formula) -> bool:
    """Sec. 4.2: every root-to-leaf path of the syntax tree passes a temporal operator."""
    if isinstance(formula, TEMPORAL):
        return True
    children = formula.children()
    return bool(children) and all(is_temporal(child) for child in children)


def check_limits(formula: Formula) -> Formula:
    """Refuse formulas beyond the documented size and depth limits, and bad probabilities."""
    n = size(formula)
    if n > MAX_NODES:
        raise FormulaError(f"formula has {n} nodes, more than the limit of {MAX_NODES}")
    d = depth(formula)
    if d > MAX_DEPTH:
        raise FormulaError(f"formula is nested {d} deep, more than the limit of {MAX_DEPTH}")
    for node in walk(formula):
        check_probability(getattr(node, "p", None))
    return formula


def check_probability(p: float | None) -> None:
    if p is not None and not 0.0 < p < 1.0:
        raise FormulaError(f"continuation probability {p:g} is outside the open interval (0, 1)")
