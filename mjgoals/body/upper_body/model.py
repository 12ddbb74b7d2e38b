"""The seated infant upper body: its geometry, joints, skin, and its MuJoCo model (MjSpec).

Units: metres, kilograms, seconds, radians. World frame: x forward (the way the infant faces),
y to the infant's left, z up; the floor is z = 0. The body sits on the floor: a torso (belly
and chest) and two thighs fixed to the world in a seated pose, a head (fixed, or on a 2-joint
neck), and two arms of 5 hinge joints each (a 3-axis shoulder, an elbow, a wrist), ending in
capsule hands. Proportions follow an 18-month-old infant (the MIMo model's, rounded); joint
ranges are human ones; every source is in the model card, models/upper_body.md.

The model is built in code (:func:`build_spec`), like the planar body's
(:func:`mjgoals.body.model.build_spec`), and the default build ships as
``mjcf/upper_body.xml`` (``UPPER_BODY_XML``) so that a viewer can open it; a test keeps the
two equal. Regenerate the file with ``python -m mjgoals.body.upper_body.model``.

Every body part is one MuJoCo body with one collision geom (a capsule or a sphere); the head's
sphere carries two skin parts, ``face`` (its front) and ``head`` (the rest). Each taxel is a
site ``taxel_<part>_<k>`` whose local z axis is the skin's outward normal, with a one-value
MuJoCo ``user`` sensor ``touch_<part>_<k>`` that the touch layer fills (MuJoCo's own sensor
evaluation is disabled, as in the planar body).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjgoals.body.upper_body.skin import (
    Skin,
    capsule_points,
    capsule_signed_distance,
    quat_z_to,
    skin_of,
    sphere_points,
)

MJCF_DIR = Path(__file__).resolve().parent / "mjcf"
UPPER_BODY_XML = MJCF_DIR / "upper_body.xml"
"""The default build (``build_spec()``) as MJCF, shipped in the package."""

TIMESTEP = 0.002
"""MuJoCo timestep [s], as the planar body's."""

DEG = np.pi / 180.0


@dataclass(frozen=True)
class JointSpec:
    """One hinge joint: name, axis in its body's frame (right arm; the left mirrors it), range
    [rad], position-servo stiffness kp [N m / rad], torque limit [N m], armature [kg m^2]."""

    name: str
    axis: tuple[float, float, float]
    range: tuple[float, float]
    kp: float
    torque: float
    armature: float


# Arm joints, in chain order, for the RIGHT arm (a rotation axis mirrors through the
# sagittal plane y = 0 as (x, y, z) -> (-x, y, -z), so the same angle gives the mirrored
# posture on the left). Zero = the anatomical position: the arm hanging at the side, elbow
# straight, hand in line with the forearm. Ranges: adult active ROM (AAOS), see the model card.
ARM_JOINTS: tuple[JointSpec, ...] = (
    # flexion (+, arm forward and up) / extension (-, arm backward)
    JointSpec("shoulder_flex", (0.0, -1.0, 0.0), (-60 * DEG, 180 * DEG), 60.0, 4.0, 0.004),
    # abduction (+, arm out to the side) / adduction (-, across the body once flexed)
    JointSpec("shoulder_abd", (-1.0, 0.0, 0.0), (-45 * DEG, 180 * DEG), 60.0, 4.0, 0.004),
    # internal (+) / external (-) rotation about the upper arm's long axis
    JointSpec("shoulder_rot", (0.0, 0.0, 1.0), (-90 * DEG, 70 * DEG), 20.0, 2.0, 0.002),
    # elbow flexion (+)
    JointSpec("elbow", (0.0, -1.0, 0.0), (0.0, 150 * DEG), 25.0, 2.0, 0.002),
    # wrist flexion (+, toward the palm, i.e. medially at neutral forearm) / extension (-)
    JointSpec("wrist", (1.0, 0.0, 0.0), (-70 * DEG, 80 * DEG), 4.0, 0.5, 0.001),
)
NECK_JOINTS: tuple[JointSpec, ...] = (
    # rotation (+, face to the left) and flexion (+, chin down) / extension (-)
    JointSpec("neck_yaw", (0.0, 0.0, 1.0), (-80 * DEG, 80 * DEG), 40.0, 2.0, 0.004),
    JointSpec("neck_pitch", (0.0, 1.0, 0.0), (-60 * DEG, 50 * DEG), 40.0, 2.0, 0.004),
)
SIDES = ("left", "right")

