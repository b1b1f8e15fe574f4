"""Beam search constrained by the grammar of prefix formulas (sec. 5.4.2).

A prefix formula is complete when every operator has its operands. Each beam keeps the depths
of its pending operand slots (one at depth 1 to start); an operator of arity n fills the last
slot and opens n at the next depth, an atom fills it. At every step only tokens that keep the
formula completable within the length limit are allowed, atoms only among the placeholders the
request allows, operators not in a slot at the depth limit of formulas, and EOS only when
nothing is pending. A macro (``macros.py``) fills its slot and then takes only its arguments:
a counting macro a count and an atom, a list macro two to five distinct placeholders and
``#end``. It counts as its expansion against the length and depth limits: the smallest when
it opens, the rest as its count or places come. Candidates come out expanded. So every
candidate is a well-formed formula within the limits of ``ling.gltl.formula``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from ling.limits import MAX_DEPTH
from translator.ensemble import Ensemble
from translator.lifting import PLACEHOLDERS
from translator.macros import COUNTING, DEPTH, END, ITEMS, LENGTH, LISTS, expand
from translator.model import BOS, EOS, Vocabulary

ARITY = {"!": 1, "X": 1, "F": 1, "G": 1, "&": 2, "|": 2, "->": 2, "U": 2}
MAX_LENGTH = 120  # the longest corpus formula has 105 prefix tokens


@dataclass(frozen=True)
class Hypothesis:
    tokens: tuple[str, ...]  # prefix tokens, without BOS / EOS
    log_probability: float


@dataclass(frozen=True)
class OpenMacro:
    """A macro still taking arguments: which, its arguments so far, the depth of its slot."""

    macro: str
    args: tuple[str, ...]
    depth: int

    @property
    def counting(self) -> bool:
        return self.macro in COUNTING

    def size(self) -> int:
        """Its count, or its number of places."""
        return int(self.args[0]) if self.counting else len(self.args)

    def charged(self) -> int:
        """Expanded tokens charged so far: the smallest expansion (a list of one place is
        charged as one of two), or the one its arguments make once they make a larger one."""
        sizes = LENGTH[self.macro]
        if not self.args:
            return min(sizes.values())
        return sizes.get(self.size(), min(sizes.values()))


class Grammar:
    """Per-token arity, expanded length and depth over a target vocabulary, as tensors."""

    def __init__(self, vocab: Vocabulary) -> None:
        self.vocab = vocab
        self.eos = vocab.id(EOS)
        size = len(vocab)
        self.arity = torch.zeros(size, dtype=torch.long)  # atoms and specials: 0
        self.length = torch.ones(size, dtype=torch.long)  # expanded tokens a token adds
        self.reach = torch.zeros(size, dtype=torch.long)  # levels below its slot it needs
        self.is_macro = torch.zeros(size, dtype=torch.bool)
        self.is_list = torch.zeros(size, dtype=torch.bool)
        self.places = self.atoms(set(PLACEHOLDERS))
        for token, i in vocab.ids.items():
            if token in ARITY:
                self.arity[i], self.reach[i] = ARITY[token], 1
            elif token in LENGTH and self._has_arguments(token):
                # a macro fills its slot; its arguments follow
                self.is_macro[i], self.is_list[i] = True, token in LISTS
                self.length[i] = min(LENGTH[token].values())
                self.reach[i] = min(DEPTH[token].values()) - 1
        self.is_operator = (self.arity > 0) | self.is_macro

    def _has_arguments(self, macro: str) -> bool:
        """Whether the vocabulary can complete the macro: a count token, or ``#end``."""
        if macro in COUNTING:
            return any(str(n) in self.vocab.ids for n in LENGTH[macro])
        return END in self.vocab.ids

    def atoms(self, allowed: set[str]) -> torch.Tensor:
        """(V,) bool: the atom tokens a request allows."""
        mask = torch.zeros(len(self.vocab), dtype=torch.bool)
        for token in allowed:
            if token in self.vocab.ids:
                mask[self.vocab.id(token)] = True
        return mask

    def allowed(
        self,
        slots: list[list[int]],
        remaining: torch.Tensor | int,
        atoms: torch.Tensor,
        macros: Sequence[OpenMacro | None] = (),
    ) -> torch.Tensor:
        """Pending slot depths of K beams, expanded tokens remaining (K,) or one for all, and
        each beam's open macro if any -> (K, V) bool of allowed tokens."""
        open_slots = torch.tensor([len(s) for s in slots])
        top = torch.tensor([s[-1] if s else MAX_DEPTH for s in slots])
        after = open_slots.unsqueeze(1) - 1 + self.arity.unsqueeze(0)  # (K, V)
        room = torch.as_tensor(remaining).reshape(-1, 1).expand(len(slots), 1)
        # each pending operand needs one more token at least
        fits = after + self.length.unsqueeze(0) <= room
        operators = self.is_operator.unsqueeze(0) & (
            top.unsqueeze(1) + self.reach.unsqueeze(0) <= MAX_DEPTH
        )
        if int((atoms & self.places).sum()) < min(ITEMS):
            operators &= ~self.is_list  # a list could never close
        mask = (operators | atoms.unsqueeze(0)) & fits & (open_slots > 0).unsqueeze(1)
        mask[:, self.eos] = open_slots == 0
        for row, macro in enumerate(macros):
            if macro is not None:
                mask[row] = self._arguments(macro, len(slots[row]), int(room[row]), atoms)
        return mask

    def _arguments(
        self, macro: OpenMacro, pending: int, room: int, atoms: torch.Tensor
    ) -> torch.Tensor:
        """(V,) bool: what may follow an open macro: a count whose expansion fits, then an
        atom; or a new distinct place, if the longer list fits, and ``#end`` after two."""
        if macro.counting and macro.args:
            return atoms.clone()
        sizes = LENGTH[macro.macro]

        def fits(n: int) -> bool:
            return (
                sizes[n] - macro.charged() + pending <= room
                and macro.depth + DEPTH[macro.macro][n] - 1 <= MAX_DEPTH
            )

        mask = torch.zeros(len(self.vocab), dtype=torch.bool)
        if macro.counting:
            for n in sizes:
                if str(n) in self.vocab.ids and fits(n):
                    mask[self.vocab.id(str(n))] = True
            return mask
        n = max(len(macro.args) + 1, min(sizes))
        if n in sizes and fits(n):
            mask |= atoms & self.places
            mask[[self.vocab.id(p) for p in macro.args]] = False
        if len(macro.args) >= min(sizes):
            mask[self.vocab.id(END)] = True
        return mask

    def advance(self, macro: OpenMacro, token: int) -> tuple[OpenMacro | None, int]:
        """An open macro after one more token: still open or complete, and the expanded
        tokens that token adds."""
        name = self.vocab.tokens[token]
        if name == END:
            return None, 0
        grown = OpenMacro(macro.macro, (*macro.args, name), macro.depth)
        added = grown.charged() - macro.charged()
        complete = grown.counting and len(grown.args) == 2
        return (None if complete else grown), added


