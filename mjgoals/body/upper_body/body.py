"""The seated infant upper body behind the body interface (:class:`mjgoals.body.interface.Body`).

Registry name ``"upper-body"``. A torso, head and thighs fixed in a seated pose and two 5-joint
arms (3-axis shoulder, elbow, wrist), 376 taxels over 12 body parts (the model and its card:
:mod:`mjgoals.body.upper_body.model`, models/upper_body.md). Parameters
(``get_body("upper-body", ...)``): ``substeps`` (MuJoCo steps of 2 ms per timestep, physics
mode; 10) and ``neck`` (a 2-joint actuated neck; False: the head is fixed). Units: metres and
radians; positions in the world frame (x forward, y to the infant's left, z up).

Beyond the interface the body gives its sensors' places on a 2-D body map,
:attr:`UpperBodyBody.sensor_map` (a somatotopic unwrapping, docs/bodies.md "The body map"),
which the paper agent's touch retina uses (``BodySpec.sensor_map``), and the goal-map size it
suggests, :attr:`UpperBodyBody.grid_side` (docs/bodies.md, "The goal map").
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, ClassVar

import mujoco
import numpy as np

from mjgoals.body.interface import CameraHints
from mjgoals.body.upper_body import model as ub_model
from mjgoals.config import BODY_DEFAULTS, ConfigError

__all__ = ["DEFAULT_GRID_SIDE", "HANDS", "POSITION_BOUNDS", "REACH", "UpperBodyBody", "sensor_map"]

HANDS: tuple[str, ...] = ub_model.HAND_BODIES
"""The hands, [left, right]: their bodies (and collision geoms) in the model."""

POSITION_BOUNDS = ((-0.35, -0.45, -0.1), (0.35, 0.45, 0.6))
"""((x, y, z) min, (x, y, z) max) [m]: the box every body point stays in (each arm, 0.29 m
from shoulder to fingertip with the hand's 22 mm radius, reaches around its shoulder at
(0, +-0.11, 0.235); the thighs end at x = 0.21; the head's top is at z = 0.40)."""
REACH = (POSITION_BOUNDS[0][:2], POSITION_BOUNDS[1][:2])
"""((x_min, y_min), (x_max, y_max)) [m]: the horizontal extent of ``POSITION_BOUNDS``."""

DEFAULT_GRID_SIDE: int = BODY_DEFAULTS["upper-body"][("goal_generator", "grid_side")]
"""The goal map's side on this body (25 goals) where the config does not set
``goal_generator.grid_side``: measured against 7 and 10 (docs/bodies.md, "The goal map")."""

_PARAMS = ("substeps", "neck")
_MAX_SUBSTEPS = 100

# The body map: each part's box (u0, u1, v0, v1) in [0, 1]^2 and how its surface unrolls into
# it. The map is the body seen from the front, unrolled: the head at the top, the torso below
# it, the thighs at the bottom, each arm out to its side (the infant's left to the right), the
# hands at the outer edges; a capsule's axis runs along the body (arms and torso: u; thighs:
# v), the angle around it across; the head sphere unrolls by azimuth (u, the face in the
# middle) and elevation (v).
_MAP_BOX = {
    "head": (0.38, 0.62, 0.78, 1.0),
    "face": (0.38, 0.62, 0.78, 1.0),
    "chest": (0.38, 0.62, 0.55, 0.76),
    "belly": (0.38, 0.62, 0.33, 0.53),
    "left_thigh": (0.51, 0.62, 0.0, 0.31),
    "right_thigh": (0.38, 0.49, 0.0, 0.31),
    "left_upper_arm": (0.64, 0.76, 0.45, 0.85),
    "left_forearm": (0.78, 0.88, 0.45, 0.85),
    "left_hand": (0.9, 1.0, 0.45, 0.85),
    "right_upper_arm": (0.24, 0.36, 0.45, 0.85),
    "right_forearm": (0.12, 0.22, 0.45, 0.85),
    "right_hand": (0.0, 0.1, 0.45, 0.85),
}


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def sensor_map(model: mujoco.MjModel) -> np.ndarray:
    """(n, 2) float64 in [0, 1]^2: each taxel's place on the body map of a compiled upper body
    with skin (see the comment above ``_MAP_BOX``), in taxel order.

    Within a part's box a capsule's taxel goes to (axial position along the capsule, angle
    around its axis), each scaled to [0, 1]; arms run from the shoulder outward (the hand
    at the map's edge), the torso's capsules from the infant's right to its left, the thighs
    from the hip (top) to the knee; a head taxel to (azimuth, elevation) about the head
    sphere's centre, azimuth 0 (straight ahead, the face) in the middle of the box.
    """
    skin = ub_model.skin(model)
    out = np.zeros((skin.n, 2))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for k, part in enumerate(skin.parts):
        idx = np.flatnonzero(skin.part == k)
        if not len(idx):
            continue
        body = int(skin.body[idx[0]])
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, ub_model.PART_BODY[part])
        rot = data.xmat[body].reshape(3, 3)
        world = skin.pos[idx] @ rot.T + data.xpos[body]
        g_rot = data.geom_xmat[gid].reshape(3, 3)
        local = (world - data.geom_xpos[gid]) @ g_rot  # in the geom's frame
        u0, u1, v0, v1 = _MAP_BOX[part]
        if model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_SPHERE:
            az = np.arctan2(local[:, 1], local[:, 0])  # 0: straight ahead
            el = np.arcsin(np.clip(local[:, 2] / np.linalg.norm(local, axis=1), -1.0, 1.0))
            # mirror so that the infant's left is to the right, as on the rest of the map
            a = 0.5 + az / (2.0 * np.pi)
            b = 0.5 + el / np.pi
        else:
            radius, half = model.geom_size[gid, 0], model.geom_size[gid, 1]
            axial = 0.5 + 0.5 * local[:, 2] / (half + radius)
            around = 0.5 + np.arctan2(local[:, 1], local[:, 0]) / (2.0 * np.pi)
            # the capsule's axis in the world: which way along it is "outward"
            axis = g_rot[:, 2]
            if part.endswith("thigh"):
                # hip to knee: the axis points forward (+x) or back
                a, b = around, 1.0 - axial if axis[0] > 0 else axial
            elif part in ("chest", "belly"):
                a, b = (axial if axis[1] > 0 else 1.0 - axial), around
            else:
                # arms at rest hang down: the capsule's +z points from the distal end to the
                # proximal one (fromto toward the parent), so the distal end is axial = 0
                outward = 1.0 - axial if _proximal_is_plus_z(model, gid) else axial
                a = outward if part.startswith("left") else 1.0 - outward
                b = around
        out[idx, 0] = u0 + (u1 - u0) * np.clip(a, 0.0, 1.0)
        out[idx, 1] = v0 + (v1 - v0) * np.clip(b, 0.0, 1.0)
    return out


