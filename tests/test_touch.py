"""The hand-driven gaussian touch layer (docs/model.md)."""

import tracemalloc

import numpy as np
import pytest

import mjgoals
from mjgoals.body import model as bm
from mjgoals.body.touch import GaussianTouch

REST = bm.sensor_positions_fk(np.zeros(6))  # all sensors on the x axis
FAR = np.array([10.0, 10.0])


def touch(left, right, sensors=REST):
    return GaussianTouch().compute(np.ascontiguousarray(sensors), np.array([left, right]))


def test_observe_on_a_physics_equals_compute_on_its_positions():
    env = mjgoals.load("kinematic")
    env.reset()
    g = GaussianTouch()
    chest = np.array([1.97305403, 1.2997157, 2.08783445, 0.0, 0.0, 0.0])  # left hand on chest
    env.task.fast_step(env.physics, chest)
    out = np.full(30, 7.0)
    assert g.observe(env.physics, out) is out
    expected = g.compute(env.physics.sensor_positions(), env.physics.hand_positions())
    np.testing.assert_array_equal(out, expected)
    assert expected.max() > 0.5 and (expected <= g.max_activation).all()


def test_bad_inputs_are_value_errors():
    with pytest.raises(ValueError, match="sensor_xy"):
        GaussianTouch().compute(np.zeros((29, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="out"):
        GaussianTouch().compute(REST, np.zeros((2, 2)), np.zeros(31))
    with pytest.raises(ValueError, match="gap"):
        GaussianTouch(gap=40)
    with pytest.raises(ValueError, match="sigma"):
        GaussianTouch(sigma=0.0)


def test_hand_far_gives_zeros():
    np.testing.assert_array_equal(touch(FAR, FAR), np.zeros(30))


def test_hand_on_chest_sensor_peaks_there():
    for hand in (0, 1):
        hands = [FAR, FAR]
        hands[hand] = REST[14] + [0.0, 0.05]
        t = touch(*hands)
        assert np.argmax(t) == 14
        assert t[14] > 0.9
        assert t[13] > 0.05 and t[15] > 0.05  # neighbours respond too
        assert t[:10].max() < 1e-2 and t[20:].max() < 1e-2  # gaussian tails only


def test_left_hand_does_not_touch_its_own_nearest_sensors():
    for i in range(7):
        t = touch(REST[i] + [0.0, 0.01], FAR)
        assert np.all(t[:7] == 0), i
    for i in range(23, 30):
        t = touch(FAR, REST[i] + [0.0, 0.01])
        assert np.all(t[23:] == 0), i
    t = touch(FAR, REST[3] + [0.0, 0.01])  # the right hand feels the left distal link
    assert np.argmax(t) == 3


def test_both_hands_add_up():
    left, right = REST[12] + [0, 0.03], REST[17] + [0, -0.03]
    np.testing.assert_allclose(touch(left, right), touch(left, FAR) + touch(FAR, right))


def test_contact_distance_and_tolerant_projection():
    # cross-product test: chord ~0.276, so perpendicular reach ~0.05/0.276 = 0.18
    assert touch(REST[14] + [0, 0.15], FAR).max() > 0
    assert touch(REST[14] + [0, 0.25], FAR).max() == 0
    # projections are accepted everywhere along the chain (no exact float equality)
    hits = [touch([x, 0.01], FAR).max() > 0 for x in np.linspace(-2.0, 4.0, 200)]
    assert all(hits)


def _peak_bytes(fn, n=200) -> int:
    """Peak traced memory above the start while calling fn n times (numpy's buffers are
    traced by tracemalloc)."""
    fn()
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        for _ in range(n):
            fn()
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def test_out_argument_and_no_allocation():
    g = GaussianTouch()
    out = np.full(30, 7.0)
    sens, hands = np.ascontiguousarray(REST), np.array([REST[14], FAR])
    res = g.compute(sens, hands, out)
    assert res is out and out[14] > 0.9 and out[0] == 0
    # 100 sensors, so that one activation array (800 bytes) stands out of the few small
    # Python objects a call makes and frees; the check sees it when ``out`` is not given
    n, act = 100, np.full(6, 0.5)
    g = GaussianTouch(n_sensors=n, gap=n // 4)
    sens, out = bm.sensor_positions_fk(np.zeros(6), n=n), np.zeros(n)
    assert _peak_bytes(lambda: g.compute(sens, hands)) >= n * 8
    assert _peak_bytes(lambda: g.compute(sens, hands, out)) < n * 8
    for mode in ("kinematic", "physics"):
        env = mjgoals.load(mode, n_sensors=n)
        env.reset()
        assert _peak_bytes(lambda e=env: g.observe(e.physics, out)) < n * 8
        assert _peak_bytes(lambda e=env: e.task.fast_step(e.physics, act)) < n * 8
