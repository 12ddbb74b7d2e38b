import numpy as np

from mjgoals.agent.motor_controller import (
    NOISE_COSINE,
    NOISE_LEAKY_TANH,
    ReservoirMemo,
    goal_input_weights,
    noise_step,
    readout,
    readout_learn,
    reservoir_step,
    reservoir_step_memo,
    reservoir_weights,
    update_target,
)


def test_reservoir_spectral_radius_condition_eq10():
    h, eps = 0.01, 1e-10
    W = reservoir_weights(120, 0.04, h, eps, np.random.default_rng(3))
    rho = np.max(np.abs(np.linalg.eigvals(h * W + (1 - h) * np.eye(120))))
    assert 1 - eps - 1e-9 < rho < 1.0
    assert np.isclose(rho, 1 - eps / 2, atol=1e-9)
    # mostly antisymmetric: 0.04 sym + 0.96 antisym
    sym = np.linalg.norm(W + W.T) / np.linalg.norm(W - W.T)
    assert sym < 0.1


def test_goal_input_drives_its_own_units():
    w = goal_input_weights(200, 25, 5.0, 5)
    assert w.shape == (200, 25)
    col = w[:, 7]
    assert np.allclose(col[28:32], -0.2) and np.allclose(col[128:132], 0.2)
    others = np.delete(col, list(range(28, 32)) + list(range(128, 132)))
    assert np.abs(others).max() < 1e-3


def test_reservoir_step_eq8_9():
    W = np.array([[0.0, 1.0], [-1.0, 0.0]])
    pot, a = np.array([0.5, -0.5]), np.array([0.2, 0.0])
    W_gr = np.array([[1.0, 1.0], [3.0, -2.0]])
    reservoir_step(np.ascontiguousarray(W.T), W_gr, 0, pot, a, 0.1, np.zeros(2))
    exp_pot = np.array([0.5, -0.5]) + 0.1 * (-np.array([0.5, -0.5]) + W @ [0.2, 0.0] + 1.0)
    assert np.allclose(pot, exp_pot)
    assert np.allclose(a, np.maximum(np.tanh(exp_pot), 0))
    # goal 1's row drives the units; goal -1 means no input
    pot2, a2 = np.array([0.5, -0.5]), np.array([0.2, 0.0])
    reservoir_step(np.ascontiguousarray(W.T), W_gr, 1, pot2, a2, 0.1, np.zeros(2))
    assert np.allclose(pot2, [0.5, -0.5] + 0.1 * (-np.array([0.5, -0.5]) + W @ [0.2, 0] + W_gr[1]))
    pot3, a3 = np.array([0.5, -0.5]), np.array([0.2, 0.0])
    reservoir_step(np.ascontiguousarray(W.T), W_gr, -1, pot3, a3, 0.1, np.zeros(2))
    assert np.allclose(pot3, [0.5, -0.5] + 0.1 * (-np.array([0.5, -0.5]) + W @ [0.2, 0]))


def test_readout_and_learning_rule_eq11_12():
    W_out = np.array([[0.5, -0.5], [-2.0, 0.0]])
    a = np.array([1.0, 0.5])
    z = np.zeros(2)
    readout(W_out, a, z, False)
    assert np.allclose(z, np.tanh(W_out @ a))
    zr = np.zeros(2)
    readout(W_out, a, zr, True)
    assert zr[1] == 0.0 and zr[0] > 0
    d = np.array([0.8, 0.1])
    W0 = W_out.copy()
    readout_learn(W_out, a, z, d, 4.0, False)
    assert np.allclose(W_out - W0, 4.0 * np.outer((d - z) * (1 - z**2), a))


def test_readout_learning_converges_to_target_posture():
    a = np.abs(np.random.default_rng(0).normal(size=50)) * 0.1
    W_out = np.zeros((6, 50))
    z = np.zeros(6)
    d = np.array([0.1, 0.5, 0.9, 0.3, 0.0, 0.7])
    for _ in range(500):
        readout(W_out, a, z, False)
        readout_learn(W_out, a, z, d, 4.0, False)
    readout(W_out, a, z, False)
    assert np.allclose(z, d, atol=1e-3)


def test_noise_generators():
    n = np.zeros(6)
    freqs = np.full(6, 0.5)
    peak = 0.0
    for t in range(400):
        noise_step(n, freqs, t, 50.0, NOISE_LEAKY_TANH)
        peak = max(peak, np.abs(n).max())
    assert 0.4 < peak < 0.5  # the code's generator saturates near 0.49
    noise_step(n, freqs, 0, 50.0, NOISE_COSINE)
    assert np.allclose(n, -1.0)  # eq. 13 at t = 0: cos(pi)
    noise_step(n, freqs, 50, 50.0, NOISE_COSINE)
    assert np.allclose(n, np.cos(2 * np.pi * 0.5 + np.pi))


def test_target_memory_first_match_then_leaky():
    targets = np.full((2, 6), np.nan)
    has = np.zeros(2, bool)
    update_target(targets, has, 1, np.ones(6), 0.3)
    assert has[1] and np.allclose(targets[1], 1.0) and np.isnan(targets[0]).all()
    update_target(targets, has, 1, np.zeros(6), 0.3)
    assert np.allclose(targets[1], 0.7)


def test_controller_shapes_and_paper_scale():
    from mjgoals.agent.agent import Agent, BodySpec
    from mjgoals.config import load_config

    lo = np.array([-0.5, 0.0, 0.1, -0.5, 0.0, 0.1])
    body = BodySpec(30, lo, lo + 3.0, lo)
    agent = Agent(load_config(preset="paper"), 0, body)
    p = agent.params[0]
    assert p["W_rr_T"].shape == (150, 150) and agent.readout_weights.shape == (6, 150)
    assert p["W_gr"].shape == (25, 150)
    assert np.allclose(p["scale"], np.pi) and np.allclose(p["lower"], lo)
    code = Agent(load_config(), 0, body).params[0]
    assert np.allclose(code["scale"], 3.0)  # joint_range: upper - lower, lower need not be 0


