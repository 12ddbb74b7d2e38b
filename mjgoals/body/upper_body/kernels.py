"""Compiled kernels of the upper body: geom distances, touch in both modes (its servo is the
planar body's, in the model itself: :func:`mjgoals.body.model.set_servo`).

All in one file on purpose: numba's cache is keyed on the file a kernel lives in, so keeping
every kernel a kernel calls here means an edit anywhere in them recompiles them all. Each
kernel writes into buffers it is given (no allocation: ``_nrt=False`` makes numba refuse to
compile one that allocates) and has a plain-numpy reference in
:mod:`mjgoals.body.upper_body.reference`, held to it by ``tests/test_upper_body.py``.

Geometry: every collision geom of the body is a capsule or a sphere, described by a segment
``a``-``b`` (world coordinates, metres; a sphere has a == b) and a radius. Signed distances are
surface to surface, negative when the geoms overlap. Touch (models/upper_body.md, "Touch"):
around a touch point, taxel ``t`` gets ``a exp(-d^2 / (2 sigma_t^2))`` (d its distance to the
point, a the touch's intensity), zero beyond ``cutoff_t``; both modes spread this way and
differ only in where the touch points are and how intense (:func:`kinematic_touch`,
:func:`contact_touch`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

EPS = 1e-12


@njit(cache=True, nogil=True, _nrt=False)
def geom_segments(geom_xpos, geom_xmat, geom_ids, half, seg):
    """seg[k] = (a, b) (2, 3), the world segment of geom ``geom_ids[k]``: its centre
    -/+ ``half[k]`` along its local z axis. geom_xpos (ngeom, 3), geom_xmat (ngeom, 9)."""
    for k in range(geom_ids.shape[0]):
        g = geom_ids[k]
        for i in range(3):
            ax = geom_xmat[g, 3 * i + 2]
            seg[k, 0, i] = geom_xpos[g, i] - half[k] * ax
            seg[k, 1, i] = geom_xpos[g, i] + half[k] * ax


@njit(cache=True, nogil=True, _nrt=False)
def segment_closest(seg, i, j):
    """(s, t, distance [m]) of the closest points ``a_i + s (b_i - a_i)`` and
    ``a_j + t (b_j - a_j)`` of segments ``seg[i]`` and ``seg[j]`` (s, t in [0, 1]; Ericson,
    Real-Time Collision Detection, sec. 5.1.9)."""
    ax, ay, az = seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2]
    bx, by, bz = seg[j, 0, 0], seg[j, 0, 1], seg[j, 0, 2]
    d1x, d1y, d1z = seg[i, 1, 0] - ax, seg[i, 1, 1] - ay, seg[i, 1, 2] - az
    d2x, d2y, d2z = seg[j, 1, 0] - bx, seg[j, 1, 1] - by, seg[j, 1, 2] - bz
    rx, ry, rz = ax - bx, ay - by, az - bz
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    s = 0.0
    t = 0.0
    if a <= EPS and e <= EPS:
        pass
    elif a <= EPS:
        t = f / e
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= EPS:
            s = -c / a
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            if denom > EPS * a * e:
                s = (b * f - c * e) / denom
                s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = -c / a
                s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            elif t > 1.0:
                t = 1.0
                s = (b - c) / a
                s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    dx = rx + s * d1x - t * d2x
    dy = ry + s * d1y - t * d2y
    dz = rz + s * d1z - t * d2z
    return s, t, np.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, nogil=True, _nrt=False)
def pair_distances(seg, radius, pairs, out):
    """out[p] = signed surface distance [m] of the capsules ``pairs[p] = (i, j)`` (indices
    into seg (k, 2, 3) / radius (k,)); pairs (P, 2) int64, out (P,)."""
    for p in range(pairs.shape[0]):
        i, j = pairs[p, 0], pairs[p, 1]
        out[p] = segment_closest(seg, i, j)[2] - radius[i] - radius[j]


@njit(cache=True, nogil=True, _nrt=False)
def taxel_world(xpos, xmat, taxel_body, taxel_pos, t):
    """World position (3 floats) [m] of taxel t: its body's xpos + xmat @ its local pos."""
    b = taxel_body[t]
    px, py, pz = taxel_pos[t, 0], taxel_pos[t, 1], taxel_pos[t, 2]
    x0 = xpos[b, 0] + xmat[b, 0] * px + xmat[b, 1] * py + xmat[b, 2] * pz
    x1 = xpos[b, 1] + xmat[b, 3] * px + xmat[b, 4] * py + xmat[b, 5] * pz
    x2 = xpos[b, 2] + xmat[b, 6] * px + xmat[b, 7] * py + xmat[b, 8] * pz
    return x0, x1, x2