# Geometry [m]. Capsules are (from, to, radius) in the parent body's frame.
SHOULDER = (0.0, 0.11, 0.235)  # left shoulder joint centre in the torso frame (right: y < 0)
UPPER_ARM_LENGTH = 0.108
FOREARM_LENGTH = 0.087  # elbow to wrist
UPPER_ARM = ((0.0, 0.0, 0.0), (0.0, 0.0, -UPPER_ARM_LENGTH), 0.024)
FOREARM = ((0.0, 0.0, 0.0), (0.0, 0.0, -0.075), 0.023)
HAND = ((0.0, 0.0, -0.02), (0.0, 0.0, -0.07), 0.022)  # wrist to fingertip: 0.092 m
BELLY = ((0.005, -0.035, 0.085), (0.005, 0.035, 0.085), 0.055)
CHEST = ((0.0, -0.04, 0.2), (0.0, 0.04, 0.2), 0.052)
THIGH = ((0.0, 0.05, 0.04), (0.17, 0.065, 0.04), 0.037)  # left; right: y < 0
NECK_PIVOT = (0.0, 0.0, 0.265)  # head body origin in the torso frame
HEAD_CENTRE = (0.01, 0.0, 0.065)  # in the head frame: 0.33 m above the floor
HEAD_RADIUS = 0.0735
FACE_HALF_ANGLE = 60 * DEG
"""The face is the part of the head sphere within this angle of straight ahead (+x)."""

MASSES = {"upper_arm": 0.27, "forearm": 0.185, "hand": 0.107, "head": 1.77}
"""kg (MIMo's segment masses, rounded). The torso and thighs are fixed: no mass needed."""

PARTS: tuple[str, ...] = (
    "head",
    "face",
    "chest",
    "belly",
    "left_upper_arm",
    "left_forearm",
    "left_hand",
    "right_upper_arm",
    "right_forearm",
    "right_hand",
    "left_thigh",
    "right_thigh",
)
"""Skin parts, in taxel order."""

PART_BODY = {p: ("head" if p == "face" else p) for p in PARTS}
"""The MuJoCo body each part's taxels ride on (one collision geom per body, same name)."""

SPACING: dict[str, float] = {
    "head": 0.035,
    "face": 0.018,
    "chest": 0.04,
    "belly": 0.04,
    "upper_arm": 0.035,
    "forearm": 0.03,
    "hand": 0.016,
    "thigh": 0.045,
}
"""Distance between neighbouring taxels [m] by part kind: denser on hands and face (the
density ranking of human two-point thresholds and innervation; models/upper_body.md)."""

HAND_BODIES = ("left_hand", "right_hand")
"""The touchers: their geoms (same names) are the hands of the touch layer."""
SKIN_SCALE_NUMERIC = "upper_body_skin_scale"
"""A MuJoCo custom numeric recording the build's ``skin_scale`` (so the spacing of a compiled
model's taxels can be read back, :func:`skin`)."""

SKIN_RGBA = (0.85, 0.65, 0.52, 1.0)
TAXEL_RGBA = (0.2, 0.3, 0.9, 0.8)
TAXEL_SIZE = 0.004
TAXEL_GROUP = 3  # hidden in a default viewer / render; renderers switch group 3 on


def part_kind(part: str) -> str:
    """``"left_upper_arm"`` -> ``"upper_arm"``: the key of a part in ``SPACING``."""
    for side in SIDES:
        if part.startswith(side + "_"):
            return part[len(side) + 1 :]
    return part


def mirror_axis(axis, side: str) -> tuple[float, float, float]:
    """A right-arm rotation axis (3,) as the ``side`` arm's: the left mirrors through y = 0."""
    x, y, z = axis
    return (x, y, z) if side == "right" else (-x, y, -z)


