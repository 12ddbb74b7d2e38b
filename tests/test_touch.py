"""The hand-driven gaussian touch layer (reference section 1.3)."""

import numpy as np

from mjgoals.body import model as bm
from mjgoals.body.touch import GaussianTouch, TouchModel

REST = bm.sensor_positions_fk(np.zeros(6))  # all sensors on the x axis
FAR = np.array([10.0, 10.0])


def touch(left, right, sensors=REST):
    return GaussianTouch().compute(np.ascontiguousarray(sensors), np.array([left, right]))


def test_protocol():
    assert isinstance(GaussianTouch(), TouchModel)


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


def test_out_argument_and_no_allocation():
    g = GaussianTouch()
    out = np.full(30, 7.0)
    res = g.compute(np.ascontiguousarray(REST), np.array([REST[14], FAR]), out)
    assert res is out and out[14] > 0.9 and out[0] == 0
