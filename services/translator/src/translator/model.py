"""The Seq2Seq translator of sec. 5.3-5.4: BiLSTM encoder, LSTM decoder, Bahdanau attention.

Shapes: B batch, S source length, T target length, E embedding size, H decoder hidden size
(the encoder's two directions have H / 2 each, so their concatenation is H wide).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
SPECIALS = (PAD, BOS, EOS, UNK)


@dataclass(frozen=True)
class ModelConfig:
    source_vocab: int
    target_vocab: int
    embedding: int = 128
    hidden: int = 256
    dropout: float = 0.1
    copy: bool = False  # placeholders' logits get the attention on their mentions

    def to_dict(self) -> dict[str, float | bool]:
        return asdict(self)


class Vocabulary:
    """Tokens and their ids; the four specials come first."""

    def __init__(self, tokens: list[str]) -> None:
        self.tokens = list(SPECIALS) + [t for t in tokens if t not in SPECIALS]
        self.ids = {t: i for i, t in enumerate(self.tokens)}

    def __len__(self) -> int:
        return len(self.tokens)

    def encode(self, tokens: tuple[str, ...] | list[str]) -> list[int]:
        unk = self.ids[UNK]
        return [self.ids.get(t, unk) for t in tokens]

    def id(self, token: str) -> int:
        return self.ids[token]


class Encoder(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.embed = nn.Embedding(config.source_vocab, config.embedding, padding_idx=0)
        self.rnn = nn.LSTM(
            config.embedding, config.hidden // 2, batch_first=True, bidirectional=True
        )
        self.dropout = nn.Dropout(config.dropout)

    def forward(
        self, source: torch.Tensor, lengths: torch.Tensor
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """source (B, S) ids, lengths (B,) -> states (B, S, H), (h, c) each (1, B, H)."""
        embedded = self.dropout(self.embed(source))
        if bool((lengths == source.shape[1]).all()):  # no padding (one command): no packing
            states, (h, c) = self.rnn(embedded)
        else:
            packed = nn.utils.rnn.pack_padded_sequence(
                embedded, lengths.cpu(), batch_first=True, enforce_sorted=False
            )
            out, (h, c) = self.rnn(packed)
            states, _ = nn.utils.rnn.pad_packed_sequence(
                out, batch_first=True, total_length=source.shape[1]
            )
        # join the two directions' final states: (2, B, H/2) -> (1, B, H)
        h = torch.cat((h[0], h[1]), dim=-1).unsqueeze(0)
        c = torch.cat((c[0], c[1]), dim=-1).unsqueeze(0)
        return states, (h, c)


class Attention(nn.Module):
    """Bahdanau (additive) attention: score = v . tanh(W_s s + W_h h)."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.w_states = nn.Linear(hidden, hidden, bias=False)
        self.w_query = nn.Linear(hidden, hidden)
        self.v = nn.Linear(hidden, 1, bias=False)

    def forward(
        self, query: torch.Tensor, states: torch.Tensor, keys: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """query (B, H), states (B, S, H), keys = w_states(states) (B, S, H), mask (B, S) bool
        -> context (B, H), weights (B, S)."""
        scores = self.v(torch.tanh(keys + self.w_query(query).unsqueeze(1))).squeeze(-1)
        scores = scores.masked_fill(~mask, float("-inf"))
        weights = torch.softmax(scores, dim=-1)  # (B, S)
        return torch.bmm(weights.unsqueeze(1), states).squeeze(1), weights


class Decoder(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.embed = nn.Embedding(config.target_vocab, config.embedding, padding_idx=0)
        self.attention = Attention(config.hidden)
        self.cell = nn.LSTMCell(config.embedding + config.hidden, config.hidden)
        self.out = nn.Linear(2 * config.hidden, config.target_vocab)
        self.dropout = nn.Dropout(config.dropout)
        self.copy_weight = nn.Parameter(torch.tensor(1.0)) if config.copy else None

    def step(
        self,
        token: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor],
        states: torch.Tensor,
        keys: torch.Tensor,
        mask: torch.Tensor,
        copies: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """token (B,) ids, state (h, c) each (B, H), states/keys (B, S, H), mask (B, S),
        copies (B, S) the target id each source position names (0: none) -> logits (B, V),
        new state. With copies, a placeholder's logit rises with the attention on its
        mentions (a soft copy: "avoid p1" attends to p1 as it writes the p1 of G ! p1)."""
        h, c = state
        context, weights = self.attention(h, states, keys, mask)
        h, c = self.cell(torch.cat((self.dropout(self.embed(token)), context), dim=-1), (h, c))
        logits = self.out(self.dropout(torch.cat((h, context), dim=-1)))
        if copies is not None and self.copy_weight is not None:
            mass = torch.zeros_like(logits).scatter_add(1, copies, weights)
            mass[:, 0] = 0.0  # positions naming no target token
            logits = logits + self.copy_weight * mass
        return logits, (h, c)


class Seq2Seq(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = Encoder(config)
        self.decoder = Decoder(config)
        # source id -> the target id of the same placeholder (0 for other words); checkpoints
        # from before the copy have none
        self.copy_map: torch.Tensor | None
        if config.copy:
            self.register_buffer("copy_map", torch.zeros(config.source_vocab, dtype=torch.long))
        else:
            self.copy_map = None

    def link(self, source: Vocabulary, target: Vocabulary) -> None:
        """Tell the copy which source tokens are also target tokens: the placeholders, and the
        digits that are counting macros' counts."""
        if self.copy_map is None:
            return
        for token, i in source.ids.items():
            if token in target.ids and token not in SPECIALS:
                self.copy_map[i] = target.ids[token]

    def copies(self, source: torch.Tensor) -> torch.Tensor | None:
        """source (B, S) ids -> (B, S) target ids of the placeholders, if the model copies."""
        return None if self.copy_map is None else self.copy_map[source]

    def encode(
        self, source: torch.Tensor, lengths: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """source (B, S), lengths (B,) -> states (B, S, H), keys (B, S, H), mask (B, S),
        initial decoder state (h, c) each (B, H)."""
        states, (h, c) = self.encoder(source, lengths)
        keys = self.decoder.attention.w_states(states)
        mask = torch.arange(source.shape[1]).unsqueeze(0) < lengths.unsqueeze(1)
        return states, keys, mask, (h[0], c[0])

    def forward(
        self, source: torch.Tensor, lengths: torch.Tensor, target_in: torch.Tensor
    ) -> torch.Tensor:
        """Teacher forcing. source (B, S), lengths (B,), target_in (B, T) starting with BOS
        -> logits (B, T, V)."""
        states, keys, mask, state = self.encode(source, lengths)
        copies = self.copies(source)
        outputs = []
        for t in range(target_in.shape[1]):
            logits, state = self.decoder.step(target_in[:, t], state, states, keys, mask, copies)
            outputs.append(logits)
        return torch.stack(outputs, dim=1)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
