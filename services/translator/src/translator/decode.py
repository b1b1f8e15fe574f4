"""Beam search constrained by the grammar of prefix formulas (sec. 5.4.2).

A prefix formula is complete when every operator has its operands. Each beam keeps the depths
of its pending operand slots (one at depth 1 to start); an operator of arity n fills the last
slot and opens n at the next depth, an atom fills it. At every step only tokens that keep the
formula completable within the length limit are allowed, atoms only among the placeholders the
request allows, operators not in a slot at the depth limit of formulas, and EOS only when
nothing is pending. Macros (``macros.py``) count as their expansion against the length and
depth limits: a counting macro takes one atom; a list macro fills its slot and then takes two
to five distinct placeholders and ``#end``. Candidates come out expanded. So every candidate is
a well-formed formula within the limits of ``ling.gltl.formula``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from ling.gltl.formula import MAX_DEPTH
from translator.lifting import PLACEHOLDERS
from translator.macros import DEPTH, END, ITEMS, LENGTH, LIST_DEPTH, LIST_LENGTH, expand
from translator.model import BOS, EOS, Seq2Seq, Vocabulary

ARITY = {"!": 1, "X": 1, "F": 1, "G": 1, "&": 2, "|": 2, "->": 2, "U": 2}
MAX_LENGTH = 120  # the longest corpus formula has 105 prefix tokens
_FEWEST, _MOST = ITEMS[0], ITEMS[-1]


@dataclass(frozen=True)
class Hypothesis:
    tokens: tuple[str, ...]  # prefix tokens, without BOS / EOS
    log_probability: float


@dataclass(frozen=True)
class OpenList:
    """A list macro still taking places: which, the places so far, the depth of its slot."""

    macro: str
    places: tuple[int, ...]
    depth: int

    def grown(self) -> int:
        """Expanded tokens one more place adds (the macro paid for two when it opened)."""
        n = len(self.places)
        if n + 1 <= _FEWEST:
            return 0
        return LIST_LENGTH[self.macro][n + 1] - LIST_LENGTH[self.macro][n]


class Grammar:
    """Per-token arity, expanded length and depth over a target vocabulary, as tensors."""

    def __init__(self, vocab: Vocabulary) -> None:
        self.vocab = vocab
        self.eos = vocab.id(EOS)
        self.end = vocab.ids.get(END)
        size = len(vocab)
        self.arity = torch.zeros(size, dtype=torch.long)  # atoms and specials: 0
        self.length = torch.ones(size, dtype=torch.long)  # expanded tokens a token adds
        self.reach = torch.zeros(size, dtype=torch.long)  # levels below its slot it needs
        self.operand_depth = torch.zeros(size, dtype=torch.long)  # 0: one level deeper
        self.is_list = torch.zeros(size, dtype=torch.bool)
        self.places = self.atoms(set(PLACEHOLDERS))
        for token, i in vocab.ids.items():
            if token in ARITY:
                self.arity[i], self.reach[i] = ARITY[token], 1
            elif token in LENGTH:  # a counting macro: its operand is an atom (decode at the
                # depth limit, where no operator is allowed), then it is written out
                self.arity[i], self.length[i] = 1, LENGTH[token] - 1
                self.reach[i], self.operand_depth[i] = DEPTH[token] - 1, MAX_DEPTH
            elif token in LIST_LENGTH:  # a list macro fills its slot; its places follow
                self.is_list[i] = True
                self.length[i] = LIST_LENGTH[token][_FEWEST]
                self.reach[i] = LIST_DEPTH[token][_FEWEST] - 1
        self.is_operator = (self.arity > 0) | self.is_list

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
        lists: Sequence[OpenList | None] = (),
    ) -> torch.Tensor:
        """Pending slot depths of K beams, expanded tokens remaining (K,) or one for all, and
        each beam's open list macro if any -> (K, V) bool of allowed tokens."""
        open_slots = torch.tensor([len(s) for s in slots])
        top = torch.tensor([s[-1] if s else MAX_DEPTH for s in slots])
        after = open_slots.unsqueeze(1) - 1 + self.arity.unsqueeze(0)  # (K, V)
        room = torch.as_tensor(remaining).reshape(-1, 1).expand(len(slots), 1)
        # each pending operand needs one more token at least
        fits = after + self.length.unsqueeze(0) <= room
        operators = self.is_operator.unsqueeze(0) & (
            top.unsqueeze(1) + self.reach.unsqueeze(0) <= MAX_DEPTH
        )
        if int((atoms & self.places).sum()) < _FEWEST:
            operators &= ~self.is_list  # a list could never close
        mask = (operators | atoms.unsqueeze(0)) & fits & (open_slots > 0).unsqueeze(1)
        mask[:, self.eos] = open_slots == 0
        for row, open_list in enumerate(lists):
            if open_list is not None:
                mask[row] = self._continue(open_list, len(slots[row]), int(room[row]), atoms)
        return mask

    def _continue(
        self, open_list: OpenList, pending: int, room: int, atoms: torch.Tensor
    ) -> torch.Tensor:
        """(V,) bool: what may follow an open list: a new place, if the longer pattern fits,
        or ``#end`` once it has two."""
        mask = torch.zeros(len(self.vocab), dtype=torch.bool)
        n = len(open_list.places)
        if (
            n < _MOST
            and open_list.grown() + pending <= room
            and open_list.depth + LIST_DEPTH[open_list.macro][max(n + 1, _FEWEST)] - 1 <= MAX_DEPTH
        ):
            mask = atoms & self.places
            mask[list(open_list.places)] = False
        if n >= _FEWEST and self.end is not None:
            mask[self.end] = True
        return mask