@njit(cache=True, nogil=True, _nrt=False)
def spread(xpos, xmat, taxel_body, taxel_pos, lo, hi, px, py, pz, a, inv2s2, cutoff, out):
    """out[t] += a * exp(-d^2 inv2s2[t]) for the taxels t in lo..hi-1 within cutoff[t] of
    the point (px, py, pz), d their distance to it [m]. Taxel positions come from their
    bodies' frames: xpos (nbody, 3), xmat (nbody, 9), ``taxel_body`` (n,), ``taxel_pos``
    (n, 3) in the body frame."""
    for t in range(lo, hi):
        x0, x1, x2 = taxel_world(xpos, xmat, taxel_body, taxel_pos, t)
        dx, dy, dz = x0 - px, x1 - py, x2 - pz
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < cutoff[t] * cutoff[t]:
            out[t] += a * np.exp(-d2 * inv2s2[t])


@njit(cache=True, nogil=True, _nrt=False)
def kinematic_touch(
    xpos,
    xmat,
    taxel_body,
    taxel_pos,
    skin_start,
    seg,
    radius,
    pairs,
    touch_pair,
    dist,
    gate,
    inv2s2,
    cutoff,
    out,
):
    """Geometric touch, into out (n_taxels,). For every touch pair (i, j) (``touch_pair[p]``)
    whose surfaces are closer than ``gate`` [m] (``dist`` from :func:`pair_distances`): the
    touch point is where the two surfaces meet, i.e. the closest points c_i, c_j of the two
    segments moved out to each surface (c_i + r_i u and c_j - r_j u, u the unit vector from
    c_i to c_j; the axis point itself if the axes cross), and the taxels of each geom get
    :func:`spread` (intensity 1) around its own surface's point. Geom k's taxels are
    ``skin_start[k]..skin_start[k+1]-1``."""
    for t in range(out.shape[0]):
        out[t] = 0.0
    for p in range(pairs.shape[0]):
        if not touch_pair[p] or dist[p] >= gate:
            continue
        i, j = pairs[p, 0], pairs[p, 1]
        s, t, d = segment_closest(seg, i, j)
        ci0 = seg[i, 0, 0] + s * (seg[i, 1, 0] - seg[i, 0, 0])
        ci1 = seg[i, 0, 1] + s * (seg[i, 1, 1] - seg[i, 0, 1])
        ci2 = seg[i, 0, 2] + s * (seg[i, 1, 2] - seg[i, 0, 2])
        cj0 = seg[j, 0, 0] + t * (seg[j, 1, 0] - seg[j, 0, 0])
        cj1 = seg[j, 0, 1] + t * (seg[j, 1, 1] - seg[j, 0, 1])
        cj2 = seg[j, 0, 2] + t * (seg[j, 1, 2] - seg[j, 0, 2])
        u0, u1, u2 = 0.0, 0.0, 0.0
        if d > 1e-9:
            u0, u1, u2 = (cj0 - ci0) / d, (cj1 - ci1) / d, (cj2 - ci2) / d
        ri, rj = radius[i], radius[j]
        spread(
            xpos, xmat, taxel_body, taxel_pos, skin_start[i], skin_start[i + 1],
            ci0 + ri * u0, ci1 + ri * u1, ci2 + ri * u2, 1.0, inv2s2, cutoff, out,
        )  # fmt: skip
        spread(
            xpos, xmat, taxel_body, taxel_pos, skin_start[j], skin_start[j + 1],
            cj0 - rj * u0, cj1 - rj * u1, cj2 - rj * u2, 1.0, inv2s2, cutoff, out,
        )  # fmt: skip


@njit(cache=True, nogil=True, _nrt=False)
def first_collision(dist, touch_pair, tolerance):
    """Index of the first colliding pair, or -1: a touch pair collides when its surfaces
    overlap by more than ``tolerance`` [m] (a hand pressed into the skin beyond touching),
    any other pair as soon as they overlap (dist < 0)."""
    for p in range(dist.shape[0]):
        limit = -tolerance if touch_pair[p] else 0.0
        if dist[p] < limit:
            return p
    return -1


@njit(cache=True, nogil=True, _nrt=False)
def contact_normal_force(efc_force, adr, dim, pyramidal):
    """Normal force [N] of one contact from the constraint forces, as ``mj_contactForce``
    computes it: the efc row itself (frictionless or elliptic cone), or the sum of the
    2 (dim - 1) pyramid edges (pyramidal cone)."""
    if adr < 0:
        return 0.0
    if dim == 1 or not pyramidal:
        return efc_force[adr]
    f = 0.0
    for k in range(2 * (dim - 1)):
        f += efc_force[adr + k]
    return f


