import numpy as np

from mjgoals.agent.agent import Agent, BodySpec
from mjgoals.agent.goal_generator import (
    INPUT_FIRST_DIFFERENCE,
    INPUT_SECOND_DIFFERENCE,
    RULE_CODE,
    RULE_PAPER,
    encode_touch,
    som_input,
    som_learn,
    som_step,
)
from mjgoals.config import load_config


def _grid(side):
    return np.array([[j // side, j % side] for j in range(side * side)], float)


def test_encode_touch_places_blob_at_sensor_column_and_centre_row():
    col_x = np.linspace(-5, 5, 20)
    row_y = np.linspace(-2, 4, 20)
    sensor_x = np.linspace(-5, 5, 30)
    touch = np.zeros(30)
    touch[0] = 1.0  # sensor 0 sits exactly on column 0
    image = np.zeros(400)
    encode_touch(
        touch, sensor_x, col_x, row_y, np.full(len(touch), 1.0), 0.2, 0.6, 0.1, image, np.zeros(20)
    )
    img = image.reshape(20, 20)
    r, c = np.unravel_index(img.argmax(), img.shape)
    assert c == 0 and r in (9, 10)  # y = 1 lies between rows 9 and 10
    # the value follows the closed form
    gx, gy = 1e-5 + 0.2, 1e-5 + 0.6
    expect = np.exp(-((row_y[9] - 1.0) ** 2) / (2 * gy * gy))
    assert np.isclose(img[9, 0], expect)
    assert np.isclose(img[9, 1], expect * np.exp(-((col_x[1] + 5) ** 2) / (2 * gx * gx)))


def test_encode_touch_ignores_sub_threshold_sensors():
    image = np.ones(400)
    touch = np.full(30, 0.1)  # not > threshold
    encode_touch(
        touch,
        np.linspace(-5, 5, 30),
        np.linspace(-5, 5, 20),
        np.linspace(-2, 4, 20),
        np.full(30, 1.0),
        0.2,
        0.6,
        0.1,
        image,
        np.zeros(20),
    )
    assert not image.any()


def test_som_input_second_and_first_difference():
    delta = np.array([1.0, 2.0, -1.0])
    raw_last = np.array([0.5, 3.0, -2.0])
    x = np.zeros(3)
    assert som_input(delta, raw_last, x, INPUT_SECOND_DIFFERENCE)
    assert np.allclose(x, [0.5, 0.0, 1.0])
    assert np.allclose(raw_last, delta)
    assert som_input(delta, raw_last, x, INPUT_FIRST_DIFFERENCE)
    assert np.allclose(x, [1.0, 2.0, 0.0])
    assert not som_input(np.zeros(3), np.zeros(3), x, INPUT_SECOND_DIFFERENCE)


def test_som_winner_follows_eq4_and_threshold():
    W = np.array([[1.0, 0.0], [0.6, 0.8], [0.0, 0.1], [0.0, 0.0]])
    x = np.array([0.0, 3.0])  # xhat = (0, 1)
    xhat, y, out, o = np.zeros(2), np.zeros(4), np.zeros(4), np.zeros(4)
    win = som_step(W, x, xhat, y, out, o, _grid(2), 1.0, 0.1)
    expect = W @ np.array([0, 1.0]) - 0.5 * (W**2).sum(1)
    assert np.allclose(y, expect)
    assert win == 1 and o.tolist() == [0, 1, 0, 0]  # y_win = 0.8 - 0.5 = 0.3 > 0.1
    d2 = ((_grid(2) - _grid(2)[1]) ** 2).sum(1)
    assert np.allclose(out, np.exp(-d2 / 2.0))
    win = som_step(W, x, xhat, y, out, o, _grid(2), 1.0, 0.35)  # above threshold 0.35? no
    assert win == 1 and not o.any()
    assert som_step(W, np.zeros(2), xhat, y, out, o, _grid(2), 1.0, 0.1) == -1
    assert not out.any()


def test_som_learn_code_rule_moves_toward_input_scaled_by_competence():
    W = np.zeros((4, 2))
    xhat = np.array([0.0, 1.0])
    out = np.array([1.0, 0.5, 0.0, 0.25])
    psi = np.array([0.0, 0.5, 0.0, 1.0])
    som_learn(W, xhat, out, _grid(2), psi, 0.25, RULE_CODE, 0, 0.0)
    assert np.allclose(W[:, 1], [0.25, 0.25 * 0.5 * 0.5, 0.0, 0.0])
    assert not W[:, 0].any()


def test_som_learn_paper_rule_hard_neighbourhood():
    W = np.zeros((9, 1))
    psi = np.zeros(9)
    som_learn(W, np.ones(1), np.zeros(9), _grid(3), psi, 0.5, RULE_PAPER, 4, 1.0)
    # centre unit 4 and its 4 edge neighbours (distance 1), not the corners
    assert np.allclose(W[:, 0], [0, 0.5, 0, 0.5, 0.5, 0.5, 0, 0.5, 0])


def test_encode_touch_two_sensors_add_up_and_match_the_direct_formula():
    col_x, row_y = np.linspace(-5, 5, 20), np.linspace(-2, 4, 20)
    sensor_x = np.linspace(-5, 5, 30)
    touch = np.zeros(30)
    touch[[4, 17]] = [0.5, 1.3]
    image = np.zeros(400)
    encode_touch(
        touch, sensor_x, col_x, row_y, np.full(len(touch), 1.0), 0.2, 0.6, 0.1, image, np.zeros(20)
    )
    expect = np.zeros((20, 20))
    for i in (4, 17):
        gx, gy = 1e-5 + 0.2 * touch[i], 1e-5 + 0.6 * touch[i]
        expect += np.exp(
            -((col_x[None, :] - sensor_x[i]) ** 2) / (2 * gx * gx)
            - (row_y[:, None] - 1.0) ** 2 / (2 * gy * gy)
        )
    assert np.allclose(image.reshape(20, 20), expect, rtol=1e-12, atol=1e-300)


def test_som_ties_go_to_the_lowest_index():
    W = np.full((4, 2), 0.5)
    xhat, y, out, o = np.zeros(2), np.zeros(4), np.zeros(4), np.zeros(4)
    W[2] += 1e-14  # within the tie tolerance of the others
    assert som_step(W, np.array([1.0, 1.0]), xhat, y, out, o, _grid(2), 1.0, 0.1) == 0
    W[3] += 1e-6  # a real difference wins
    assert som_step(W, np.array([1.0, 1.0]), xhat, y, out, o, _grid(2), 1.0, 0.1) == 3


def _body(n_sensors=30):
    return BodySpec(n_sensors, np.zeros(6), np.full(6, 3.0), np.zeros(6))


def test_generator_initialisation_is_seeded():
    cfg = load_config()
    a = Agent(cfg, 1, _body()).som_weights
    b = Agent(cfg, 1, _body()).som_weights
    c = Agent(cfg, 2, _body()).som_weights
    assert a.shape == (25, 400) and np.array_equal(a, b) and not np.array_equal(a, c)
    assert abs(a.std() - 0.001) < 2e-4
