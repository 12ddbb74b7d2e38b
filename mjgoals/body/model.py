"""Geometry of the body and construction of its MuJoCo model.

Units: lengths are in link lengths (1 model unit = 1 link), angles in radians.
The body lies in the horizontal x-y plane of the MuJoCo world, with x to the right and y up in
the body plane; world coordinates (x, y) *are* the body-plane coordinates. The torso runs from
(-1, 0) to (1, 0), the shoulders are at (-1, 0) and (1, 0).

Body line (8 points, 7 segments, total arc length 8):
``[L hand, L elbow2, L elbow1, L shoulder, R shoulder, R elbow1, R elbow2, R hand]``.
Sensor ``i`` sits at arc length ``s_i`` measured from the left hand tip.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjgoals.body.kinematics import body_line_into

MODELS_DIR = Path(__file__).resolve().parent / "mjcf"
"""Directory holding ``body.xml`` and ``scene.xml``: inside the package, so that every install
(editable, ``pip install .``, a wheel) has them; the model card is ``models/README.md``."""

BODY_XML = MODELS_DIR / "body.xml"
SCENE_XML = MODELS_DIR / "scene.xml"

JOINT_NAMES: tuple[str, ...] = (
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
)
"""Joint (and actuator, and action) order."""

N_JOINTS = 6
N_SENSORS = 30
BODY_LENGTH = 8.0

_ARM_RANGES = np.array([[0.0, 1.4 * np.pi], [0.0, 1.2 * np.pi], [0.0, 1.2 * np.pi]])
JOINT_RANGES: np.ndarray = np.concatenate([_ARM_RANGES, _ARM_RANGES])
"""(6, 2) float64 array of [lo, hi] joint limits in radians, in ``JOINT_NAMES`` order."""
JOINT_RANGES.setflags(write=False)
_LO = np.ascontiguousarray(JOINT_RANGES[:, 0])
_HI = np.ascontiguousarray(JOINT_RANGES[:, 1])

MAX_TARGET_SPEED = 12.0
"""rad/s: the fastest the servo's commanded target moves (a target jump is a ramp); the
``slewmax`` of every servo (:func:`set_servo`)."""
MAX_SERVO_ERROR = 0.25
"""rad: the planar body's servo never pulls a joint with more than kp x 0.25 rad (its
``forcerange``, :func:`set_servo`). This bounds the servo's torque steps, hence how fast one
joint's torque can fling the next joint of its arm into a limit (models/README.md, "Joint
limits")."""

REST_POSTURE = np.zeros(N_JOINTS)
"""theta = 0: both arms straight out along the x axis."""

REACH: tuple[tuple[float, float], tuple[float, float]] = ((-4.0, -3.0), (4.0, 3.0))
"""((x_min, y_min), (x_max, y_max)) of every body point: each arm (3 links) reaches 3 link
units around its shoulder at (-1, 0) / (1, 0)."""

CONTACT_POLICIES = ("none", "hands", "all")
DEFAULT_CONTACTS = "hands"
"""Default contact policy, chosen by measurement (see models/README.md)."""

SENSOR_LAYOUTS = ("uniform", "uneven", "uneven_text")

HAND_SITES = ("left_hand", "right_hand")
HAND_GEOMS = ("left_hand", "right_hand")

# Segments of the body line: (body name, arc length at start, arc length at end,
# local x at start, local x at end). The torso lives on the world body.
_SEGMENTS = (
    ("left_distal", 0.0, 1.0, 1.0, 0.0),
    ("left_middle", 1.0, 2.0, 1.0, 0.0),
    ("left_upper", 2.0, 3.0, 1.0, 0.0),
    ("world", 3.0, 5.0, -1.0, 1.0),
    ("right_upper", 5.0, 6.0, 0.0, 1.0),
    ("right_middle", 6.0, 7.0, 0.0, 1.0),
    ("right_distal", 7.0, 8.0, 0.0, 1.0),
)


def sensor_name(i: int) -> str:
    """Name of sensor ``i``'s site."""
    return f"sensor_{i:02d}"


def touch_sensor_name(i: int) -> str:
    """Name of sensor ``i``'s MuJoCo ``user`` sensor (1 value, filled by the touch layer)."""
    return f"touch_{i:02d}"