@njit(cache=True, nogil=True, _nrt=False)
def contact_touch(
    con_geom,
    con_pos,
    con_frame,
    con_dist,
    con_adr,
    con_dim,
    efc_force,
    pyramidal,
    geom_skin,
    geom_toucher,
    all_touchers,
    xpos,
    xmat,
    taxel_body,
    taxel_pos,
    skin_start,
    inv2s2,
    cutoff,
    force_scale,
    max_activation,
    out,
):
    """Touch from MuJoCo's contacts, into out (n_taxels,).

    For each contact c (con_geom (ncon, 2), con_pos (ncon, 3), con_frame (ncon, 9), con_dist,
    con_adr = efc_address, con_dim) with normal force F_c > 0 [N] and, unless
    ``all_touchers``, a toucher geom (a hand, ``geom_toucher``) on one side: its intensity is
    a = 1 - exp(-F_c / force_scale) (a saturating receptor, 0 to 1), or a = F_c [N] if
    force_scale <= 0. On each side whose geom has skin (``geom_skin[g]`` >= 0, its skin
    index), the contact point is moved to that geom's surface (pos + n * dist / 2, n the
    normal pointing into the geom) and every taxel t of the geom within cutoff[t] of it gets
    a * exp(-d^2 inv2s2[t]). Each taxel's total is clipped to ``max_activation``. Taxel
    positions as in :func:`spread`.
    """
    for t in range(out.shape[0]):
        out[t] = 0.0
    for c in range(con_geom.shape[0]):
        g1, g2 = con_geom[c, 0], con_geom[c, 1]
        if not all_touchers and not (geom_toucher[g1] or geom_toucher[g2]):
            continue
        f = contact_normal_force(efc_force, con_adr[c], con_dim[c], pyramidal)
        if f <= 1e-9:
            continue
        if force_scale > 0.0:
            f = 1.0 - np.exp(-f / force_scale)
        for side in range(2):
            g = con_geom[c, side]
            k = geom_skin[g]
            if k < 0:
                continue
            sign = -1.0 if side == 0 else 1.0  # the frame's normal points from geom 1 to 2
            h = 0.5 * con_dist[c] * sign
            px = con_pos[c, 0] + h * con_frame[c, 0]
            py = con_pos[c, 1] + h * con_frame[c, 1]
            pz = con_pos[c, 2] + h * con_frame[c, 2]
            spread(
                xpos, xmat, taxel_body, taxel_pos, skin_start[k], skin_start[k + 1], px, py,
                pz, f, inv2s2, cutoff, out,
            )  # fmt: skip
    for t in range(out.shape[0]):
        if out[t] > max_activation:
            out[t] = max_activation


@njit(cache=True, nogil=True, _nrt=False)
def taxel_positions(xpos, xmat, taxel_body, taxel_pos, out):
    """World positions (n, 3) [m] of every taxel into ``out``: :func:`taxel_world` of each."""
    for t in range(taxel_body.shape[0]):
        x0, x1, x2 = taxel_world(xpos, xmat, taxel_body, taxel_pos, t)
        out[t, 0] = x0
        out[t, 1] = x1
        out[t, 2] = x2


@njit(cache=True, nogil=True, _nrt=False)
def hand_terms(sens, hands, reach, inv2s2, gate, own, out):
    """Each hand's own touch (H, n) into ``out`` from taxel positions ``sens`` (n, 3) and hand
    centres ``hands`` (H, 3) [m]: with g = max(0, |taxel - hand| - reach[h]), the gap beyond
    the sphere that holds hand h, ``exp(-g^2 inv2s2[t])`` if g <= ``gate`` and the taxel is
    not one of the hand's own (``own`` (H, n) bool), else 0
    (:class:`mjgoals.body.upper_body.touch.BodyTouch`)."""
    for h in range(hands.shape[0]):
        hx, hy, hz = hands[h, 0], hands[h, 1], hands[h, 2]
        r = reach[h]
        for t in range(sens.shape[0]):
            if own[h, t]:
                out[h, t] = 0.0
                continue
            dx, dy, dz = sens[t, 0] - hx, sens[t, 1] - hy, sens[t, 2] - hz
            g = np.sqrt(dx * dx + dy * dy + dz * dz) - r
            if g < 0.0:
                g = 0.0
            out[h, t] = np.exp(-g * g * inv2s2[t]) if g <= gate else 0.0
