"""Where the upper body's taxels sit: points spread evenly over capsule and sphere surfaces,
and the skin of a compiled model (:func:`skin_of`).

Plain numpy, run once when the model is built (``mjgoals.body.upper_body.model.build_spec``).
Every function returns positions and outward unit normals in the geom's own frame (MuJoCo's
convention: a capsule's axis is its local z, centred on the origin), in metres. Points are laid
on rings: around a capsule's cylinder at ``spacing`` along the axis and around it, and on
latitude rings of a hemisphere or sphere at ``spacing`` of arc length, so that neighbouring
taxels are about ``spacing`` apart everywhere (models/upper_body.md, "Skin").
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


def _ring(radius: float, spacing: float, phase: float) -> np.ndarray:
    """Angles (m,) of ``m = max(1, round(2 pi radius / spacing))`` points on a circle."""
    m = max(1, round(2.0 * np.pi * radius / spacing))
    return phase + 2.0 * np.pi * np.arange(m) / m


def _cap_rings(radius: float, spacing: float, n_lat: int) -> list[tuple[float, np.ndarray]]:
    """(colatitude [rad], ring angles) of the rings of a spherical cap of ``n_lat`` rings from
    its pole down to colatitude pi/2 (one hemisphere), each ring at ``spacing`` around."""
    rings = []
    for j in range(n_lat):
        theta = (j + 0.5) * (0.5 * np.pi) / n_lat
        rings.append((theta, _ring(radius * np.sin(theta), spacing, 0.5 * (j % 2) * spacing)))
    return rings


def capsule_points(radius: float, half_length: float, spacing: float) -> tuple[np.ndarray, ...]:
    """Taxel points on a capsule of ``radius`` and cylinder ``half_length`` (its axis the local
    z axis, centred on the origin), about ``spacing`` apart [m].

    Returns (positions (n, 3), outward unit normals (n, 3)) in the geom frame.
    """
    if not (radius > 0 and half_length >= 0 and spacing > 0):
        raise ValueError(f"bad capsule {radius=}, {half_length=}, {spacing=}")
    pos, nrm = [], []
    length = 2.0 * half_length
    n_rings = max(1, round(length / spacing)) if length > 0 else 0
    for k in range(n_rings):
        z = -half_length + (k + 0.5) * length / n_rings
        for a in _ring(radius, spacing, 0.5 * (k % 2) * spacing / radius):
            n = np.array([np.cos(a), np.sin(a), 0.0])
            pos.append(radius * n + [0.0, 0.0, z])
            nrm.append(n)
    n_lat = max(1, round(0.5 * np.pi * radius / spacing))
    for sign in (1.0, -1.0):
        for theta, angles in _cap_rings(radius, spacing, n_lat):
            for a in angles:
                n = np.array(
                    [np.sin(theta) * np.cos(a), np.sin(theta) * np.sin(a), sign * np.cos(theta)]
                )
                pos.append(radius * n + [0.0, 0.0, sign * half_length])
                nrm.append(n)
    return np.array(pos), np.array(nrm)


def sphere_points(radius: float, spacing: float, pole) -> tuple[np.ndarray, np.ndarray]:
    """Taxel points on a sphere of ``radius`` centred on the origin, about ``spacing`` apart,
    on latitude rings around the unit direction ``pole`` (3,).

    Returns (positions (n, 3), outward unit normals (n, 3)) in the geom frame, and the rings run
    from the pole outward, so that ``normals @ pole`` tells how far from the pole a point is.
    """
    if not (radius > 0 and spacing > 0):
        raise ValueError(f"bad sphere {radius=}, {spacing=}")
    p = np.asarray(pole, dtype=np.float64)
    p = p / np.linalg.norm(p)
    # an orthonormal frame (u, v, p)
    helper = np.array([0.0, 0.0, 1.0]) if abs(p[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, p)
    u /= np.linalg.norm(u)
    v = np.cross(p, u)
    n_lat = max(2, round(np.pi * radius / spacing))
    nrm = []
    for j in range(n_lat):
        theta = (j + 0.5) * np.pi / n_lat
        for a in _ring(radius * np.sin(theta), spacing, 0.5 * (j % 2) * spacing):
            nrm.append(np.sin(theta) * (np.cos(a) * u + np.sin(a) * v) + np.cos(theta) * p)
    normals = np.array(nrm)
    return radius * normals, normals


def capsule_signed_distance(points, a, b, radius: float) -> np.ndarray:
    """Signed distance [m] of ``points`` (n, 3) to the surface of the capsule with segment
    ``a``-``b`` (3,) and ``radius``: negative inside. A sphere is a capsule with a == b."""
    pts = np.asarray(points, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    ab = np.asarray(b, dtype=np.float64) - a
    ll = float(ab @ ab)
    t = np.zeros(len(pts)) if ll == 0.0 else np.clip((pts - a) @ ab / ll, 0.0, 1.0)
    return np.linalg.norm(pts - (a + t[:, None] * ab), axis=1) - radius


def quat_z_to(normal) -> np.ndarray:
    """Unit quaternion (w, x, y, z) (4,) rotating the z axis onto the unit vector ``normal``
    (3,): a taxel site's orientation, so that its local z axis is the skin's outward normal."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    w = 1.0 + n[2]
    if w < 1e-12:  # pointing straight down: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -n[1], n[0], 0.0])
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class Skin:
    """The taxels of a compiled upper-body model, in sensor order (n taxels).

    ``names`` (n,) the ``touch_<part>_<k>`` sensor names; ``parts`` the part names and
    ``part`` (n,) each taxel's index into them; ``site`` (n,) and ``body`` (n,) MuJoCo ids;
    ``pos`` (n, 3) [m] and ``normal`` (n, 3) (unit, outward) in the taxel's body frame;
    ``spacing`` (n,) [m] the part's taxel spacing; ``sensordata`` the slice of
    ``data.sensordata`` holding the touch sensors (contiguous, in this order).
    """

    names: tuple[str, ...]
    parts: tuple[str, ...]
    part: np.ndarray
    site: np.ndarray
    body: np.ndarray
    pos: np.ndarray
    normal: np.ndarray
    spacing: np.ndarray
    sensordata: slice

    @property
    def n(self) -> int:
        """Number of taxels."""
        return len(self.names)

    def counts(self) -> dict[str, int]:
        """Taxels per part."""
        return {p: int((self.part == k).sum()) for k, p in enumerate(self.parts)}