def mirror_point(p, side: str) -> tuple[float, float, float]:
    """A left-side point (3,) as the ``side`` one's (the right flips y)."""
    x, y, z = p
    return (x, y, z) if side == "left" else (x, -y, z)


def joint_names(*, neck: bool = False) -> tuple[str, ...]:
    """Joint (and actuator, and action) order: left arm, right arm, then the neck if any."""
    names = [f"{side}_{j.name}" for side in SIDES for j in ARM_JOINTS]
    if neck:
        names += [j.name for j in NECK_JOINTS]
    return tuple(names)


def joint_ranges(*, neck: bool = False) -> np.ndarray:
    """(n_joints, 2) float64 [lo, hi] ranges [rad] in :func:`joint_names` order."""
    rows = [j.range for _ in SIDES for j in ARM_JOINTS]
    if neck:
        rows += [j.range for j in NECK_JOINTS]
    return np.array(rows, dtype=np.float64)


def rest_posture(*, neck: bool = False) -> np.ndarray:
    """(n_joints,) rest angles [rad]: arms a little forward and out, elbows bent, hands in
    front of the belly and above the thighs, touching nothing (a test checks)."""
    arm = np.array([25 * DEG, 20 * DEG, 0.0, 70 * DEG, 0.0])
    rest = np.concatenate([arm, arm])
    return np.concatenate([rest, np.zeros(len(NECK_JOINTS))]) if neck else rest


def _add_capsule(body, name: str, cap, *, mass: float = 0.0, rgba=SKIN_RGBA):
    a, b, r = cap
    g = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CAPSULE)
    g.fromto = np.array([*a, *b], dtype=np.float64)
    g.size = np.array([r, 0.0, 0.0])
    g.rgba = np.array(rgba)
    if mass > 0:
        g.mass = mass
    return g


def _add_joint(body, spec: JointSpec, name: str, side: str | None):
    axis = spec.axis if side is None else mirror_axis(spec.axis, side)
    j = body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE)
    j.axis = np.array(axis, dtype=np.float64)
    j.range = np.array(spec.range)
    j.armature = spec.armature
    j.solref_limit = np.array([0.004, 1.0])  # stiff limits, as the planar body's
    j.solimp_limit = np.array([0.95, 0.99, 0.001, 0.5, 2.0])
    return j


def _set_contact_params(spec: mujoco.MjSpec) -> None:
    for g in spec.geoms:
        if g.contype or g.conaffinity:
            g.condim = 3
            g.friction = np.array([1.0, 0.005, 0.0001])
            g.solref = np.array([0.004, 1.0])
            g.solimp = np.array([0.95, 0.99, 0.001, 0.5, 2.0])


