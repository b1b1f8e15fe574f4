"""The ensemble's decoder steps as one computation: every member's weights stacked.

A decoder step is a dozen small matrix products; on a CPU each costs more in dispatch than in
arithmetic, so members stepped one after another cost a member's time each. Stacked on a
leading member axis, the same products are batched (``torch.baddbmm``) and M members share one
dispatch. What is left per member is reading its weights at every step, so a step reads as few
as it can: the attention context is a weighted sum of the encoder states, and the cell's gates
and the output logits are linear in it, so the states' share of both is projected once per
command (``Memory``) and each step only mixes those projections by the attention weights. The
embedding's share of the gates is a table per token. A step then reads the recurrent and query
weights (1.3 MB a member) instead of all of the cell's and the output's (3.0 MB). The arithmetic
is the members' own (``Decoder.step``; a test holds the two to each other, up to rounding). For
inference on one command at a time: training and fine-tuning work on the members, and an
``Ensemble`` is built again from the models it serves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from translator.model import Seq2Seq

State = tuple[torch.Tensor, torch.Tensor]


@dataclass(frozen=True)
class Memory:
    """One command as every member's decoder attends to it (M members, S source tokens)."""

    states: torch.Tensor  # (M, S, H) the encoder's states (the step reads their projections)
    keys: torch.Tensor  # (M, S, H) their attention keys
    gates: torch.Tensor  # (M, S, 4H) their share of the cell's gates, were each the context
    logits: torch.Tensor  # (M, S, V) their share of the output logits, likewise
    copies: torch.Tensor | None  # (S,) the target id each position names (0: none)


class Ensemble:
    """Members of one configuration (one checkpoint's), decoded together: a token's
    probability is the mean of the members' (a mixture), so a candidate's score is its
    log-probability under one distribution. Against the mean of the members'
    log-probabilities (a product of experts), top-1 by sentence was a pair higher in four of
    nine runs (three splits, two to four members), the same in three, a pair lower in two
    (docs/benchmarks.md)."""

    def __init__(self, models: Sequence[Seq2Seq]) -> None:
        if not models:
            raise ValueError("an ensemble needs at least one member")
        self.models = [model.eval() for model in models]
        decoders = [model.decoder for model in self.models]
        embedding = decoders[0].embed.embedding_dim
        hidden = decoders[0].cell.hidden_size

        def stacked(weights: Sequence[torch.Tensor]) -> torch.Tensor:
            return torch.stack([w.detach() for w in weights])

        attention = [d.attention for d in decoders]
        self.w_query = stacked([a.w_query.weight.T for a in attention])  # (M, H, H)
        self.b_query = stacked([a.w_query.bias for a in attention]).unsqueeze(1)  # (M, 1, H)
        self.v = stacked([a.v.weight.T for a in attention])  # (M, H, 1)
        # LSTMCell: gates (i, f, g, o) = [embedding, context] W_ih^T + h W_hh^T + biases
        with torch.no_grad():
            self.token_gates = stacked(
                [
                    d.embed.weight @ d.cell.weight_ih[:, :embedding].T
                    + d.cell.bias_ih
                    + d.cell.bias_hh
                    for d in decoders
                ]
            )  # (M, V, 4H): the embedding's share and the biases, per target token
        self.w_context_gates = stacked([d.cell.weight_ih[:, embedding:].T for d in decoders])
        # (M, H, 4H): the context's share of the gates
        self.w_hh = stacked([d.cell.weight_hh.T for d in decoders])  # (M, H, 4H)
        # out: logits = [h, context] W^T + b
        self.w_out = stacked([d.out.weight[:, :hidden].T for d in decoders])  # (M, H, V)
        self.w_context_out = stacked([d.out.weight[:, hidden:].T for d in decoders])  # (M, H, V)
        self.b_out = stacked([d.out.bias for d in decoders]).unsqueeze(1)  # (M, 1, V)
        copy = [d.copy_weight for d in decoders if d.copy_weight is not None]
        self.copy_weight = stacked(copy).view(-1, 1, 1) if len(copy) == len(decoders) else None

    def __len__(self) -> int:
        return len(self.models)

    @torch.no_grad()
    def encode(self, source: Sequence[int]) -> tuple[Memory, State]:
        """One command's S token ids -> its ``Memory`` and the initial decoder state (h, c),
        each (M, 1, H)."""
        src = torch.tensor([source], dtype=torch.long)
        lengths = torch.tensor([len(source)])
        encoded = [model.encode(src, lengths) for model in self.models]
        states = torch.stack([e[0][0] for e in encoded])  # (M, S, H)
        keys = torch.stack([e[1][0] for e in encoded])
        h = torch.stack([e[3][0] for e in encoded])  # (M, 1, H)
        c = torch.stack([e[3][1] for e in encoded])
        copies = self.models[0].copies(src) if self.copy_weight is not None else None
        memory = Memory(
            states,
            keys,
            torch.bmm(states, self.w_context_gates),
            torch.bmm(states, self.w_context_out),
            None if copies is None else copies[0],
        )
        return memory, (h, c)

    @torch.no_grad()
    def step(self, token: torch.Tensor, state: State, memory: Memory) -> tuple[torch.Tensor, State]:
        """token (K,) the last token of K beams, state (h, c) each (M, K, H) -> log-probabilities
        (K, V) of the members' mean probabilities, and the new state."""
        h, c = state
        query = torch.baddbmm(self.b_query, h, self.w_query)  # (M, K, H)
        energy = torch.tanh(memory.keys.unsqueeze(1) + query.unsqueeze(2))  # (M, K, S, H)
        scores = torch.bmm(energy.flatten(1, 2), self.v).view(*energy.shape[:3])  # (M, K, S)
        weights = torch.softmax(scores, dim=-1)
        gates = torch.baddbmm(self.token_gates[:, token], weights, memory.gates)
        i, f, g, o = torch.baddbmm(gates, h, self.w_hh).chunk(4, dim=-1)  # (M, K, H) each
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        logits = torch.baddbmm(torch.baddbmm(self.b_out, weights, memory.logits), h, self.w_out)
        if memory.copies is not None and self.copy_weight is not None:
            index = memory.copies.expand(*weights.shape)
            mass = torch.zeros_like(logits).scatter_add(2, index, weights)
            mass[..., 0] = 0.0  # positions naming no target token
            logits = logits + self.copy_weight * mass
        members = torch.log_softmax(logits, dim=-1)
        return torch.logsumexp(members, dim=0) - math.log(len(self)), (h, c)
