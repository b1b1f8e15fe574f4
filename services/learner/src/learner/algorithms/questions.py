"""Questions in words about places (issue 22, beyond the seed): "Should I stay away from the
fridge on the way?", "Do I have to go to the window?", "Do I have to go to the window before
the fridge?".

Two readings that differ only on rare trajectories are hard to tell apart by feedback on
actions (a round ends after three perfect episodes that never met the difference), but often
easy to tell apart by asking what they say of a place. Each question is a property of a
reading's formula read as plain LTL, without GLTL's deadlines (a deadline that may run out
before the robot gets somewhere is no way of doing without going there), so every hypothesis
answers it alike:

* *avoid p*: the task fails if the robot's first position shows p, alone (``!p U q``,
  ``G !p & F q``; not ``!p U G !q``, which a run that never meets q satisfies anyway);
* *visit p*: no run without p satisfies the task (``F p``, ``!q U p``, ``G F (p & F q)``;
  ``G !q`` needs no place at all, ``F p | F q`` neither of the two);
* *before p q*: the task needs p, and q visited first does not count (``F (p & F q)``, not
  ``F p & F q``; nor ``!q U p``, which forbids q first rather than not counting it), and not
  the other way round as well (a patrol, ``G F (p & F q)``, has no first).

Folding decides only what it reduces to a constant: a residual such as ``G !p & F p``, which
no run satisfies, counts as satisfiable, so such a reading answers "no" where a solver would
say it cannot be done at all (the templates rarely make one).

The trainer's yes or no (a button, or said: ``reply``) is taken as feedback on every reading at
once: those it contradicts lose some of their lead (``HypothesisLearner.answer``).
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import Literal

from ling.env import Environment
from ling.gltl.formula import (
    FALSE,
    TRUE,
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Next,
    Not,
    Or,
    Prop,
    Until,
    map_children,
)

Kind = Literal["avoid", "visit", "before"]


@dataclass(frozen=True)
class Question:
    kind: Kind
    place: str
    other: str = ""  # before: the place that must come second

    @property
    def text(self) -> str:
        if self.kind == "avoid":
            return f"Should I stay away from the {self.place} on the way?"
        if self.kind == "before":
            return f"Do I have to go to the {self.place} before the {self.other}?"
        return f"Do I have to go to the {self.place}?"

    def holds(self, formula: Formula) -> bool:
        """This question's answer under the reading ``formula``."""
        if self.kind == "avoid":
            return _after(formula, frozenset({self.place})) == FALSE
        if self.kind == "before":
            return _order(formula, self.place, self.other) and not _order(
                formula, self.other, self.place
            )
        return _needs(formula, self.place)


# Only words that answer and instruct nothing: "never touch the fridge" and "right" (a way to
# turn) are left to the translator.
YES = frozenset({"yes", "yeah", "yep", "yup", "sure", "correct", "exactly", "indeed"})
NO = frozenset({"no", "nope", "nah"})


def reply(text: str) -> bool | None:
    """A typed or spoken answer's yes (True) or no (False), by its first word; None when it
    starts with neither ("yes, stay away" is yes, "go to the fridge" is no answer)."""
    words = re.findall(r"[a-z']+", text.lower())
    if not words:
        return None
    return True if words[0] in YES else False if words[0] in NO else None


def questions(env: Environment) -> list[Question]:
    """What can be asked in ``env``: of each place, whether to visit it and whether to avoid
    it; of each two, whether one comes before the other."""
    places = sorted(env.propositions)
    return [
        *(Question("visit", p) for p in places),
        *(Question("avoid", p) for p in places),
        *(Question("before", p, q) for p in places for q in places if p != q),
    ]


def _needs(formula: Formula, place: str) -> bool:
    """Whether no run without ``place`` satisfies ``formula`` (as far as folding tells: a
    residual it cannot fold, ``G !p & F p``, counts as satisfiable)."""
    return _without(formula, place) == FALSE


def _order(formula: Formula, first: str, then: str) -> bool:
    """Whether ``formula`` needs ``first``, and ``then`` visited first does not count (nor is
    it forbidden: that is not the same question)."""
    after = _after(formula, frozenset({then}))
    return _needs(formula, first) and after != FALSE and _needs(after, then)


@functools.lru_cache(maxsize=1 << 16)  # readings share their sub-formulas: each read once
def _without(formula: Formula, place: str) -> Formula:
    """``formula`` with ``place`` false everywhere, its constants folded."""
    if isinstance(formula, Prop):
        return FALSE if formula.name == place else formula
    return _fold(map_children(formula, lambda child: _without(child, place)))


@functools.lru_cache(maxsize=1 << 16)
def _after(formula: Formula, label: frozenset[str]) -> Formula:
    """What is left of ``formula`` after a position showing ``label`` (LTL progression)."""
    match formula:
        case Prop(name):
            return Const(name in label)
        case Next(arg):
            return arg
        case Eventually(arg):
            return _fold(Or(_after(arg, label), formula))
        case Always(arg):
            return _fold(And(_after(arg, label), formula))
        case Until(left, right):
            return _fold(Or(_after(right, label), _fold(And(_after(left, label), formula))))
    return _fold(map_children(formula, lambda child: _after(child, label)))


def _fold(node: Formula) -> Formula:
    """``node``, whose operands are folded, with its constants folded."""
    match node:
        case Not(Const(value)):
            return Const(not value)
        case Next(Const() as c) | Eventually(Const() as c) | Always(Const() as c):
            return c
        case And(Const(False), _) | And(_, Const(False)):
            return FALSE
        case Or(Const(True), _) | Or(_, Const(True)):
            return TRUE
        case And(Const(True), other) | And(other, Const(True)):
            return other
        case Or(Const(False), other) | Or(other, Const(False)):
            return other
        case Implies(Const(False), _) | Implies(_, Const(True)):
            return TRUE
        case Implies(Const(True), right):
            return right
        case Implies(left, Const(False)):
            return Not(left)
        case Until(_, Const() as c):
            return c
        case Until(Const(False), right):
            return right
        case Until(Const(True), right):
            return Eventually(right, node.p)
    return node
