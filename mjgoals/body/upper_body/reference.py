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


def point_segment_distance_ref(points, a, b) -> np.ndarray:
    """Distances (n,) [m] of points (n, 3) to the segment a-b."""
    points = np.atleast_2d(points)
    ab = b - a
    ll = ab @ ab
    t = np.zeros(len(points)) if ll <= 1e-12 else np.clip((points - a) @ ab / ll, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def segment_distance_ref(a1, b1, a2, b2) -> float:
    """Distance [m] between segments a1-b1 and a2-b2: the smallest of the four endpoint-to-
    segment distances and, if the two lines' common perpendicular lands inside both segments,
    its length."""
    cands = [
        point_segment_distance_ref(a1, a2, b2)[0],
        point_segment_distance_ref(b1, a2, b2)[0],
        point_segment_distance_ref(a2, a1, b1)[0],
        point_segment_distance_ref(b2, a1, b1)[0],
    ]
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2
    m = np.array([[d1 @ d1, -(d1 @ d2)], [d1 @ d2, -(d2 @ d2)]])
    if abs(np.linalg.det(m)) > 1e-12 * (d1 @ d1) * (d2 @ d2):
        s, t = np.linalg.solve(m, [-(d1 @ r), -(d2 @ r)])
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            cands.append(float(np.linalg.norm(a1 + s * d1 - a2 - t * d2)))
    return float(min(cands))


def pair_distances_ref(seg, radius, pairs) -> np.ndarray:
    """(P,) signed surface distances [m] of the capsule pairs."""
    return np.array(
        [
            segment_distance_ref(seg[i, 0], seg[i, 1], seg[j, 0], seg[j, 1]) - radius[i] - radius[j]
            for i, j in pairs
        ]
    )


def taxel_world_ref(xpos, xmat, taxel_body, taxel_pos) -> np.ndarray:
    """(n, 3) world positions of the taxels."""
    rot = np.asarray(xmat)[taxel_body].reshape(-1, 3, 3)
    return np.asarray(xpos)[taxel_body] + np.einsum("nij,nj->ni", rot, taxel_pos)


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
        for mine, other in ((i, j), (j, i)):
            sl = slice(skin_start[mine], skin_start[mine + 1])
            d = point_segment_distance_ref(world[sl], seg[other, 0], seg[other, 1])
            d = np.maximum(d - radius[other], 0.0)
            out[sl] += np.where(d < cutoff[sl], np.exp(-d * d * inv2s2[sl]), 0.0)
    return out


def first_collision_ref(dist, touch_pair, tolerance) -> int:
    """First colliding pair, or -1 (see ``kernels.first_collision``)."""
    hits = np.flatnonzero(dist < np.where(touch_pair, -tolerance, 0.0))
    return int(hits[0]) if len(hits) else -1


def contact_touch_ref(
    model, data, geom_skin, geom_toucher, all_touchers, taxel_body, taxel_pos, skin_start,
    inv2s2, cutoff, force_scale,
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
        normal = con.frame[:3]  # from geom 1 toward geom 2
        for g, into in ((g1, -normal), (g2, normal)):
            k = geom_skin[g]
            if k < 0:
                continue
            point = con.pos + into * con.dist / 2.0  # on geom g's surface
            sl = slice(skin_start[k], skin_start[k + 1])
            d2 = ((world[sl] - point) ** 2).sum(axis=1)
            out[sl] += np.where(d2 < cutoff[sl] ** 2, force[0] * np.exp(-d2 * inv2s2[sl]), 0.0)
    return 1.0 - np.exp(-out / force_scale) if force_scale > 0 else out


def servo_command_ref(target, prm, prev_target, q) -> tuple[np.ndarray, np.ndarray]:
    """(ctrl (n,), new prev_target (n,)) of the servo (see ``kernels.servo_command``)."""
    inv_dt, max_v, max_err = prm[3, 0], prm[3, 1], prm[3, 2]
    clipped = np.clip(target, prm[0], prm[1])
    step = np.clip(clipped - prev_target, -max_v / inv_dt, max_v / inv_dt)
    cmd = prev_target + step
    ctrl = q + np.clip(cmd + prm[2] * step * inv_dt - q, -max_err, max_err)
    return ctrl, cmd
