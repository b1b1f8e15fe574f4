"""Questions in words about a place (issue 22, beyond the seed): "Should I stay away from the
fridge on the way?", "Do I have to go to the window?".

Two readings that differ only on rare trajectories are hard to tell apart by feedback on
actions (a round ends after three perfect episodes that never met the difference), but often
easy to tell apart by asking: what they say of one place. Each question is a property of a
reading's specification automaton (``ling.gltl.spec``), so every hypothesis answers it alike:

* *avoid p*: reading the label {p} first rejects the task (``!p U q``, ``G !p & F q``);
* *visit p*: the formula with p false folds to ``false`` (``F p``, ``!q U p``, ``G F (p & F q)``;
  ``G !q`` needs no place at all). Untimed: a deadline that may expire before the robot
  reaches p (``G F p`` is accepted if G's runs out first) is no way to do without p.

The trainer's yes or no (a button, or said: ``reply``) is taken as feedback on every reading at
once: those it contradicts lose some of their lead (``HypothesisLearner.answer``).
"""

from __future__ import annotations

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
from ling.gltl.spec import SpecAutomaton

Kind = Literal["avoid", "visit"]


@dataclass(frozen=True)
class Question:
    kind: Kind
    place: str

    @property
    def text(self) -> str:
        if self.kind == "avoid":
            return f"Should I stay away from the {self.place} on the way?"
        return f"Do I have to go to the {self.place}?"

    def holds(self, automaton: SpecAutomaton) -> bool:
        """This question's answer under the reading ``automaton`` specifies."""
        if self.kind == "avoid":
            alone = automaton.label_id(frozenset({self.place}))
            return bool(automaton.nominal[alone, 0] == automaton.reject)
        return _without(automaton.formula, self.place) == FALSE


YES = frozenset({"yes", "yeah", "yep", "yup", "sure", "right", "correct", "exactly", "indeed"})
NO = frozenset({"no", "nope", "nah", "not", "don't", "dont", "never", "wrong"})


def reply(text: str) -> bool | None:
    """A typed or spoken answer's yes (True) or no (False), by its first word; None when it
    starts with neither ("yes, stay away" is yes, "go to the fridge" is no answer)."""
    words = text.lower().replace(",", " ").replace(".", " ").replace("!", " ").split()
    if not words:
        return None
    return True if words[0] in YES else False if words[0] in NO else None


def questions(env: Environment) -> list[Question]:
    """What can be asked in ``env``: of each place, whether to visit it, and (where some cell
    shows it alone) whether to avoid it."""
    alone = {next(iter(label)) for label in env.labels if len(label) == 1}
    return [
        Question(kind, place)
        for place in sorted(env.propositions)
        for kind in ("visit", "avoid")
        if kind == "visit" or place in alone
    ]


def _without(formula: Formula, place: str) -> Formula:
    """``formula`` with ``place`` false everywhere, its constants folded."""
    if isinstance(formula, Prop):
        return FALSE if formula.name == place else formula
    node = map_children(formula, lambda child: _without(child, place))
    match node:
        case Not(Const(value)):
            return Const(not value)
        case Next(Const() as c) | Eventually(Const() as c) | Always(Const() as c):
            return c
        case And(Const(False), _) | And(_, Const(False)) | Or(Const(True), _) | Or(_, Const(True)):
            return node.left if isinstance(node.left, Const) else node.right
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