def _proximal_is_plus_z(model: mujoco.MjModel, gid: int) -> bool:
    """Whether a limb capsule's local +z axis points toward its body's origin (the joint that
    carries it), i.e. its proximal end is at +z."""
    pos = model.geom_pos[gid]
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[gid])
    axis = rot.reshape(3, 3)[:, 2]
    return bool(np.dot(-pos, axis) > 0)


@dataclasses.dataclass(frozen=True)
class UpperBodyBody:
    """The upper body with its parameters (module docstring); build it with :meth:`create`
    (checks the parameters) or ``mjgoals.body.get_body("upper-body", ...)``.

    Implements :class:`mjgoals.body.interface.Body` (not ``LineDrawing``: it is not a line)."""

    substeps: int = 10
    neck: bool = False

    name: ClassVar[str] = "upper-body"
    body_parts: ClassVar[tuple[str, ...]] = ub_model.PARTS
    hands: ClassVar[tuple[str, ...]] = HANDS
    position_dim: ClassVar[int] = 3
    camera: ClassVar[CameraHints] = CameraHints(
        camera=ub_model.BODY_CAMERA, frame=REACH, up=(0.0, 0.0, 1.0), width=1280, height=720
    )
    grid_side: ClassVar[int] = DEFAULT_GRID_SIDE
    position_bounds: ClassVar[tuple] = POSITION_BOUNDS

    # ------------------------------------------------------------------ construction
    @classmethod
    def create(cls, **params: Any) -> UpperBodyBody:
        """The upper body of ``params`` (a subset of substeps, neck); a bad or unknown
        parameter is a one-line ConfigError."""
        unknown = sorted(set(params) - set(_PARAMS))
        if unknown:
            raise ConfigError(
                f"unknown parameter {unknown[0]!r} of the upper-body body; "
                f"known: {', '.join(_PARAMS)}"
            )
        body = cls(**params)
        s = body.substeps
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or not 1 <= s <= 100:
            raise ConfigError(
                f"upper-body body: substeps must be an integer in [1, {_MAX_SUBSTEPS}], got {s!r}"
            )
        if not isinstance(body.neck, bool | np.bool_):
            raise ConfigError(f"upper-body body: neck must be true or false, got {body.neck!r}")
        return dataclasses.replace(body, substeps=int(s), neck=bool(body.neck))

    @classmethod
    def from_config(cls, body: Any) -> UpperBodyBody:
        """The upper body of a ``[body]`` config section (:class:`mjgoals.config.BodyConfig`:
        its ``substeps`` and ``neck``; the planar settings ``sensor_layout`` and ``contacts``
        do not apply and are ignored)."""
        return cls.create(substeps=body.substeps, neck=getattr(body, "neck", False))

    @property
    def params(self) -> dict[str, Any]:
        """The keyword arguments that rebuild this body (JSON values)."""
        return {k: getattr(self, k) for k in _PARAMS}

    # ------------------------------------------------------------------ models
    @functools.cached_property
    def skin_model(self) -> mujoco.MjModel:
        """The compiled model with its skin (taxel sites and ``touch_*`` sensors)."""
        return ub_model.build_model(neck=self.neck)

    @functools.cached_property
    def _skin(self):
        return ub_model.skin(self.skin_model)

    def mjcf(self) -> mujoco.MjSpec:
        """The body's ``mujoco.MjSpec`` (scene and skin included)."""
        return ub_model.build_spec(neck=self.neck)

    # ------------------------------------------------------------------ joints and sensors
    @functools.cached_property
    def joint_names(self) -> tuple[str, ...]:
        """(J,) joints in action order: the left arm's 5, the right arm's 5, then the neck's 2
        if any."""
        return ub_model.joint_names(neck=self.neck)

    @functools.cached_property
    def joint_ranges(self) -> np.ndarray:
        """(J, 2) float64 [lo, hi] joint limits [rad] in ``joint_names`` order (read-only)."""
        return _readonly(ub_model.joint_ranges(neck=self.neck))

    @functools.cached_property
    def rest_posture(self) -> np.ndarray:
        """(J,) float64 rad: arms a little forward and out, elbows bent, touching nothing
        (read-only)."""
        return _readonly(ub_model.rest_posture(neck=self.neck))

    @functools.cached_property
    def n_sensors(self) -> int:
        """Number of taxels (376)."""
        return self._skin.n

    @functools.cached_property
    def sensor_names(self) -> tuple[str, ...]:
        """(n,) the taxels' MJCF site names, ``taxel_<part>_<k>``, in sensor order."""
        m = self.skin_model
        return tuple(m.site(int(s)).name for s in self._skin.site)

    @functools.cached_property
    def sensor_parts(self) -> np.ndarray:
        """(n,) int64 index into ``body_parts`` of the part each taxel sits on (read-only)."""
        return _readonly(self._skin.part.astype(np.int64))

    @functools.cached_property
    def sensor_map(self) -> np.ndarray:
        """(n, 2) float64 in [0, 1]^2: each taxel's place on the 2-D body map (module
        docstring; read-only)."""
        return _readonly(sensor_map(self.skin_model))

    def agent_spec(self):
        """The :class:`mjgoals.agent.agent.BodySpec` of this body (limits, rest, sensors and
        their body map)."""
        from mjgoals.agent.agent import BodySpec

        return BodySpec(
            n_sensors=self.n_sensors,
            lower=self.joint_ranges[:, 0].copy(),
            upper=self.joint_ranges[:, 1].copy(),
            rest=self.rest_posture.copy(),
            sensor_map=self.sensor_map.copy(),
        )

    def clip(self, angles) -> np.ndarray:
        """(J,) angles [rad] clipped to ``joint_ranges`` (a new array); ValueError unless J
        finite numbers."""
        a = np.asarray(angles, dtype=np.float64)
        j = len(self.joint_names)
        if a.shape != (j,) or not np.isfinite(a).all():
            raise ValueError(f"a posture must be {j} finite joint angles [rad], got {a.shape}")
        return np.clip(a, self.joint_ranges[:, 0], self.joint_ranges[:, 1])

    @functools.cached_property
    def _kinematics(self):
        """A private (model, data, qpos ids) for closed-form positions (no simulation)."""
        m = self.skin_model
        d = mujoco.MjData(m)
        qpos = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        return m, d, qpos

    def sensor_positions(self, angles) -> np.ndarray:
        """(n, 3) taxel positions [m, world frame] of a (J,) posture [rad] (clipped): the
        model's kinematics (``mj_kinematics``), no dynamics."""
        m, d, qpos = self._kinematics
        d.qpos[qpos] = self.clip(angles)
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[self._skin.site].copy()

    def hand_positions(self, angles) -> np.ndarray:
        """(2, 3) [left, right] hand centres [m, world frame] of a (J,) posture [rad]."""
        m, d, qpos = self._kinematics
        d.qpos[qpos] = self.clip(angles)
        mujoco.mj_kinematics(m, d)
        return d.geom_xpos[[m.geom(h).id for h in HANDS]].copy()

    # ------------------------------------------------------------------ simulation
    def physics(self, mode: str):
        """A new :class:`mjgoals.body.upper_body.physics.UpperBodyPhysics` in ``mode``."""
        from mjgoals.body.upper_body.physics import UpperBodyPhysics

        return UpperBodyPhysics.from_body(
            mode, substeps=self.substeps, neck=self.neck, skin_model=self.skin_model
        )

    def environment(self, mode: str, *, touch_model=None, seed=None):
        """A new ``dm_env`` environment of the body (:func:`mjgoals.task.load`) in ``mode``
        with ``touch_model`` (None: the mode's touch, :meth:`touch_model`)."""
        from mjgoals.task import load

        return load(mode, seed=seed, touch_model=touch_model, substeps=self.substeps, body=self)

    def touch_model(self, touch=None, *, mode: str | None = None):
        """The touch model (:class:`mjgoals.body.upper_body.touch.BodyTouch`) of a mode:
        ``"physics"`` (contact forces) or ``"kinematic"`` (the gaussian gated at the skin).
        ``touch`` (a ``[touch]`` config section) is not used: the planar touch settings do not
        apply to this body. ``mode`` None: the kinematic touch (its hand terms define
        coverage in both modes)."""
        from mjgoals.body.upper_body.touch import BodyTouch

        return BodyTouch.create(self.skin_model, mode or "kinematic")

    def self_collision(self, physics) -> Callable[[], bool]:
        """The self-collision test of ``physics`` (models/upper_body.md, "Self-collision"):
        some non-adjacent pair of parts overlaps, a hand may sink 1 cm into the skin."""
        return physics.self_collision_test()
