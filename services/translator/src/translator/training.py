"""Training the translator: from scratch on the corpus, or fine-tuning with replay.

Teacher forcing with cross-entropy (label-smoothed), Adam, gradient clipping; fixed seeds. A
new model is an ensemble of members trained from different seeds in parallel processes, one
per core (``ensemble.py`` averages them). Progress goes to a callback (the command line prints
it). A checkpoint holds every member's weights, both vocabularies and the model configuration,
and loads with ``weights_only=True``.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import random
import secrets
import tempfile
import threading
import time
import traceback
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

#: Members of a new model's ensemble (``train_ensemble``): two, one per core of the target
#: machine (docs/translator.md: what more would add).
MEMBERS = 2
#: Label smoothing of new models (``fit``).
LABEL_SMOOTHING = 0.1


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
    # Pairs sorted by source length (in buckets of 3 tokens) and, within a bucket, by target
    # length, cut into batches taken in random order: commands run from 2 to 75 words, and
    # sorted by target alone they were padded to three times their mean (an epoch took 1.36
    # times as long).
    # The model learns counting and list formulas as the macros (``macros.py``) its vocabulary
    # has (checkpoints from before them, or with the one-token-per-count #ge3 kind, have none).
    macros = tuple(m for m in MACROS if m in target.ids)
    atoms = (*PLACEHOLDERS, "true", "false")
    order = [(p.source, compress(p.target, atoms, macros)) for p in pairs]
    rng.shuffle(order)
    order.sort(key=lambda p: (len(p[0]) // 3, len(p[1])))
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
    label_smoothing: float = 0.0,
) -> float:
    """Train in place; returns the last epoch's mean loss. ``decay``: the learning rate falls
    along a cosine to a twentieth of ``lr`` over the epochs (otherwise it stays).
    ``label_smoothing`` moves that share of each target's probability onto the other tokens,
    so that the small corpus's one phrasing per formula is not learnt with full certainty."""
    torch.manual_seed(seed)
    rng = random.Random(seed)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    steps = epochs * -(-len(pairs) // batch_size)
    schedule = (
        torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=steps, eta_min=lr / 20)
        if decay
        else None
    )
    loss_fn = nn.CrossEntropyLoss(ignore_index=target.id(PAD), label_smoothing=label_smoothing)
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
    label_smoothing: float = LABEL_SMOOTHING,
    batch_size: int = 48,
    **config: Any,
) -> tuple[Seq2Seq, Vocabulary, Vocabulary]:
    """A new model (with the copy unless ``copy=False``), trained with the cosine decay."""
    source, target = vocabularies(pairs)
    config.setdefault("copy", True)
    torch.manual_seed(seed)  # the initial weights too, not only the batches, follow the seed
    model = Seq2Seq(ModelConfig(len(source), len(target), **config))
    model.link(source, target)
    fit(
        model,
        pairs,
        source,
        target,
        epochs,
        seed,
        lr=lr,
        batch_size=batch_size,
        progress=progress,
        decay=decay,
        label_smoothing=label_smoothing,
    )
    return model, source, target


