"""COACH / real-time COACH (Alg. 1), TAMER and Q-learning."""

from __future__ import annotations

import numpy as np
import pytest

from learner.algorithms.coach import Coach
from learner.algorithms.qlearning import QLearning
from learner.algorithms.tabular import TabularLearner
from learner.algorithms.tamer import Tamer
from ling.env import CLIFF, GRID5, Action


def test_coach_update_is_the_policy_gradient_of_eq_3_4() -> None:
    coach = Coach(env=GRID5, alpha=0.1, beta=1.0, seed=0)
    coach.begin_episode((0, 0))
    coach.observe(Action.UP, (0, 1))
    coach.feedback(2.0)
    # uniform policy: grad log pi(s, UP) = e_UP - 1/5
    expected = 0.1 * 2.0 * (np.eye(5)[Action.UP] - 0.2)
    assert coach.row("theta", ((0, 0), ())) == pytest.approx(expected)


def test_coach_traces_decay_by_lambda() -> None:
    coach = Coach(env=GRID5, alpha=1.0, traces=(0.5,), seed=0)
    coach.begin_episode((0, 0))
    coach.observe(Action.UP, (0, 1))
    coach.observe(Action.UP, (0, 2))
    coach.feedback(1.0)
    grad = np.eye(5)[Action.UP] - 0.2
    assert coach.row("theta", ((0, 0), ())) == pytest.approx(0.5 * grad)
    assert coach.row("theta", ((0, 1), ())) == pytest.approx(grad)


def test_real_time_coach_delay_and_channels() -> None:
    coach = Coach(env=GRID5, alpha=1.0, traces=(0.0, 0.9), delay=1, seed=0)
    coach.begin_episode((0, 0))
    coach.observe(Action.UP, (0, 1))
    coach.observe(Action.RIGHT, (1, 1))  # with d = 1 the traces now hold the UP at (0, 0)
    coach.feedback_on(1, 1.0)
    assert coach.row("theta", ((0, 0), ()))[Action.UP] == pytest.approx(0.8)
    assert not coach.row("theta", ((0, 1), ())).any()


def test_q_learning_tells_silence_from_zero() -> None:
    q = QLearning(env=GRID5, seed=0)
    q.begin_episode((0, 0))
    q.row("q", ((0, 1), ()))[:] = 1.0
    q.observe(Action.UP, (0, 1))
    assert not q.row("q", ((0, 0), ())).any()  # silence: nothing learned
    q.feedback(0.0)  # a reward of 0: bootstraps from the next state
    assert q.row("q", ((0, 0), ()))[Action.UP] == pytest.approx(0.2 * 0.99)


def test_q_learning_does_not_bootstrap_past_a_terminal_cell() -> None:
    q = QLearning(env=CLIFF, seed=0)
    q.begin_episode((7, 1))
    q.row("q", ((7, 0), ()))[:] = 10.0
    q.observe(Action.DOWN, (7, 0))
    q.feedback(5.0)
    assert q.row("q", ((7, 1), ()))[Action.DOWN] == pytest.approx(1.0)


def test_q_learning_keeps_trying_what_a_sliver_of_advantage_put_behind() -> None:
    """Greedy from Q = 0, a first tiny reward for STAY would keep it there for good (ch. 3's
    improvement feedback then says 0 to every step); epsilon-greedy still tries the rest."""
    q = QLearning(env=CLIFF, epsilon=0.1, seed=0)
    q.begin_episode((0, 0))
    q.row("q", ((0, 0), ()))[Action.STAY] = 1e-4
    (policy,) = q.policy_matrix([((0, 0), ())])
    assert policy[Action.STAY] == pytest.approx(0.9 + 0.1 / 5)
    assert policy[Action.UP] == pytest.approx(0.1 / 5)
    greedy = QLearning(env=CLIFF, epsilon=0.0, seed=0)
    greedy.row("q", ((0, 0), ()))[Action.STAY] = 1e-4
    assert greedy.policy_matrix([((0, 0), ())])[0][Action.STAY] == 1.0


def test_tamer_is_epsilon_greedy_on_its_reward_model() -> None:
    tamer = Tamer(env=GRID5, epsilon=0.2, seed=0)
    tamer.begin_episode((2, 2))
    tamer.row("reward")[Action.LEFT] = 1.0
    picks = [tamer.choose() for _ in range(2000)]
    assert picks.count(Action.LEFT) / len(picks) == pytest.approx(0.8 + 0.2 / 5, abs=0.03)


def test_landmark_order_augments_the_state() -> None:
    coach = Coach(env=GRID5, landmarks=True, seed=0)
    coach.begin_episode((4, 1))
    coach.observe(Action.DOWN, (4, 0))  # the charger
    coach.observe(Action.UP, (4, 1))
    assert coach.state_key == ((4, 1), ("charger",))


@pytest.mark.parametrize("kind", [QLearning, Tamer, Coach])
def test_each_learns_to_walk_right_from_action_feedback(kind: type[TabularLearner]) -> None:
    learner = kind(env=GRID5, seed=1)
    for _ in range(300):
        learner.begin_episode((0, 2))
        for _ in range(6):
            action = learner.choose()
            learner.observe(action, GRID5.move(learner.cell, action))
            learner.feedback(1.0 if action == Action.RIGHT else -1.0)
    if isinstance(learner, Tamer):
        learner.epsilon = 0.0
    learner.begin_episode((0, 2))
    assert learner.choose() == Action.RIGHT
