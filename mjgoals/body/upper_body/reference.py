"""Plain-numpy references of the upper body's compiled kernels (mjgoals/body/upper_body/kernels.py).

Written for reading, not speed, and where possible by a different route than the kernel (the
segment distance as a minimum over candidate closest points; the contact force from
``mujoco.mj_contactForce``), so that ``tests/test_upper_body.py`` can hold each kernel to its
reference. Units and shapes as in the kernels.
"""

from __future__ import annotations

import mujoco
import numpy as np


def geom_segments_ref(geom_xpos, geom_xmat, geom_ids, half) -> np.ndarray:
    """(k, 2, 3) world segments: centre -/+ half * local z axis."""
    axis = np.asarray(geom_xmat)[geom_ids].reshape(-1, 3, 3)[:, :, 2]
    centre = np.asarray(geom_xpos)[geom_ids]
    h = np.asarray(half)[:, None]
    return np.stack([centre - h * axis, centre + h * axis], axis=1)


def segment_closest_ref(a1, b1, a2, b2) -> tuple[float, float, float]:
    """(s, t, distance [m]) of the closest points a1 + s (b1 - a1), a2 + t (b2 - a2) of two
    segments: the best of the four endpoint-to-segment candidates and, if the two lines'
    common perpendicular lands inside both segments, that one."""
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2

    def param(p, a, d):  # parameter of the point of segment a + t d nearest to p
        dd = d @ d
        return 0.0 if dd <= 1e-12 else float(np.clip((p - a) @ d / dd, 0.0, 1.0))

    cands = [
        (0.0, param(a1, a2, d2)),
        (1.0, param(b1, a2, d2)),
        (param(a2, a1, d1), 0.0),
        (param(b2, a1, d1), 1.0),
    ]
    m = np.array([[d1 @ d1, -(d1 @ d2)], [d1 @ d2, -(d2 @ d2)]])
    if abs(np.linalg.det(m)) > 1e-12 * (d1 @ d1) * (d2 @ d2):
        s, t = np.linalg.solve(m, [-(d1 @ r), -(d2 @ r)])
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            cands.append((float(s), float(t)))
    dists = [float(np.linalg.norm(a1 + s * d1 - a2 - t * d2)) for s, t in cands]
    k = int(np.argmin(dists))
    return cands[k][0], cands[k][1], dists[k]


def pair_distances_ref(seg, radius, pairs) -> np.ndarray:
    """(P,) signed surface distances [m] of the capsule pairs."""
    return np.array(
        [
            segment_closest_ref(seg[i, 0], seg[i, 1], seg[j, 0], seg[j, 1])[2]
            - radius[i]
            - radius[j]
            for i, j in pairs
        ]
    )


def taxel_world_ref(xpos, xmat, taxel_body, taxel_pos) -> np.ndarray:
    """(n, 3) world positions of the taxels."""
    rot = np.asarray(xmat)[taxel_body].reshape(-1, 3, 3)
    return np.asarray(xpos)[taxel_body] + np.einsum("nij,nj->ni", rot, taxel_pos)


def spread_ref(world, point, a, inv2s2, cutoff) -> np.ndarray:
    """a * gaussian weights (n,) of taxels at ``world`` (n, 3) around ``point`` (3,)."""
    d2 = ((world - point) ** 2).sum(axis=1)
    return np.where(d2 < cutoff**2, a * np.exp(-d2 * inv2s2), 0.0)


def kinematic_touch_ref(
    xpos, xmat, taxel_body, taxel_pos, skin_start, seg, radius, pairs, touch_pair, dist, gate,
    inv2s2, cutoff,
) -> np.ndarray:  # fmt: skip
    """(n,) geometric touch (see ``kernels.kinematic_touch``)."""
    world = taxel_world_ref(xpos, xmat, taxel_body, taxel_pos)
    out = np.zeros(len(taxel_body))
    for p, (i, j) in enumerate(pairs):
        if not touch_pair[p] or dist[p] >= gate:
            continue
        s, t, d = segment_closest_ref(seg[i, 0], seg[i, 1], seg[j, 0], seg[j, 1])
        ci = seg[i, 0] + s * (seg[i, 1] - seg[i, 0])
        cj = seg[j, 0] + t * (seg[j, 1] - seg[j, 0])
        u = (cj - ci) / d if d > 1e-9 else np.zeros(3)
        for k, point in ((i, ci + radius[i] * u), (j, cj - radius[j] * u)):
            sl = slice(skin_start[k], skin_start[k + 1])
            out[sl] += spread_ref(world[sl], point, 1.0, inv2s2[sl], cutoff[sl])
    return out


def first_collision_ref(dist, touch_pair, tolerance) -> int:
    """First colliding pair, or -1 (see ``kernels.first_collision``)."""
    hits = np.flatnonzero(dist < np.where(touch_pair, -tolerance, 0.0))
    return int(hits[0]) if len(hits) else -1


def contact_touch_ref(
    model, data, geom_skin, geom_toucher, all_touchers, taxel_body, taxel_pos, skin_start,
    inv2s2, cutoff, force_scale, max_activation,
) -> np.ndarray:  # fmt: skip
    """(n,) touch from ``data``'s contacts, their normal forces from ``mj_contactForce``."""
    world = taxel_world_ref(data.xpos, data.xmat, taxel_body, taxel_pos)
    out = np.zeros(len(taxel_body))
    force = np.zeros(6)
    for c in range(data.ncon):
        con = data.contact[c]
        g1, g2 = con.geom
        if not all_touchers and not (geom_toucher[g1] or geom_toucher[g2]):
            continue
        mujoco.mj_contactForce(model, data, c, force)
        if con.efc_address < 0 or force[0] <= 1e-9:
            continue
        a = 1.0 - np.exp(-force[0] / force_scale) if force_scale > 0 else force[0]
        normal = con.frame[:3]  # from geom 1 toward geom 2
        for g, into in ((g1, -normal), (g2, normal)):
            k = geom_skin[g]
            if k < 0:
                continue
            point = con.pos + into * con.dist / 2.0  # on geom g's surface
            sl = slice(skin_start[k], skin_start[k + 1])
            out[sl] += spread_ref(world[sl], point, a, inv2s2[sl], cutoff[sl])
    return np.minimum(out, max_activation)


def servo_command_ref(target, prm) -> np.ndarray:
    """ctrl (n,) of the servo's input: ``target`` clipped to rows lo, hi of ``prm`` (2, n)
    (see ``mjgoals.body.physics.servo_command``)."""
    return np.clip(target, prm[0], prm[1])


def taxel_positions_ref(xpos, xmat, taxel_body, taxel_pos) -> np.ndarray:
    """(n, 3) world positions of every taxel."""
    rot = xmat[taxel_body].reshape(-1, 3, 3)
    return np.einsum("nij,nj->ni", rot, taxel_pos) + xpos[taxel_body]


def hand_terms_ref(sens, hands, reach, inv2s2, gate, own) -> np.ndarray:
    """(H, n) each hand's own touch (``kernels.hand_terms``)."""
    d = np.linalg.norm(sens[None, :, :] - hands[:, None, :], axis=2)
    gap = np.maximum(d - reach[:, None], 0.0)
    out = np.exp(-gap * gap * inv2s2[None, :])
    out[(gap > gate) | own] = 0.0
    return out
