"""Calibrated confidence: a candidate said to be right 80% of the time is right 80% of the time.

A beam's scores are the log-probabilities of whole formulas; they rank well but say little of
how likely the first is right. A candidate's confidence is the softmax of the beam's scores at
a temperature T (of two hypotheses that are one formula in normal form, the likelier stands
for it: rare, the targets are in normal form), and T is the model's:
fitted after training on the development set (``data/dev_commands.jsonl``, commands written by
hand apart from the generator and from the evaluation set of bench/data) as the T whose top-1
confidences have the smallest Brier score, and kept in the checkpoint's meta data
(``temperature``; 1 for a model that was never fitted). How well it holds on commands it was
not fitted on: expected calibration error over ten equal bins and the reliability table, on
the evaluation set (bench/natural_commands.py).

    python -m translator.calibration [--checkpoint var/translator/model.pt]
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from ling.env import environment
from ling.gltl.formula import normal_form, to_infix
from ling.gltl.parser import parse

if TYPE_CHECKING:
    from translator.engine import Translator

#: Temperatures tried: 0.1 to 10, evenly on a log scale.
TEMPERATURES = [10 ** (i / 20 - 1) for i in range(41)]
BINS = 10


def confidences(log_probabilities: Sequence[float], temperature: float) -> list[float]:
    """The softmax of ``log_probabilities / temperature``."""
    if not log_probabilities:
        return []
    scaled = [lp / temperature for lp in log_probabilities]
    top = max(scaled)
    weights = [math.exp(s - top) for s in scaled]
    total = sum(weights)
    return [w / total for w in weights]


@dataclass(frozen=True)
class Outcome:
    """One command's beam: its hypotheses' scores, and which of them was meant (None if none)."""

    log_probabilities: tuple[float, ...]
    right: tuple[bool, ...]

    def top(self, temperature: float) -> tuple[float, bool]:
        """The confidence in the first candidate, and whether it is right."""
        return confidences(self.log_probabilities, temperature)[0], self.right[0]


def brier(outcomes: Sequence[Outcome], temperature: float) -> float:
    return sum((c - r) ** 2 for c, r in (o.top(temperature) for o in outcomes)) / len(outcomes)


def fit_temperature(outcomes: Sequence[Outcome]) -> float:
    """The temperature of TEMPERATURES with the smallest Brier score of top-1 confidences."""
    return min(TEMPERATURES, key=lambda t: brier(outcomes, t))


@dataclass(frozen=True)
class Bin:
    low: float
    high: float
    n: int
    confidence: float  # mean confidence of its answers
    accuracy: float  # share of them right


def reliability(answers: Sequence[tuple[float, bool]], bins: int = BINS) -> list[Bin]:
    """Answers (confidence, right) in ``bins`` equal bins of confidence; the empty left out."""
    found = []
    for i in range(bins):
        low, high = i / bins, (i + 1) / bins
        inside = [(c, r) for c, r in answers if low <= c < high or (i == bins - 1 and c == 1.0)]
        if inside:
            confidence = sum(c for c, _ in inside) / len(inside)
            accuracy = sum(r for _, r in inside) / len(inside)
            found.append(Bin(low, high, len(inside), confidence, accuracy))
    return found


def expected_calibration_error(answers: Sequence[tuple[float, bool]], bins: int = BINS) -> float:
    """The mean gap of confidence and accuracy over the bins, weighted by their answers."""
    return sum(b.n * abs(b.confidence - b.accuracy) for b in reliability(answers, bins)) / len(
        answers
    )


def development_set() -> list[tuple[str, str, list[str]]]:
    """(command, canonical formula, the environment's places) of each carried-out command of
    the development set (``data/dev_commands.jsonl``)."""
    text = resources.files("translator").joinpath("data/dev_commands.jsonl").read_text()
    items = []
    for line in text.splitlines():
        if line.strip() and "formula" in (item := json.loads(line)):
            formula = to_infix(normal_form(parse(item["formula"])))
            items.append((item["command"], formula, sorted(environment(item["env"]).propositions)))
    return items


def outcomes(translator: Translator, items: Sequence[tuple[str, str, list[str]]]) -> list[Outcome]:
    """Each command's beam, as the service decodes it."""
    from translator.engine import CALIBRATED_K, beam_width

    found = []
    for command, formula, places in items:
        candidates = translator.readings(command, places, beam_width(CALIBRATED_K))
        if candidates:
            found.append(
                Outcome(
                    tuple(c.log_probability for c in candidates),
                    tuple(c.text == formula for c in candidates),
                )
            )
    return found


def calibrate(translator: Translator) -> tuple[float, float, float]:
    """Fit the temperature on the development set and set it in ``translator.meta``; the
    temperature, and the development set's ECE before (T = 1) and after."""
    seen = outcomes(translator, development_set())
    temperature = fit_temperature(seen)
    translator.meta["temperature"] = temperature
    before = expected_calibration_error([o.top(1.0) for o in seen])
    after = expected_calibration_error([o.top(temperature) for o in seen])
    return temperature, before, after


def main() -> None:
    from translator.bootstrap import DEFAULT_CHECKPOINT
    from translator.engine import Translator

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    args = parser.parse_args()
    translator = Translator.load(args.checkpoint)
    temperature, before, after = calibrate(translator)
    translator.save(args.checkpoint)
    print(
        f"temperature {temperature:.3f}: development set ECE {before:.3f} at T = 1, "
        f"{after:.3f} now; saved {args.checkpoint}"
    )


if __name__ == "__main__":
    main()