def _build_bodies(spec: mujoco.MjSpec, *, neck: bool, thighs: bool) -> list[tuple[str, JointSpec]]:
    """Add the kinematic tree; returns (joint name, spec) in actuator order."""
    world = spec.worldbody
    torso = world.add_body(name="torso")
    chest = torso.add_body(name="chest")
    _add_capsule(chest, "chest", CHEST)
    belly = torso.add_body(name="belly")
    _add_capsule(belly, "belly", BELLY)
    neck_visual = _add_capsule(torso, "neck_visual", ((0, 0, 0.24), (0, 0, 0.285), 0.032))
    neck_visual.contype = neck_visual.conaffinity = 0
    neck_visual.group = 1
    neck_visual.mass = 0.0
    if thighs:
        for side in SIDES:
            thigh = torso.add_body(name=f"{side}_thigh")
            a, b, r = THIGH
            _add_capsule(thigh, f"{side}_thigh", (mirror_point(a, side), mirror_point(b, side), r))
    head = torso.add_body(name="head", pos=np.array(NECK_PIVOT))
    actuated: list[tuple[str, JointSpec]] = []
    g = head.add_geom(name="head", type=mujoco.mjtGeom.mjGEOM_SPHERE)
    g.pos = np.array(HEAD_CENTRE)
    g.size = np.array([HEAD_RADIUS, 0.0, 0.0])
    g.rgba = np.array(SKIN_RGBA)
    g.mass = MASSES["head"]
    neck_actuated = []
    if neck:
        head.gravcomp = 1.0
        for j in NECK_JOINTS:
            _add_joint(head, j, j.name, None)
            neck_actuated.append((j.name, j))
    for side in SIDES:
        upper = torso.add_body(name=f"{side}_upper_arm", pos=np.array(mirror_point(SHOULDER, side)))
        fore = upper.add_body(name=f"{side}_forearm", pos=np.array([0.0, 0.0, -UPPER_ARM_LENGTH]))
        hand = fore.add_body(name=f"{side}_hand", pos=np.array([0.0, 0.0, -FOREARM_LENGTH]))
        owners = (upper, upper, upper, fore, hand)
        for body in (upper, fore, hand):
            body.gravcomp = 1.0  # the arm's muscles carry its weight: gravity loads no joint
        for body, j in zip(owners, ARM_JOINTS, strict=True):
            name = f"{side}_{j.name}"
            _add_joint(body, j, name, side)
            actuated.append((name, j))
        _add_capsule(upper, f"{side}_upper_arm", UPPER_ARM, mass=MASSES["upper_arm"])
        _add_capsule(fore, f"{side}_forearm", FOREARM, mass=MASSES["forearm"])
        _add_capsule(hand, f"{side}_hand", HAND, mass=MASSES["hand"], rgba=(0.8, 0.55, 0.45, 1))
    # the shoulders overlap the chest and the head sits on it: parent-child pairs never collide
    # (MuJoCo does not filter pairs with a body welded to the world by itself)
    for side in SIDES:
        spec.add_exclude(bodyname1="chest", bodyname2=f"{side}_upper_arm")
        spec.add_exclude(bodyname1="torso", bodyname2=f"{side}_upper_arm")
    if neck:
        spec.add_exclude(bodyname1="chest", bodyname2="head")
    return actuated + neck_actuated


def _add_actuators(spec: mujoco.MjSpec, actuated) -> None:
    for name, j in actuated:
        act = spec.add_actuator(name=name, target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=j.kp, dampratio=1.0)
        act.ctrlrange = np.array(j.range)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = np.array([-j.torque, j.torque])
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


def _add_scene(spec: mujoco.MjSpec) -> None:
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.visual.headlight.ambient = np.array([0.4, 0.4, 0.4])
    spec.visual.headlight.diffuse = np.array([0.6, 0.6, 0.6])
    spec.visual.headlight.specular = np.array([0.0, 0.0, 0.0])
    spec.visual.map.znear = 0.01
    spec.stat.center = np.array([0.05, 0.0, 0.2])
    spec.stat.extent = 0.6
    world = spec.worldbody
    light = world.add_light(name="key", pos=np.array([0.6, 0.3, 1.2]))
    light.dir = -np.array([0.6, 0.3, 1.2]) / np.linalg.norm([0.6, 0.3, 1.2])
    light.castshadow = False
    floor = world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE)
    floor.size = np.array([1.0, 1.0, 0.05])
    floor.rgba = np.array([0.93, 0.93, 0.93, 1.0])
    floor.contype = floor.conaffinity = 0
    for name, pos, target in (
        ("front", (0.62, 0.0, 0.36), (0.06, 0.0, 0.17)),
        ("front_left", (0.5, 0.42, 0.42), (0.05, 0.0, 0.17)),
    ):
        cam = world.add_camera(name=name, pos=np.array(pos))
        z = np.array(pos) - np.array(target)
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 0.0, 1.0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        cam.alt.xyaxes = np.concatenate([x, y])
        cam.fovy = 50.0
    _add_body_camera(world)


BODY_CAMERA = "body"
"""The fixed camera of the body interface (``UpperBodyBody.camera``): in front, to the
infant's right and above, looking at the belly, so that both arms, both hands and the skin of
the front of the body are in view at 1280 x 720."""
BODY_CAMERA_POS = (0.75, -0.28, 0.52)
BODY_CAMERA_TARGET = (0.04, 0.0, 0.17)


