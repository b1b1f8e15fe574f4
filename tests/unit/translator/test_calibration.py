"""Calibrated confidence: the softmax, the temperature fit, the error measured, the data."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ling.gltl.formula import propositions
from ling.gltl.parser import parse
from translator.calibration import (
    TEMPERATURES,
    Outcome,
    confidences,
    development_set,
    expected_calibration_error,
    fit_temperature,
    reliability,
)

NATURAL = Path(__file__).resolve().parents[3] / "bench" / "data" / "natural_commands.jsonl"


def test_confidences_are_a_softmax_flattened_by_the_temperature() -> None:
    sure = confidences([-0.1, -2.0, -5.0], 1.0)
    assert math.isclose(sum(sure), 1.0) and sure == sorted(sure, reverse=True)
    warm = confidences([-0.1, -2.0, -5.0], 3.0)
    assert warm[0] < sure[0] and math.isclose(sum(warm), 1.0)
    assert confidences([-1.0], 0.5) == [1.0] and confidences([], 1.0) == []


def test_an_overconfident_beam_is_fitted_a_temperature_above_one() -> None:
    # the first reading scores far above the second, yet is right only half of the time
    outcomes = [Outcome((-0.01, -3.0), (i % 2 == 0, i % 2 == 1)) for i in range(40)]
    temperature = fit_temperature(outcomes)
    assert temperature > 1 and temperature in TEMPERATURES
    assert abs(outcomes[0].top(temperature)[0] - 0.5) < 0.1


def test_reliability_bins_and_the_expected_error() -> None:
    answers = [(0.95, True)] * 9 + [(0.95, False)] + [(0.55, True)] * 2 + [(0.55, False)] * 8
    bins = reliability(answers)
    assert [(b.low, b.n) for b in bins] == [(0.5, 10), (0.9, 10)]
    assert [round(b.accuracy, 2) for b in bins] == [0.2, 0.9]
    assert math.isclose(expected_calibration_error(answers), (0.05 + 0.35) / 2)
    assert reliability([(1.0, True)])[0].low == 0.9  # a certain answer is in the last bin


def test_the_development_set_is_apart_from_the_evaluation_set() -> None:
    dev = development_set()
    assert len(dev) >= 150
    commands = {json.loads(line)["command"].lower() for line in NATURAL.read_text().splitlines()}
    assert not [c for c, _, _ in dev if c.lower() in commands]


def test_every_development_formula_is_over_its_environments_places() -> None:
    for command, formula, places in development_set():
        assert propositions(parse(formula)) <= set(places), command
