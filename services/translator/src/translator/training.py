"""Training the translator: from scratch on the corpus, or fine-tuning with replay.

Teacher forcing with cross-entropy, Adam, gradient clipping; fixed seeds. Progress goes to a
callback (the command line prints it). A checkpoint holds the weights, both vocabularies and
the model configuration, and loads with ``weights_only=True``.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from translator.corpus import Pair
from translator.decode import ARITY
from translator.lifting import PLACEHOLDERS
from translator.macros import MACROS, compress, normalise_numbers
from translator.model import BOS, EOS, PAD, ModelConfig, Seq2Seq, Vocabulary

Progress = Callable[[str], None]


def source_ids(source: Vocabulary, tokens: Sequence[str]) -> list[int]:
    """What the encoder reads: the lifted tokens with number words as digits, so that
    "twice", "two times" and "2 times" read alike (``macros.normalise_numbers``)."""
    return source.encode(normalise_numbers(tokens))


def vocabularies(pairs: Sequence[Pair]) -> tuple[Vocabulary, Vocabulary]:
    words = {t for p in pairs for t in normalise_numbers(p.source)}
    source = sorted(words | set(PLACEHOLDERS))
    target = [*ARITY, *MACROS, *PLACEHOLDERS, "true", "false"]
    return Vocabulary(source), Vocabulary(target)


def batches(
    pairs: Sequence[Pair], source: Vocabulary, target: Vocabulary, size: int, rng: random.Random
) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]]:
    # Batches of similar target length (a few formulas are 100 tokens long, most under 20),
    # in random order: padding would otherwise multiply the decoder's steps.
    # The model learns counting formulas as macros (``macros.py``) if its vocabulary has them
    # (checkpoints from before the macros do not).
    short = all(m in target.ids for m in MACROS)
    atoms = (*PLACEHOLDERS, "true", "false")
    order = [(p.source, compress(p.target, atoms) if short else p.target) for p in pairs]
    rng.shuffle(order)
    order.sort(key=lambda p: len(p[1]))
    chunks = [order[start : start + size] for start in range(0, len(order), size)]
    rng.shuffle(chunks)
    out = []
    for chunk in chunks:
        src = [source_ids(source, s) or [source.id(PAD)] for s, _ in chunk]
        tgt = [[target.id(BOS), *target.encode(t), target.id(EOS)] for _, t in chunk]
        s_len, t_len = max(map(len, src)), max(map(len, tgt))
        src_t = torch.zeros(len(chunk), s_len, dtype=torch.long)
        tgt_t = torch.zeros(len(chunk), t_len, dtype=torch.long)
        for i, (s, t) in enumerate(zip(src, tgt, strict=True)):
            src_t[i, : len(s)] = torch.tensor(s)
            tgt_t[i, : len(t)] = torch.tensor(t)
        lengths = torch.tensor([len(s) for s in src])
        out.append((src_t, lengths, tgt_t[:, :-1], tgt_t[:, 1:]))
    return out


def fit(
    model: Seq2Seq,
    pairs: Sequence[Pair],
    source: Vocabulary,
    target: Vocabulary,
    epochs: int,
    seed: int,
    lr: float = 3e-3,
    batch_size: int = 48,
    progress: Progress | None = None,
    decay: bool = False,
) -> float:
    """Train in place; returns the last epoch's mean loss. ``decay``: the learning rate falls
    along a cosine to a twentieth of ``lr`` over the epochs (otherwise it stays)."""
    torch.manual_seed(seed)
    rng = random.Random(seed)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    steps = epochs * -(-len(pairs) // batch_size)
    schedule = (
        torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=steps, eta_min=lr / 20)
        if decay
        else None
    )
    loss_fn = nn.CrossEntropyLoss(ignore_index=target.id(PAD))
    started, mean = time.perf_counter(), float("nan")
    for epoch in range(1, epochs + 1):
        model.train()
        total, count = 0.0, 0
        for src, lengths, tgt_in, tgt_out in batches(pairs, source, target, batch_size, rng):
            logits = model(src, lengths, tgt_in)
            loss = loss_fn(logits.reshape(-1, logits.shape[-1]), tgt_out.reshape(-1))
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            optimizer.step()
            if schedule is not None:
                schedule.step()
            total, count = total + loss.item() * len(src), count + len(src)
        mean = total / max(count, 1)
        if progress is not None:
            progress(
                f"epoch {epoch}/{epochs}: loss {mean:.4f} ({time.perf_counter() - started:.0f} s)"
            )
    return mean


def train(
    pairs: Sequence[Pair],
    epochs: int = 30,
    seed: int = 0,
    progress: Progress | None = None,
    lr: float = 3e-3,
    decay: bool = True,
    **config: Any,
) -> tuple[Seq2Seq, Vocabulary, Vocabulary]:
    """A new model (with the copy unless ``copy=False``), trained with the cosine decay."""
    source, target = vocabularies(pairs)
    config.setdefault("copy", True)
    torch.manual_seed(seed)  # the initial weights too, not only the batches, follow the seed
    model = Seq2Seq(ModelConfig(len(source), len(target), **config))
    model.link(source, target)
    fit(model, pairs, source, target, epochs, seed, lr=lr, progress=progress, decay=decay)
    return model, source, target


def save(
    path: Path, model: Seq2Seq, source: Vocabulary, target: Vocabulary, meta: dict[str, Any]
) -> None:
    """Write atomically: a reader never sees half a checkpoint."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(path.suffix + ".partial")
    torch.save(
        {
            "config": model.config.to_dict(),
            "state": model.state_dict(),
            "source": source.tokens,
            "target": target.tokens,
            "meta": meta,
        },
        partial,
    )
    partial.replace(path)


def load(path: Path) -> tuple[Seq2Seq, Vocabulary, Vocabulary, dict[str, Any]]:
    data = torch.load(path, weights_only=True)
    config = ModelConfig(**data["config"])
    model = Seq2Seq(config)
    model.load_state_dict(data["state"])
    model.eval()
    return model, Vocabulary(data["source"]), Vocabulary(data["target"]), dict(data["meta"])