def _add_body_camera(world) -> None:
    pos = np.array(BODY_CAMERA_POS)
    z = pos - np.array(BODY_CAMERA_TARGET)  # a camera looks along its -z axis
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).ravel())
    cam = world.add_camera(name=BODY_CAMERA, pos=pos, quat=quat)
    cam.fovy = 45.0


@dataclass(frozen=True)
class TaxelLayout:
    """Where the taxels go: for each taxel its part, body, position and outward normal in its
    body's frame [m]. Arrays are (n,), (n, 3)."""

    part: np.ndarray  # (n,) int: index into PARTS
    pos: np.ndarray  # (n, 3) float64
    normal: np.ndarray  # (n, 3) float64


def _geom_points(model: mujoco.MjModel, gid: int, spacing: float, pole=None):
    """Skin points of geom ``gid`` in its body's frame: (positions (n, 3), normals (n, 3))."""
    size = model.geom_size[gid]
    if model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CAPSULE:
        p, n = capsule_points(size[0], size[1], spacing)
    elif model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_SPHERE:
        p, n = sphere_points(size[0], spacing, pole)
    else:
        raise ValueError(f"skin geoms must be capsules or spheres: geom {gid}")
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[gid])
    rot = rot.reshape(3, 3)
    return p @ rot.T + model.geom_pos[gid], n @ rot.T


def _fixed_geoms(model: mujoco.MjModel) -> list[int]:
    """Collision geoms of bodies welded to the world (they never move relative to each other)."""
    return [
        g
        for g in range(model.ngeom)
        if model.body_weldid[model.geom_bodyid[g]] == 0
        and (model.geom_contype[g] or model.geom_conaffinity[g])
        and model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE
    ]


def layout_taxels(model: mujoco.MjModel, *, skin_scale: float = 1.0) -> TaxelLayout:
    """Spread taxels over every part of a compiled skinless model (``build_spec(skin=False)``):
    ``SPACING[kind] * skin_scale`` apart, dropping points buried for good inside another
    world-fixed geom (the chest in the belly, the thighs in the belly)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    fixed = _fixed_geoms(model)
    parts, positions, normals = [], [], []
    head_points = {}
    for k, part in enumerate(PARTS):
        body = PART_BODY[part]
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, body)
        spacing = SPACING[part_kind(part)] * skin_scale
        if body == "head":
            p, n = _geom_points(model, gid, spacing, pole=(1.0, 0.0, 0.0))
            facing = n[:, 0] > np.cos(FACE_HALF_ANGLE)  # the body frame faces +x at rest
            keep = facing if part == "face" else ~facing
            p, n = p[keep], n[keep]
            head_points[part] = len(p)
        else:
            p, n = _geom_points(model, gid, spacing)
        if gid in fixed:  # drop points inside another world-fixed geom
            bid = model.geom_bodyid[gid]
            world = p @ data.xmat[bid].reshape(3, 3).T + data.xpos[bid]
            buried = np.zeros(len(p), dtype=bool)
            for other in fixed:
                if other == gid:
                    continue
                a, b, r = geom_segment(model, data, other)
                buried |= capsule_signed_distance(world, a, b, r) < 0.002
            p, n = p[~buried], n[~buried]
        parts.append(np.full(len(p), k))
        positions.append(p)
        normals.append(n)
    return TaxelLayout(np.concatenate(parts), np.concatenate(positions), np.concatenate(normals))


def geom_segment(model: mujoco.MjModel, data: mujoco.MjData, gid: int):
    """(a (3,), b (3,), radius) of a capsule or sphere geom in world coordinates (a sphere's
    segment has a == b), from ``data``'s current kinematics."""
    c = data.geom_xpos[gid]
    axis = data.geom_xmat[gid].reshape(3, 3)[:, 2]
    half = model.geom_size[gid, 1] if model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
    return c - half * axis, c + half * axis, float(model.geom_size[gid, 0])


def taxel_site_name(part: str, k: int) -> str:
    """The site of the ``k``-th taxel of ``part``."""
    return f"taxel_{part}_{k}"


