"""The ensemble's decoder steps as one computation: every member's weights stacked.

A decoder step is a dozen small matrix products; on a CPU each costs more in dispatch than in
arithmetic, so members stepped one after another cost a member's time each. Stacked on a
leading member axis, the same products are batched (``torch.baddbmm``) and M members take
little more than the time of one: the ensemble can grow without slowing translation. The
arithmetic is the members' own (``Decoder.step``; a test holds the two to each other). For
inference only: training and fine-tuning work on the members, and an ``Ensemble`` is built
again from the models it serves.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from translator.model import Seq2Seq


class Ensemble:
    """Members of one configuration (one checkpoint's), decoded together: a token's score is
    the mean of the members' log-probabilities (a product of experts), so a formula ranks
    high only where every member finds it likely."""

    def __init__(self, models: Sequence[Seq2Seq]) -> None:
        if not models:
            raise ValueError("an ensemble needs at least one member")
        self.models = [model.eval() for model in models]
        decoders = [model.decoder for model in self.models]

        def stacked(weights: Sequence[torch.Tensor]) -> torch.Tensor:
            return torch.stack([w.detach() for w in weights])

        self.embed = stacked([d.embed.weight for d in decoders])  # (M, V, E)
        attention = [d.attention for d in decoders]
        self.w_query = stacked([a.w_query.weight.T for a in attention])  # (M, H, H)
        self.b_query = stacked([a.w_query.bias for a in attention]).unsqueeze(1)  # (M, 1, H)
        self.v = stacked([a.v.weight.T for a in attention])  # (M, H, 1)
        # LSTMCell: gates (i, f, g, o) = [x, h] W + b, its input and hidden weights joined
        self.w_cell = stacked(
            [torch.cat((d.cell.weight_ih, d.cell.weight_hh), dim=1).T for d in decoders]
        )  # (M, E + 2H, 4H)
        self.b_cell = stacked([d.cell.bias_ih + d.cell.bias_hh for d in decoders]).unsqueeze(1)
        self.w_out = stacked([d.out.weight.T for d in decoders])  # (M, 2H, V)
        self.b_out = stacked([d.out.bias for d in decoders]).unsqueeze(1)  # (M, 1, V)
        copy = [d.copy_weight for d in decoders if d.copy_weight is not None]
        self.copy_weight = stacked(copy).view(-1, 1, 1) if len(copy) == len(decoders) else None

    def __len__(self) -> int:
        return len(self.models)

    @torch.no_grad()
    def encode(
        self, source: torch.Tensor, lengths: torch.Tensor
    ) -> tuple[
        torch.Tensor,
        torch.Tensor,
        torch.Tensor,
        torch.Tensor | None,
        tuple[torch.Tensor, torch.Tensor],
    ]:
        """source (B, S), lengths (B,) -> states (M, B, S, H), keys (M, B, S, H), mask (B, S),
        copies (B, S) or None, initial decoder state (h, c) each (M, B, H)."""
        encoded = [model.encode(source, lengths) for model in self.models]
        states = torch.stack([e[0] for e in encoded])
        keys = torch.stack([e[1] for e in encoded])
        h = torch.stack([e[3][0] for e in encoded])
        c = torch.stack([e[3][1] for e in encoded])
        copies = self.models[0].copies(source) if self.copy_weight is not None else None
        return states, keys, encoded[0][2], copies, (h, c)

    @torch.no_grad()
    def step(
        self,
        token: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor],
        states: torch.Tensor,
        keys: torch.Tensor,
        mask: torch.Tensor,
        copies: torch.Tensor | None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """token (B,), state (h, c) each (M, B, H), states/keys (M, B, S, H), mask (B, S),
        copies (B, S) -> log-probabilities (B, V), the members' mean, and the new state."""
        h, c = state
        query = torch.baddbmm(self.b_query, h, self.w_query)  # (M, B, H)
        scores = torch.matmul(torch.tanh(keys + query.unsqueeze(2)), self.v.unsqueeze(1))
        scores = scores.squeeze(-1).masked_fill(~mask, float("-inf"))  # (M, B, S)
        weights = torch.softmax(scores, dim=-1)
        context = torch.matmul(weights.unsqueeze(2), states).squeeze(2)  # (M, B, H)
        inputs = torch.cat((self.embed[:, token], context, h), dim=-1)
        i, f, g, o = torch.baddbmm(self.b_cell, inputs, self.w_cell).chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        logits = torch.baddbmm(self.b_out, torch.cat((h, context), dim=-1), self.w_out)
        if copies is not None and self.copy_weight is not None:
            index = copies.expand(len(self), -1, -1)
            mass = torch.zeros_like(logits).scatter_add(2, index, weights)
            mass[..., 0] = 0.0  # positions naming no target token
            logits = logits + self.copy_weight * mass
        return torch.log_softmax(logits, dim=-1).mean(dim=0), (h, c)
