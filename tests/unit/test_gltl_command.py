"""``ling gltl``: the GLTL core from the tooling's command line."""

from __future__ import annotations

import pytest

from ling_tools.cli import main


def test_solve_shows_the_spec_states_and_follows_the_policy(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["gltl", "solve", "living_room", "F (window & F fridge)", "--start", "3,0"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("F (window & F fridge) in living_room:")
    assert "optimal actions on arriving at each cell" in out
    assert "from (3, 0): P(accept) = " in out


def test_hypotheses_lists_the_first_round(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gltl", "hypotheses", "grid5"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) > 50 and "F charger" in lines


def test_a_bad_formula_exits_2_with_the_reason(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gltl", "solve", "living_room", "F ("]) == 2
    assert capsys.readouterr().err.startswith("ling gltl: ")