def skin_of(model: mujoco.MjModel, parts, spacing_of) -> Skin:
    """Read the skin of a compiled model: every ``touch_<part>_<k>`` user sensor, on its
    ``taxel_<part>_<k>`` site. ``parts``: the part names in order; ``spacing_of(part)`` [m]."""
    names, part, site, adr = [], [], [], []
    index = {p: k for k, p in enumerate(parts)}
    for s in range(model.nsensor):
        name = model.sensor(s).name
        if not name.startswith("touch_"):
            continue
        p = name[len("touch_") :].rsplit("_", 1)[0]
        if p not in index or model.sensor_objtype[s] != mujoco.mjtObj.mjOBJ_SITE:
            raise ValueError(f"touch sensor {name!r} is not on a taxel site of a known part")
        names.append(name)
        part.append(index[p])
        site.append(int(model.sensor_objid[s]))
        adr.append(int(model.sensor_adr[s]))
    if not names:
        raise ValueError("the model has no touch_* sensors (built with skin=False?)")
    if adr != list(range(adr[0], adr[0] + len(adr))):
        raise ValueError("the touch sensors are not contiguous in sensordata")
    site_ids = np.array(site, dtype=np.int64)
    normals = np.empty((len(site_ids), 3))
    for k, s in enumerate(site_ids):
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.site_quat[s])
        normals[k] = rot.reshape(3, 3)[:, 2]
    part_arr = np.array(part, dtype=np.int64)
    return Skin(
        names=tuple(names),
        parts=tuple(parts),
        part=part_arr,
        site=site_ids,
        body=model.site_bodyid[site_ids].astype(np.int64),
        pos=model.site_pos[site_ids].copy(),
        normal=normals,
        spacing=np.array([spacing_of(parts[k]) for k in part_arr]),
        sensordata=slice(adr[0], adr[0] + len(adr)),
    )
