"""The similarity score of sec. 4.3.7 and the simulated trainers."""

from __future__ import annotations

import pytest

from ling.env import GRID5, Action
from ling.gltl.parser import parse
from ling.gltl.solve import Solution, solve
from ling_tools.similarity import similarity
from ling_tools.trainers import SimulatedTrainer


def sol(text: str) -> Solution:
    return solve(parse(text), GRID5)


def test_a_formula_is_fully_similar_to_itself() -> None:
    for text in ("F table", "!table U charger", "G F (table & F fridge)"):
        assert similarity(sol(text), sol(text), runs=5) == 1.0


def test_seed_examples() -> None:
    """Sec. 4.3.7's examples; docs/benchmarks.md (Similarity) compares them with the seed's."""
    assert similarity(sol("F charger"), sol("G fridge"), seed=3) == 0.0
    assert 0.3 < similarity(sol("F charger"), sol("F fridge"), seed=3) < 0.7
    assert similarity(sol("!table U charger"), sol("F charger"), seed=3) > 0.95


def test_similarity_is_seeded() -> None:
    a, b = sol("F chair"), sol("G !table")
    assert similarity(a, b, seed=7) == similarity(a, b, seed=7)


def test_ideal_trainer_judges_by_the_target_policy() -> None:
    trainer = SimulatedTrainer(sol("F charger"))
    trainer.start_episode((0, 0))
    good = trainer.react(Action.RIGHT, (1, 0))
    bad = trainer.react(Action.UP, (1, 1))
    assert good is not None and good.value == 1.0 and good.step == 0
    assert bad is not None and bad.value == -1.0 and bad.step == 1


def test_erring_trainer_flips_at_rate_theta() -> None:
    trainer = SimulatedTrainer(sol("G !chair"), theta=0.327, seed=1)
    wrong = total = 0
    for _ in range(200):
        trainer.start_episode((0, 4))
        for _ in range(10):
            feedback = trainer.react(Action.STAY, (0, 4))
            assert feedback is not None
            wrong += feedback.value < 0
            total += 1
    assert wrong / total == pytest.approx(0.327, abs=0.03)


def test_density_gives_silence_not_zero() -> None:
    trainer = SimulatedTrainer(sol("G !chair"), rho=0.5, seed=2)
    trainer.start_episode((0, 4))
    said = [trainer.react(Action.STAY, (0, 4)) for _ in range(2000)]
    silent = sum(f is None for f in said)
    assert silent / len(said) == pytest.approx(0.5, abs=0.05)
    assert all(f is None or f.value in (1.0, -1.0) for f in said)


def test_delay_speaks_about_earlier_actions() -> None:
    trainer = SimulatedTrainer(sol("F charger"), delay=2)
    trainer.start_episode((0, 4))
    said = [
        trainer.react(Action.RIGHT, (1, 4)),
        trainer.react(Action.UP, (1, 4)),
        trainer.react(Action.RIGHT, (2, 4)),
    ]
    assert said[0] is None and said[1] is None
    assert said[2] is not None and said[2].step == 0 and said[2].value == 1.0


def test_episode_end_and_finish_after_perfect_episodes() -> None:
    trainer = SimulatedTrainer(sol("F table"), perfect_to_finish=2)
    for episode in range(2):
        assert not trainer.wants_finish, episode
        trainer.start_episode((1, 1))
        trainer.react(Action.UP, (1, 2))
        assert not trainer.episode_ended
        trainer.react(Action.UP, (1, 3))
        assert trainer.episode_ended
        trainer.end_episode()
    assert trainer.wants_finish
    trainer.start_episode((1, 1))
    trainer.react(Action.DOWN, (1, 0))
    trainer.end_episode()
    assert not trainer.wants_finish


def test_bad_trainer_parameters() -> None:
    with pytest.raises(ValueError):
        SimulatedTrainer(sol("F table"), theta=1.5)
