import numpy as np

from mjgoals.agent.goal_selector import select_goal
from mjgoals.agent.state import SELECT_SOFTMAX, SELECT_UNIFORM


def test_softmax_frequencies_match_eq7():
    xi = np.array([0.0, 0.01, 0.02, 0.5])
    disc = np.array([True, True, True, False])
    rng = np.random.default_rng(0)
    counts = np.zeros(4)
    for _ in range(50000):
        counts[select_goal(xi, disc, True, 0.01, rng.random())] += 1
    p = np.exp(xi[:3] / 0.01)
    p /= p.sum()
    assert counts[3] == 0  # undiscovered goals are never selected
    assert np.allclose(counts[:3] / counts.sum(), p, atol=0.01)


def test_selection_over_all_goals_and_empty_mask():
    xi = np.zeros(5)
    disc = np.zeros(5, bool)
    assert select_goal(xi, disc, True, 0.01, 0.3) == -1
    assert select_goal(xi, disc, False, 0.01, 0.3) == 1  # uniform: 0.3 falls in bin 1


def test_uniform_rule_frequencies_over_eligible_goals():
    xi = np.array([0.0, 0.5, 0.02, 0.9, 0.1])  # xi must not matter
    disc = np.array([True, False, True, True, False])
    rng = np.random.default_rng(1)
    counts = np.zeros(5)
    for _ in range(30000):
        counts[select_goal(xi, disc, True, 0.01, rng.random(), SELECT_UNIFORM)] += 1
    assert counts[1] == 0 and counts[4] == 0
    assert np.allclose(counts[[0, 2, 3]] / counts.sum(), 1 / 3, atol=0.01)


def test_uniform_rule_index_is_floor_of_coin_times_count():
    xi = np.zeros(6)
    disc = np.array([False, True, False, True, True, False])
    for coin, want in ((0.0, 1), (0.33, 1), (0.34, 3), (0.66, 3), (0.67, 4), (0.999999, 4)):
        assert select_goal(xi, disc, True, 0.01, coin, SELECT_UNIFORM) == want
    assert select_goal(xi, np.zeros(6, bool), True, 0.01, 0.5, SELECT_UNIFORM) == -1
    assert select_goal(xi, np.zeros(6, bool), False, 0.01, 0.5, SELECT_UNIFORM) == 3


def test_softmax_is_the_default_rule():
    xi = np.array([0.0, 0.3, 0.1])
    disc = np.ones(3, bool)
    for coin in np.linspace(0.0, 0.999, 37):
        assert select_goal(xi, disc, True, 0.05, coin) == select_goal(
            xi, disc, True, 0.05, coin, SELECT_SOFTMAX
        )