@torch.no_grad()
def beam_search(
    ensemble: Ensemble,
    source: list[int],
    target_vocab: Vocabulary,
    grammar: Grammar,
    allowed_atoms: set[str],
    width: int = 5,
    max_length: int = MAX_LENGTH,
) -> list[Hypothesis]:
    """The ``width`` best complete formulas for one source sentence, best first, scored by
    their log-probability under the ensemble (``ensemble.py``; one model is one member)."""
    memory, state = ensemble.encode(source)
    atoms = grammar.atoms(allowed_atoms)
    tokens: list[list[int]] = [[]]
    slots: list[list[int]] = [[1]]
    used = [0]  # expanded tokens so far
    macros: list[OpenMacro | None] = [None]
    scores = torch.zeros(1)
    last = torch.tensor([target_vocab.id(BOS)])
    finished: list[Hypothesis] = []
    done: set[tuple[str, ...]] = set()
    for _ in range(max_length + 1):
        logp, state = ensemble.step(last, state, memory)
        room = max_length - torch.tensor(used)
        logp = logp.masked_fill(~grammar.allowed(slots, room, atoms, macros), float("-inf"))
        total = (scores.unsqueeze(1) + logp).view(-1)
        best = torch.topk(total, min(width, int(torch.isfinite(total).sum())))
        next_tokens, next_slots, next_used, next_scores, rows = [], [], [], [], []
        next_macros: list[OpenMacro | None] = []
        for score, index in zip(best.values.tolist(), best.indices.tolist(), strict=True):
            row, token = divmod(index, logp.shape[1])
            if token == grammar.eos:
                names = expand([target_vocab.tokens[t] for t in tokens[row]])
                if names not in done:  # a macro and its expansion: the same formula
                    done.add(names)
                    finished.append(Hypothesis(names, score))
                continue
            macro = macros[row]
            if macro is not None:  # an argument of the open macro
                macro, added = grammar.advance(macro, token)
                next_slots.append(slots[row])
                next_used.append(used[row] + added)
            else:
                *rest, depth = slots[row]
                next_slots.append(rest + [depth + 1] * int(grammar.arity[token]))
                next_used.append(used[row] + int(grammar.length[token]))
                if grammar.is_macro[token]:
                    macro = OpenMacro(target_vocab.tokens[token], (), depth)
            next_macros.append(macro)
            next_tokens.append([*tokens[row], token])
            next_scores.append(score)
            rows.append(row)
        # Scores only fall as beams grow: stop once no open beam can beat the width-th finished
        # one (stopping at the first ``width`` finished would favour short formulas).
        finished.sort(key=lambda hyp: hyp.log_probability, reverse=True)
        if not rows or (
            len(finished) >= width and max(next_scores) < finished[width - 1].log_probability
        ):
            break
        index = torch.tensor(rows)
        tokens, slots, used, macros = next_tokens, next_slots, next_used, next_macros
        scores = torch.tensor(next_scores)
        last = torch.tensor([t[-1] for t in tokens])
        state = (state[0][:, index], state[1][:, index])
    finished.sort(key=lambda hyp: hyp.log_probability, reverse=True)
    return finished[:width]