def sensor_arclengths(layout: str = "uniform", n: int = N_SENSORS) -> np.ndarray:
    """Arc lengths of the ``n`` sensors along the body line, in [0, 8], from the left hand tip.

    ``"uniform"``: ``8 * i / (n - 1)`` (the authors' code, sensor 0 = left hand tip, sensor
    ``n-1`` = right hand tip).

    ``"uneven"``: the layout of the paper's Figs. 11/12 as the figure scripts actually plot it
    (the authors' R plotting scripts' list): half of the sensors evenly over normalised positions
    [0, 0.75], the other half evenly over (0.75, 1]; for n = 30: 15 sensors at
    0, 0.0536, ..., 0.75 and 15 at 0.7667, ..., 1.0 (spacing 1/60). We chose the R list because
    it is what drew the published figures; the paper's prose ("one third of the sensors in the
    first two thirds of the body, two thirds in the last third") contradicts it and is available
    as ``"uneven_text"`` (n/3 sensors evenly over [0, 2/3), 2n/3 evenly over [2/3, 1]). Both
    crowd sensors onto the right arm's distal part.

    Returns a (n,) float64 array, increasing, first 0 and last 8.
    """
    if layout == "uniform":
        return BODY_LENGTH * np.arange(n) / (n - 1)
    if layout == "uneven":
        n1 = n // 2
        n2 = n - n1
        first = np.linspace(0.0, 0.75, n1)
        second = 0.75 + (np.arange(1, n2 + 1) / n2) * 0.25
        return BODY_LENGTH * np.concatenate([first, second])
    if layout == "uneven_text":
        n1 = n // 3
        first = np.linspace(0.0, 2.0 / 3.0, n1, endpoint=False)
        second = np.linspace(2.0 / 3.0, 1.0, n - n1)
        return BODY_LENGTH * np.concatenate([first, second])
    raise ValueError(f"unknown sensor layout {layout!r}; expected one of {SENSOR_LAYOUTS}")


def sensor_placement(arclength: float) -> tuple[str, float]:
    """(body name, local x) of the body-line point at ``arclength`` (a joint point goes to the
    segment that ends there; the torso's points go on the world body)."""
    s = float(arclength)
    if not 0.0 <= s <= BODY_LENGTH:
        raise ValueError(f"arc length {s} outside [0, {BODY_LENGTH}]")
    for body, s0, s1, x0, x1 in _SEGMENTS:
        if s <= s1 or body == "right_distal":
            t = (s - s0) / (s1 - s0)
            return body, x0 + t * (x1 - x0)
    raise AssertionError("unreachable")


def clip_angles(angles) -> np.ndarray:
    """Clip (6,) angles [rad] to ``JOINT_RANGES``."""
    a = np.asarray(angles, dtype=np.float64)
    return np.minimum(np.maximum(a, JOINT_RANGES[:, 0]), JOINT_RANGES[:, 1])


def forward_kinematics(angles) -> np.ndarray:
    """Closed-form forward kinematics of the body (docs/model.md, "The body, as the agent sees it").

    angles: (6,) radians in ``JOINT_NAMES`` order; clipped to ``JOINT_RANGES`` first.
    Returns the (8, 2) body-line points [L hand, L elbow2, L elbow1, L shoulder, R shoulder,
    R elbow1, R elbow2, R hand] in body-plane link-length units, computed by the one kinematics
    kernel (:func:`mjgoals.body.kinematics.body_line_into`) that every path of the package uses.
    """
    a = np.ascontiguousarray(angles, dtype=np.float64)
    if a.shape != (N_JOINTS,):
        raise ValueError(f"a posture must be {N_JOINTS} joint angles [rad], got shape {a.shape}")
    pts = np.empty((8, 2))
    body_line_into(a, _LO, _HI, pts)
    return pts


def chain_points_at(points: np.ndarray, arclengths) -> np.ndarray:
    """Points at the given arc lengths along an (8, 2) body line (linear interpolation).

    Returns (len(arclengths), 2)."""
    s = np.asarray(arclengths, dtype=np.float64)
    starts = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 6.0, 7.0])
    lens = np.array([1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0])
    idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, 6)
    t = (s - starts[idx]) / lens[idx]
    return points[idx] + t[:, None] * (points[idx + 1] - points[idx])