def cores() -> int:
    """The cores this process may run on (all of the machine's where the system cannot say)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def train_ensemble(
    pairs: Sequence[Pair],
    members: int = MEMBERS,
    epochs: int = 30,
    seed: int = 0,
    progress: Progress | None = None,
    **options: Any,
) -> tuple[list[Seq2Seq], Vocabulary, Vocabulary]:
    """``members`` models trained as ``train`` does, with seeds ``seed``, ``seed + 1``, ...,
    shared among one process per core (one torch thread each: two members on two cores take
    the time of one, four the time of two); with ``members=1``, in this process. Progress lines
    name their member. A member that fails or a process that dies fails the whole; the
    processes stop when this one dies."""
    if members < 1:
        raise ValueError(f"an ensemble needs at least one member, not {members}")
    if members == 1:
        model, source, target = train(pairs, epochs, seed, progress, **options)
        return [model], source, target
    context = multiprocessing.get_context("spawn")  # torch state must not be forked
    messages: multiprocessing.Queue[tuple[str, int, str]] = context.Queue()
    trained: dict[int, Path] = {}
    report = progress is not None
    processes = min(members, cores())
    with tempfile.TemporaryDirectory(prefix="translator-train-") as folder:
        workers = [
            context.Process(
                target=_train_members,
                args=(
                    messages,
                    list(range(first, members, processes)),
                    Path(folder),
                    list(pairs),
                    epochs,
                    seed,
                    report,
                    options,
                ),
                name=f"translator-train-{first + 1}",
                daemon=True,
            )
            for first in range(processes)
        ]
        try:
            for worker in workers:
                worker.start()
            while len(trained) < members:
                try:
                    kind, member, body = messages.get(timeout=1.0)
                except queue.Empty:
                    for worker in workers:
                        if worker.exitcode not in (None, 0):
                            raise RuntimeError(  # killed, say by the out-of-memory killer
                                f"{worker.name} died with exit code {worker.exitcode}"
                            ) from None
                    continue
                if kind == "progress" and progress is not None:
                    progress(f"member {member + 1}/{members}: {body}")
                elif kind == "failed":
                    raise RuntimeError(f"training member {member + 1} failed:\n{body}")
                elif kind == "done":
                    trained[member] = Path(body)
            models = []
            for member in range(members):
                (model,), source, target, _ = load(trained[member])
                models.append(model)
        finally:
            for worker in workers:
                if worker.is_alive():
                    worker.terminate()
                if worker.pid is not None:
                    worker.join(timeout=5)
    return models, source, target


def _train_members(
    messages: multiprocessing.Queue[tuple[str, int, str]],
    members: list[int],
    folder: Path,
    pairs: list[Pair],
    epochs: int,
    seed: int,
    report: bool,
    options: dict[str, Any],
) -> None:
    """Ensemble members one after another, in a child process: each checkpoint goes to a file
    in ``folder`` (only the path crosses the queue), or the traceback if training failed. It
    exits if its parent dies (a SIGKILL leaves no one to stop it)."""

    def orphaned() -> None:
        parent = multiprocessing.parent_process()
        if parent is not None:
            parent.join()  # returns when the parent's end of the process sentinel closes
            os._exit(1)

    threading.Thread(target=orphaned, name="watch-parent", daemon=True).start()
    torch.set_num_threads(1)
    for member in members:

        def progress(line: str, member: int = member) -> None:
            messages.put(("progress", member, line))

        try:
            model, source, target = train(
                pairs, epochs, seed + member, progress if report else None, **options
            )
            out = folder / f"member-{member + 1}.pt"
            save(out, [model], source, target, {})
            messages.put(("done", member, str(out)))
        except Exception:
            messages.put(("failed", member, traceback.format_exc()))
            return


def save(
    path: Path,
    models: Sequence[Seq2Seq],
    source: Vocabulary,
    target: Vocabulary,
    meta: dict[str, Any],
) -> None:
    """Write atomically: a reader never sees half a checkpoint. The half-written file is this
    writer's own (``<name>.<random>.partial``), so writers sharing a folder never write into one
    another's. All members share one configuration and the vocabularies."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.name}.{secrets.token_hex(6)}.partial")  # mode by umask
    try:
        torch.save(
            {
                "config": models[0].config.to_dict(),
                "states": [model.state_dict() for model in models],
                "source": source.tokens,
                "target": target.tokens,
                "meta": meta,
            },
            partial,
        )
        partial.replace(path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def load(path: Path) -> tuple[list[Seq2Seq], Vocabulary, Vocabulary, dict[str, Any]]:
    """The members, the vocabularies and the meta data; a checkpoint from before ensembles
    holds one ``state``."""
    data = torch.load(path, weights_only=True)
    config = ModelConfig(**data["config"])
    models = []
    for state in data.get("states") or [data["state"]]:
        model = Seq2Seq(config)
        model.load_state_dict(state)
        models.append(model.eval())
    return models, Vocabulary(data["source"]), Vocabulary(data["target"]), dict(data["meta"])