@torch.no_grad()
def beam_search(
    models: Sequence[Seq2Seq],
    source: list[int],
    target_vocab: Vocabulary,
    grammar: Grammar,
    allowed_atoms: set[str],
    width: int = 5,
    max_length: int = MAX_LENGTH,
) -> list[Hypothesis]:
    """The ``width`` best complete formulas for one source sentence, best first.

    With several models (an ensemble trained from different seeds), a token's score is the
    mean of their log-probabilities (a product of experts): a formula ranks high only where
    every member finds it likely, which corrects one member's slips."""
    src = torch.tensor([source], dtype=torch.long)
    lengths = torch.tensor([len(source)])
    encoded = []  # per model: states, keys, mask, copies
    hidden = []  # per model: decoder state (h, c), one row per beam
    for model in models:
        model.eval()
        states, keys, mask, state = model.encode(src, lengths)
        encoded.append((states, keys, mask, model.copies(src)))
        hidden.append(state)
    atoms = grammar.atoms(allowed_atoms)
    tokens: list[list[int]] = [[]]
    slots: list[list[int]] = [[1]]
    used = [0]  # expanded tokens so far
    lists: list[OpenList | None] = [None]
    scores = torch.zeros(1)
    last = torch.tensor([target_vocab.id(BOS)])
    finished: list[Hypothesis] = []
    done: set[tuple[str, ...]] = set()
    for _ in range(max_length + 1):
        k = len(tokens)
        logp = torch.zeros(k, len(target_vocab))
        for i, (model, (states, keys, mask, copies)) in enumerate(
            zip(models, encoded, strict=True)
        ):
            logits, hidden[i] = model.decoder.step(
                last,
                hidden[i],
                states.expand(k, -1, -1),
                keys.expand(k, -1, -1),
                mask.expand(k, -1),
                None if copies is None else copies.expand(k, -1),
            )
            logp += torch.log_softmax(logits, dim=-1)
        logp /= len(models)
        room = max_length - torch.tensor(used)
        logp = logp.masked_fill(~grammar.allowed(slots, room, atoms, lists), float("-inf"))
        total = (scores.unsqueeze(1) + logp).view(-1)
        best = torch.topk(total, min(width, int(torch.isfinite(total).sum())))
        next_tokens, next_slots, next_used, next_lists, next_scores, rows = [], [], [], [], [], []
        for score, index in zip(best.values.tolist(), best.indices.tolist(), strict=True):
            row, token = divmod(index, logp.shape[1])
            if token == grammar.eos:
                names = expand([target_vocab.tokens[t] for t in tokens[row]])
                if names not in done:  # a macro and its expansion: the same formula
                    done.add(names)
                    finished.append(Hypothesis(names, score))
                continue
            open_list = lists[row]
            if open_list is not None:  # a place of the list, or its end
                grows = token != grammar.end
                next_slots.append(slots[row])
                next_used.append(used[row] + (open_list.grown() if grows else 0))
                next_lists.append(
                    OpenList(open_list.macro, (*open_list.places, token), open_list.depth)
                    if grows
                    else None
                )
            else:
                *rest, depth = slots[row]
                operand = int(grammar.operand_depth[token]) or depth + 1
                next_slots.append(rest + [operand] * int(grammar.arity[token]))
                next_used.append(used[row] + int(grammar.length[token]))
                next_lists.append(
                    OpenList(target_vocab.tokens[token], (), depth)
                    if grammar.is_list[token]
                    else None
                )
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
        tokens, slots, used, lists = next_tokens, next_slots, next_used, next_lists
        scores = torch.tensor(next_scores)
        last = torch.tensor([t[-1] for t in tokens])
        hidden = [(h[index], c[index]) for h, c in hidden]
    finished.sort(key=lambda hyp: hyp.log_probability, reverse=True)
    return finished[:width]
