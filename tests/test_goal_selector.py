import numpy as np

from mjgoals.agent.goal_selector import select_goal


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