def sensor_positions_fk(angles, layout: str = "uniform", n: int = N_SENSORS) -> np.ndarray:
    """(n, 2) closed-form sensor positions for a posture (see ``forward_kinematics``)."""
    return chain_points_at(forward_kinematics(angles), sensor_arclengths(layout, n))


def set_servo(
    spec: mujoco.MjSpec,
    joint: str,
    *,
    kp: float,
    kv: float,
    ctrlrange,
    max_error: float | None = None,
    force_limit: float | None = None,
    max_speed: float = MAX_TARGET_SPEED,
) -> mujoco.MjsActuator:
    """Make the actuator named ``joint`` (on the joint of that name) the body's position servo,
    in MuJoCo itself, so that ``mj_step`` with the target angles as ``ctrl`` is the body's
    physics step (models/README.md, "The servo"):

    * MuJoCo's ``pid`` actuator with one input, the target angle [rad] (``input="pos"``),
      clamped to ``ctrlrange`` (2,) [rad], integral off;
    * ``slewmax = max_speed`` [rad/s]: the commanded target (the actuator's one activation,
      ``data.act``) moves toward the target at most ``max_speed``, so a target jump is a ramp;
    * force = kp [N m/rad] x (commanded target - joint angle) - kv [N m s/rad] x joint speed,
      bounded in one of two ways (give exactly one):

      - ``max_error`` [rad] (the planar body): the pull is at most kp x ``max_error``
        (``forcerange``), i.e. the servo never pulls toward a point more than ``max_error``
        from the joint; the damping kv is on the joint itself, outside that bound;
      - ``force_limit`` [N m] (the upper body's motors): the whole force, damping included,
        is at most ``force_limit`` (``forcerange``); kv is the actuator's.

    Either way the damping is integrated implicitly by the ``implicitfast`` integrator.
    Returns the actuator (added if the spec has none of that name)."""
    if (max_error is None) == (force_limit is None):
        raise ValueError("give exactly one of max_error and force_limit")
    act = spec.actuator(joint)
    if act is None:
        act = spec.add_actuator(name=joint, target=joint)
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.target = joint
    in_actuator = force_limit is not None
    act.set_to_pid(
        kp=kp,
        kv=kv if in_actuator else 0.0,
        slewmax=max_speed,
        ctrlspec=int(mujoco.mjtCtrlInput.mjINPUT_POS),
    )
    act.ctrlrange = np.asarray(ctrlrange, dtype=np.float64)
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    bound = force_limit if in_actuator else kp * max_error
    act.forcerange = np.array([-bound, bound])
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    # linear viscous damping on the joint (the planar body) or none there (the upper body)
    spec.joint(joint).damping = np.array([0.0 if in_actuator else kv, 0.0, 0.0])
    return act


def _apply_contact_policy(spec: mujoco.MjSpec, contacts: str) -> None:
    """Set contype/conaffinity of the body's geoms.

    ``"none"``: no collisions at all. ``"hands"``: the hand spheres collide with every link,
    with the torso and with each other; links do not collide with links (arms may cross each
    other, as in the authors' code). ``"all"``: every pair of non-adjacent geoms collides
    (shoulder links vs the world-fixed torso are excluded in body.xml).
    """
    if contacts not in CONTACT_POLICIES:
        raise ValueError(f"unknown contact policy {contacts!r}; expected one of {CONTACT_POLICIES}")
    for geom in spec.geoms:
        if geom.name == "floor" or geom.name.endswith("_visual"):
            continue  # rendering-only geoms never collide
        is_hand = geom.name in HAND_GEOMS
        if contacts == "none":
            geom.contype, geom.conaffinity = 0, 0
        elif contacts == "all":
            geom.contype, geom.conaffinity = 1, 1
        elif is_hand:
            geom.contype, geom.conaffinity = 2, 3
        else:
            geom.contype, geom.conaffinity = 1, 2


def check_n_sensors(n_sensors: int) -> int:
    """``n_sensors`` as an int, or a ValueError if it is not an integer in [4, 100]."""
    if isinstance(n_sensors, bool) or not isinstance(n_sensors, int | np.integer):
        raise ValueError(f"n_sensors must be an integer, got {n_sensors!r}")
    if not 4 <= int(n_sensors) <= 100:
        raise ValueError(f"n_sensors must be in [4, 100], got {n_sensors}")
    return int(n_sensors)


