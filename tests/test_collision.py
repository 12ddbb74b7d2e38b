import numpy as np
import pytest

from mjgoals.body import collision as C
from mjgoals.body.model import JOINT_RANGES, forward_kinematics
from mjgoals.task import load

HI = JOINT_RANGES[:, 1]
# right arm folded so that its distal link crosses the torso; left arm at rest
CROSSING = np.array([0.0, 0.0, 0.0, 0.6 * np.pi, 0.5 * np.pi, 0.5 * np.pi])
# both arms raised, nothing near anything else
FREE = np.array([0.5, 0.3, 0.3, 0.5, 0.3, 0.3])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def chain_collides_reference(points, eps: float = C.CHAIN_EPSILON) -> bool:
    """The test oracle: a plain-numpy statement of the chain test (docs/self_collision.md),
    independent of the numba kernel: True if the (n, 2) polyline ``points`` collides."""
    p = np.asarray(points, dtype=np.float64)
    for i in range(len(p) - 1):
        a, b = p[i], p[i + 1]
        r = b - a
        for j in range(len(p) - 1):
            c, d = p[j], p[j + 1]
            if i == j or np.array_equal(a, d) or np.array_equal(c, b):
                continue
            s = d - c
            rxs = _cross(r, s)
            qpxr = _cross(c - a, r)
            if abs(rxs) < eps:
                if abs(qpxr) < eps and r @ r > 0:
                    t0 = (c - a) @ r / (r @ r)
                    t1 = t0 + s @ r / (r @ r)
                    if max(t0, 0.0) < min(t1, 1.0):
                        return True
            else:
                t = _cross(c - a, s) / rxs
                u = qpxr / rxs
                if 0 <= t <= 1 and 0 <= u <= 1:
                    return True
    return False


def _collides(points) -> bool:
    ref = chain_collides_reference(points)
    assert C.chain_self_collides(points) == ref
    return ref


def test_kernel_matches_reference_on_random_postures():
    rng = np.random.default_rng(3)
    pts = np.zeros((8, 2))
    hits = 0
    for _ in range(3000):
        a = rng.uniform(-0.2, 1.1, 6) * HI  # includes postures beyond the limits (clipped)
        chain = forward_kinematics(a)
        C.body_line_into(a, JOINT_RANGES[:, 0].copy(), HI.copy(), pts)
        np.testing.assert_allclose(pts, chain, atol=1e-12)
        ref = chain_collides_reference(chain)
        assert C.chain_self_collides(chain) == ref
        assert C.posture_self_collides(a) == ref
        hits += ref
    assert 0.2 < hits / 3000 < 0.9  # both outcomes are well represented


def test_rest_and_scripted_postures():
    assert not C.posture_self_collides(np.zeros(6))  # 7 collinear segments end to end
    assert not C.posture_self_collides(FREE)
    assert C.posture_self_collides(CROSSING)
    mirrored = np.concatenate([CROSSING[3:], CROSSING[:3]])
    assert C.posture_self_collides(mirrored)


def test_edge_cases():
    # an end point touching a non-adjacent segment counts (closed intervals)
    t_junction = np.array([[-1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
    assert _collides(t_junction)  # the last point lies on the first segment
    short = np.array([[-1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 1e-3]])
    assert not _collides(short)  # stops just above it
    # collinear overlap (first and last segments, 0.02 apart), same direction: counts
    loop = [[3.0, 1.0], [-1.0, 1.0], [-1.0, 0.0], [0.0, 0.0], [2.0, 0.0]]
    assert _collides(np.array([[1.0, 0.02], [3.0, 0.02]] + loop))
    # ... opposite directions: never counts (t1 < t0 in both orders)
    assert not _collides(np.array([[3.0, 0.02], [1.0, 0.02], [1.0, 1.0]] + loop[1:]))
    # parallel and overlapping in x but 0.3 apart (not collinear): no collision
    assert not _collides(np.array([[1.0, 0.3], [3.0, 0.3]] + loop))
    # crossing at a small angle (|r x s| = 0.08 < 0.1): the parallel branch, so an
    # anti-parallel shallow crossing is not counted ...
    hook = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.9, 1.0]]
    assert not _collides(np.array(hook + [[0.9, 0.04], [-0.1, -0.04]]))
    # ... while a steep one is
    assert _collides(np.array(hook + [[0.9, 0.5], [0.1, -0.5]]))
    # adjacent segments folded onto each other never count
    folded = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0001]])
    assert not _collides(folded)
    # a zero-length segment never collides
    assert not _collides(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))


@pytest.mark.parametrize(
    "bad",
    [np.zeros((8, 3)), np.zeros(5), np.zeros((1, 2)), np.full((8, 2), np.nan)],
)
def test_bad_chain_is_an_error(bad):
    with pytest.raises(ValueError, match="body line"):
        C.chain_self_collides(bad)


def test_bad_posture_is_an_error():
    with pytest.raises(ValueError, match="posture"):
        C.posture_self_collides(np.zeros(5))
    with pytest.raises(ValueError, match="posture"):
        C.posture_self_collides(np.array([0, 0, 0, 0, 0, np.inf]))


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_callables_on_scripted_postures(mode):
    physics = load(mode).physics
    test = C.make_self_collision(physics)
    assert test.method == C.DEFAULT_METHOD[mode]
    for method in C.METHODS:
        fn = C.make_self_collision(physics, method=method)
        physics.set_posture(CROSSING)
        assert fn()
        physics.set_posture(FREE)
        assert not fn()
        physics.set_posture(np.zeros(6))
        assert not fn()


def test_contact_pairs_exclude_adjacent_geoms():
    physics = load("physics").physics
    fn = C.make_self_collision(physics, method="contacts")
    m = physics.model.ptr
    import mujoco

    names = {tuple(sorted(mujoco.mj_id2name(m, 5, int(g)) for g in p)) for p in fn.pairs}
    assert len(names) == 26
    assert ("left_hand", "right_hand") in names
    assert ("left_upper_link", "torso") not in names
    assert ("left_hand", "left_middle_link") not in names
    assert ("left_distal_link", "torso") in names


def test_physics_hand_pressed_on_the_torso_collides():
    """Servoing the right hand into the torso: the hand is blocked (hands policy) and the
    contact test fires while the chain test on the reached posture may not."""
    env = load("physics")
    physics, task = env.physics, env.task
    fn = C.make_self_collision(physics)
    # right arm raised and folded, hand well above the torso; then the wrist closes, so the
    # commanded distal link points down through the torso
    physics.set_posture([0.0, 0.0, 0.0, 0.55 * np.pi, 0.5 * np.pi, 0.1 * np.pi])
    assert not fn()
    target = np.array([0.0, 0.0, 0.0, 0.55 * np.pi, 0.5 * np.pi, 0.45 * np.pi])
    assert C.posture_self_collides(target)
    hits = []
    for _ in range(60):
        task.fast_step(physics, target)
        hits.append(fn())
    hand_y = physics.hand_positions()[1, 1]
    assert hand_y > 0.0  # the hand did not pass through the torso
    assert hits[-1]


def test_unknown_method_or_mode():
    physics = load("kinematic").physics
    with pytest.raises(ValueError, match="method"):
        C.make_self_collision(physics, method="bogus")
    with pytest.raises(ValueError, match="tolerance"):
        C.ContactSelfCollision(physics, tolerance=-1.0)
