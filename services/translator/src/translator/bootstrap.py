"""Train the bootstrap model on the whole corpus and save the checkpoint (``make model``).

    python -m translator.bootstrap [--out var/translator/model.pt] [--epochs 50] [--members 2]

The members of the ensemble train in parallel processes, one per core; progress is printed
per epoch and member. Then the confidence's temperature is fitted on the development set
(``calibration.py``). On 2 CPU cores it takes about four minutes. The checkpoint holds every
member's weights, both vocabularies and the configuration; the service loads it at start.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from translator.calibration import calibrate
from translator.corpus import corpus
from translator.engine import Translator
from translator.training import MEMBERS, Progress, train_ensemble

DEFAULT_CHECKPOINT = Path("var/translator/model.pt")
EPOCHS = 50


def bootstrap(
    out: Path,
    epochs: int = EPOCHS,
    seed: int = 0,
    progress: Progress | None = print,
    members: int = MEMBERS,
) -> Path:
    """Train and save; ``progress`` gets a line per epoch and member, and the summary."""
    # One thread: the matrices are small, and a second thread only contends with the rest of
    # the machine (docs/benchmarks.md, Translator).
    torch.set_num_threads(1)
    pairs = corpus()
    started = time.perf_counter()
    models, source, target = train_ensemble(
        pairs, members, epochs=epochs, seed=seed, progress=progress
    )
    meta = {"version": 1, "pairs": len(pairs), "epochs": epochs, "seed": seed, "members": members}
    translator = Translator(models, source, target, meta)
    temperature, before, after = calibrate(translator)
    translator.save(out)
    if progress is not None:
        progress(
            f"trained {members} member(s) on {len(pairs)} pairs, "
            f"{translator.parameters:,} parameters, {time.perf_counter() - started:.0f} s; "
            f"temperature {temperature:.2f} (development set ECE {before:.3f} -> {after:.3f}); "
            f"saved {out}"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument("--epochs", type=int, default=EPOCHS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--members",
        type=int,
        default=MEMBERS,
        help=f"models in the ensemble, trained in one process per core (default {MEMBERS})",
    )
    args = parser.parse_args()
    bootstrap(args.out, args.epochs, args.seed, members=args.members)


if __name__ == "__main__":
    main()
