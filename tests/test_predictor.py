import numpy as np

from mjgoals.agent.predictor import predictor_update


def test_psi_and_xi_updates_eq19_eq20():
    psi, xi = np.zeros(3), np.zeros(3)
    predictor_update(psi, xi, 1, 1.0, 0.0, 0.35, 0.2)
    assert np.allclose(psi, [0, 0.35, 0]) and np.allclose(xi, [0, 0.2, 0])
    predictor_update(psi, xi, 1, 0.0, 0.35, 0.35, 0.2)  # failure: negative error
    assert np.isclose(psi[1], 0.35 - 0.35 * 0.35)
    assert np.isclose(xi[1], 0.2 * 0.8)  # decays toward [err]^+ = 0


def test_tau_xi_one_means_no_smoothing():
    psi, xi = np.zeros(2), np.array([0.7, 0.0])
    predictor_update(psi, xi, 0, 1.0, 0.25, 0.35, 1.0)
    assert np.isclose(xi[0], 0.75)


def test_psi_converges_to_success_probability():
    rng = np.random.default_rng(0)
    psi, xi = np.zeros(1), np.zeros(1)
    hist = []
    for _ in range(4000):
        m = float(rng.random() < 0.7)
        predictor_update(psi, xi, 0, m, psi[0], 0.05, 0.2)
        hist.append(psi[0])
    assert abs(np.mean(hist[1000:]) - 0.7) < 0.03