def test_readout_is_the_blas_product_bit_for_bit():
    """readout writes W_out @ a (the same BLAS call, no allocation) and squashes it in place,
    as the allocating ``np.tanh(W_out @ a)`` of a compiled function does."""
    from numba import njit

    from mjgoals.agent.motor_controller import matvec_into

    @njit
    def into(w, a, out):
        matvec_into(w, a, out)

    @njit
    def product(w, a):
        return w @ a

    @njit
    def allocating(w, a, rectify):
        z = np.tanh(w @ a)
        return np.maximum(z, 0.0) if rectify else z

    rng = np.random.default_rng(0)
    for j, n in ((6, 200), (6, 150), (3, 17), (1, 1), (7, 4001)):
        w = rng.standard_normal((j, n)) * 0.3
        a = np.where(rng.random(n) < 0.5, rng.random(n), 0.0)
        out = np.full(j, np.nan)
        into(w, a, out)
        assert out.tobytes() == product(w, a).tobytes()
        np.testing.assert_allclose(out, w @ a, rtol=1e-12, atol=1e-12)
        z = np.empty(j)
        for rectify in (False, True):
            readout(w, a, z, rectify)
            assert z.tobytes() == allocating(w, a, rectify).tobytes()


def _reservoir(n=40, n_goals=3, seed=5):
    rng = np.random.default_rng(seed)
    W_T = np.ascontiguousarray(reservoir_weights(n, 0.04, 0.05, 1e-10, rng).T)
    W_gr = rng.standard_normal((n_goals, n))
    return W_T, W_gr


def _steps(W_T, W_gr, goal, k_steps, memo=None, start=None):
    """(pot, a, drive) after each of k_steps steps from ``start`` (default rest)."""
    n = W_T.shape[0]
    pot = np.zeros(n) if start is None else start.copy()
    a = np.maximum(np.tanh(pot), 0.0) if start is not None else np.zeros(n)
    drive = np.zeros(n)
    out = []
    for k in range(k_steps):
        if memo is None:
            reservoir_step(W_T, W_gr, goal, pot, a, 0.05, drive)
        else:
            reservoir_step_memo(W_T, W_gr, goal, pot, a, 0.05, drive, k, memo)
        out.append((pot.copy(), a.copy(), drive.copy()))
    return out


def _same_bits(xs, ys):
    return all(
        all(np.array_equal(u.view(np.int64), v.view(np.int64)) for u, v in zip(x, y, strict=True))
        for x, y in zip(xs, ys, strict=True)
    )


def test_reservoir_memo_replays_the_same_bits():
    W_T, W_gr = _reservoir()
    live = _steps(W_T, W_gr, 1, 30)
    memo = ReservoirMemo.empty(3, 40, steps=20)
    first = _steps(W_T, W_gr, 1, 30, memo)  # fills steps 0..19, computes 20..29
    assert memo.length.tolist() == [0, 20, 0]
    saved = memo.pot.copy()
    memo.pot[1, 5] += 1.0  # poison a stored step: a replay must come from the memo
    second = _steps(W_T, W_gr, 1, 30, memo)
    assert _same_bits(first, live)
    assert not np.array_equal(second[5][0], live[5][0])  # step 5 was copied from the memo
    memo.pot[:] = saved
    assert _same_bits(_steps(W_T, W_gr, 1, 30, memo), live)
    # another goal fills its own row; no goal (-1) never uses the memo
    assert _same_bits(_steps(W_T, W_gr, 2, 7, memo), _steps(W_T, W_gr, 2, 7))
    assert _same_bits(_steps(W_T, W_gr, -1, 7, memo), _steps(W_T, W_gr, -1, 7))
    assert memo.length.tolist() == [0, 20, 7]


def test_reservoir_memo_is_not_used_away_from_its_trajectory():
    W_T, W_gr = _reservoir()
    memo = ReservoirMemo.empty(3, 40, steps=20)
    _steps(W_T, W_gr, 0, 20, memo)
    before = memo.pot.copy()
    # a trial that does not start at rest (e.g. a state loaded mid-trial) computes live
    start = np.full(40, 0.1)
    assert _same_bits(_steps(W_T, W_gr, 0, 20, memo, start), _steps(W_T, W_gr, 0, 20, None, start))
    assert np.array_equal(memo.pot, before) and memo.length[0] == 20
    # a step beyond the filled length is not stored out of order
    pot, a, drive = np.zeros(40), np.zeros(40), np.zeros(40)
    reservoir_step_memo(W_T, W_gr, 2, pot, a, 0.05, drive, 3, memo)
    assert memo.length[2] == 0
    # a memo of size 0 is never used
    off = ReservoirMemo.empty(3, 40, steps=20, max_bytes=0)
    assert off.pot.shape == (3, 0, 40)
    assert _same_bits(_steps(W_T, W_gr, 0, 5, off), _steps(W_T, W_gr, 0, 5))


def test_reservoir_memo_respects_its_memory_limit():
    memo = ReservoirMemo.empty(25, 200, steps=99, max_bytes=1_000_000)
    assert memo.pot.shape == (25, 8, 200)  # 1e6 // (3 * 8 * 25 * 200) steps
    assert ReservoirMemo.empty(25, 200, steps=99).pot.shape == (25, 99, 200)