def touch_sensor_name(part: str, k: int) -> str:
    """The ``user`` sensor of the ``k``-th taxel of ``part`` (one value, filled by the touch
    layer)."""
    return f"touch_{part}_{k}"


def _add_skin(spec: mujoco.MjSpec, layout: TaxelLayout) -> None:
    counts = dict.fromkeys(PARTS, 0)
    for part_index, pos, normal in zip(layout.part, layout.pos, layout.normal, strict=True):
        part = PARTS[part_index]
        k = counts[part]
        counts[part] += 1
        site = spec.body(PART_BODY[part]).add_site(name=taxel_site_name(part, k))
        site.type = mujoco.mjtGeom.mjGEOM_SPHERE
        site.pos = pos
        site.quat = quat_z_to(normal)
        site.size = np.array([TAXEL_SIZE, 0.0, 0.0])
        site.rgba = np.array(TAXEL_RGBA)
        site.group = TAXEL_GROUP
        spec.add_sensor(
            name=touch_sensor_name(part, k),
            type=mujoco.mjtSensor.mjSENS_USER,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=site.name,
            dim=1,
            datatype=mujoco.mjtDataType.mjDATATYPE_POSITIVE,
            needstage=mujoco.mjtStage.mjSTAGE_POS,
        )


def build_spec(
    *, neck: bool = False, thighs: bool = True, skin: bool = True, skin_scale: float = 1.0
) -> mujoco.MjSpec:
    """The upper body as an MjSpec.

    ``neck``: a 2-joint actuated neck (yaw, pitch) instead of a fixed head. ``thighs``: the two
    thighs, fixed in a seated pose (more skin to touch). ``skin``: add the taxel sites and
    their ``touch_*`` user sensors. ``skin_scale`` multiplies every taxel spacing (1 = the
    model card's densities; 0.7 doubles the taxel count).
    """
    if not skin_scale > 0:
        raise ValueError(f"skin_scale must be > 0, got {skin_scale!r}")
    if not thighs and skin:
        raise ValueError("the skin covers the thighs: build without skin to drop them")
    spec = mujoco.MjSpec()
    spec.modelname = "mjgoals_upper_body"
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    actuated = _build_bodies(spec, neck=neck, thighs=thighs)
    _set_contact_params(spec)
    _add_actuators(spec, actuated)
    spec.nuserdata = len(actuated)  # the servo's previous targets (sim.UpperBody)
    _add_scene(spec)
    if skin:
        layout = layout_taxels(spec.copy().compile(), skin_scale=skin_scale)
        _add_skin(spec, layout)
        spec.add_numeric(name=SKIN_SCALE_NUMERIC, data=[float(skin_scale)], size=1)
    return spec


def build_model(
    *, neck: bool = False, thighs: bool = True, skin: bool = True, skin_scale: float = 1.0
) -> mujoco.MjModel:
    """Compile :func:`build_spec` (same arguments)."""
    return build_spec(neck=neck, thighs=thighs, skin=skin, skin_scale=skin_scale).compile()


def skin(model: mujoco.MjModel) -> Skin:
    """The taxels of a compiled upper-body model (:class:`mjgoals.body.upper_body.skin.Skin`):
    part, body, position and outward normal in its body's frame, spacing, sensordata slice."""
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, SKIN_SCALE_NUMERIC)
    if nid < 0:
        raise ValueError("not an upper-body model with skin (no skin_scale numeric)")
    scale = float(model.numeric_data[model.numeric_adr[nid]])
    return skin_of(model, PARTS, lambda part: SPACING[part_kind(part)] * scale)


def write_xml(path: str | Path = UPPER_BODY_XML) -> Path:
    """Write the default build as MJCF to ``path`` (the shipped ``upper_body.xml``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = (
        "<!-- Generated by `python -m mjgoals.body.upper_body.model` from "
        "mjgoals/body/upper_body/model.py (do not edit by hand). Model card: "
        "models/upper_body.md. -->\n"
    )
    path.write_text(header + build_spec().to_xml())
    return path


if __name__ == "__main__":
    print(write_xml())
