import numpy as np

from mjgoals.agent.goal_selector import GoalSelector, select_goal
from mjgoals.config import GoalSelectorConfig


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


def test_probabilities_agree_with_sampler():
    sel = GoalSelector(GoalSelectorConfig(temperature=0.05), 3)
    sel.discovered[:] = [True, False, True]
    xi = np.array([0.1, 0.9, 0.0])
    p = sel.probabilities(xi)
    assert p[1] == 0 and np.isclose(p.sum(), 1.0)
    assert np.isclose(p[0], 1 / (1 + np.exp(-0.1 / 0.05)))