def build_spec(
    sensor_layout: str = "uniform",
    contacts: str = DEFAULT_CONTACTS,
    xml_path: str | Path = SCENE_XML,
    *,
    n_sensors: int = N_SENSORS,
) -> mujoco.MjSpec:
    """Load ``xml_path`` as an MjSpec, re-place the sensor sites for ``sensor_layout`` (each on
    the body it rides on; ``n_sensors`` of them, 30 in the paper), give each its ``user`` touch
    sensor, and apply the contact policy."""
    n = check_n_sensors(n_sensors)
    arclengths = sensor_arclengths(sensor_layout, n)  # validates the layout name
    spec = mujoco.MjSpec.from_file(str(xml_path))
    template = spec.site(sensor_name(0))
    size, rgba, group = np.array(template.size), np.array(template.rgba), template.group
    for site in [s for s in spec.sites if s.name.startswith("sensor_")]:
        spec.delete(site)
    for sensor in [s for s in spec.sensors if s.name.startswith("touch_")]:
        spec.delete(sensor)
    for i, s in enumerate(arclengths):
        body_name, x = sensor_placement(s)
        body = spec.worldbody if body_name == "world" else spec.body(body_name)
        site = body.add_site(name=sensor_name(i), pos=[x, 0.0, 0.0])
        site.type = mujoco.mjtGeom.mjGEOM_SPHERE
        site.size, site.rgba, site.group = size, rgba, group
    for i in range(n):
        spec.add_sensor(
            name=touch_sensor_name(i),
            type=mujoco.mjtSensor.mjSENS_USER,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=sensor_name(i),
            dim=1,
            datatype=mujoco.mjtDataType.mjDATATYPE_POSITIVE,
            needstage=mujoco.mjtStage.mjSTAGE_POS,
        )
    for k, name in enumerate(JOINT_NAMES):
        spec.joint(name).range = JOINT_RANGES[k]
    _apply_contact_policy(spec, contacts)
    return spec


def build_model(
    sensor_layout: str = "uniform",
    contacts: str = DEFAULT_CONTACTS,
    xml_path: str | Path = SCENE_XML,
    *,
    n_sensors: int = N_SENSORS,
) -> mujoco.MjModel:
    """Compile the body (with its scene: lights, camera, visual-only floor) for a sensor layout
    (``"uniform"`` | ``"uneven"`` | ``"uneven_text"``), a contact policy (``"none"`` |
    ``"hands"`` | ``"all"``) and a sensor count. ``build_model()`` equals
    ``mujoco.MjModel.from_xml_path(SCENE_XML)``."""
    return build_spec(sensor_layout, contacts, xml_path, n_sensors=n_sensors).compile()


def n_sensors_of(model: mujoco.MjModel) -> int:
    """Number of ``sensor_NN`` sites of a compiled body model."""
    n = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, sensor_name(n)) >= 0:
        n += 1
    return n


def site_ids(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(sensor site ids (n_sensors,), hand site ids (2,)) as int64 arrays, in sensor /
    [left, right] order."""
    n = n_sensors_of(model)
    sens = np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, sensor_name(i)) for i in range(n)]
    )
    hands = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in HAND_SITES])
    if n == 0 or (hands < 0).any():
        raise ValueError("model lacks sensor or hand sites")
    return sens.astype(np.int64), hands.astype(np.int64)


def touch_sensordata_slice(model: mujoco.MjModel) -> slice:
    """Where the ``touch_NN`` user sensors live in ``data.sensordata`` (contiguous, in sensor
    order), or a ValueError if the model lacks them."""
    n = n_sensors_of(model)
    adr = []
    for i in range(n):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, touch_sensor_name(i))
        if sid < 0:
            raise ValueError(f"model lacks the user sensor {touch_sensor_name(i)!r}")
        adr.append(int(model.sensor_adr[sid]))
    if adr != list(range(adr[0], adr[0] + n)):
        raise ValueError("the touch user sensors are not contiguous in sensordata")
    return slice(adr[0], adr[0] + n)


def joint_qpos_ids(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the 6 joints in ``JOINT_NAMES`` order."""
    return np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES], dtype=np.int64)
