"""Touch on the upper body's skin, in both modes, behind one interface.

Both touch models take a compiled upper-body model and have the same surface:
``n_taxels``, ``max_activation``, ``skin`` (the taxels) and
``observe(model, data, out) -> out``, which writes the (n_taxels,) float64 activations of the
current state (``mujoco.MjModel`` / ``mujoco.MjData``, after ``mj_kinematics`` or ``mj_step``)
into ``out``; ``write_sensordata(data, touch)`` puts them in the ``touch_*`` user sensors. So
one replaces the other without the caller changing (models/upper_body.md, "Touch").

* :class:`PhysicsTouch` (physics mode): MuJoCo's contacts, as MIMo's touch module does. Each
  contact's normal force F (what ``mj_contactForce`` reports) becomes an intensity
  ``1 - exp(-F / force_scale)`` (0 to 1; F itself in newtons if ``force_scale`` is None),
  spread over the taxels of each touched part near the contact point as a gaussian in
  distance (sigma = ``sigma_scale`` x the part's taxel spacing, zero beyond
  ``cutoff_sigmas`` sigmas).
* :class:`KinematicTouch` (kinematic mode): geometry only. For each touch pair (a hand and a
  part it can meet) whose surfaces are within ``gate`` (1 cm) of each other, the hand touches
  the part where their surfaces are closest (each surface's closest point); every taxel of
  the part gets ``exp(-d^2 / (2 sigma^2))``, d its distance to that point on the part's
  surface, and every taxel of the hand the same around the point on the hand's surface
  (same sigma and cutoff as the physics touch, intensity 1).

``touchers="hands"`` (default, both modes): only contacts / pairs with a hand on one side make
touch; ``"all"``: any two parts that meet.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjgoals.body.upper_body import kernels
from mjgoals.body.upper_body.collision import DEFAULT_TOLERANCE, BodyGeometry, SelfCollision

DEFAULT_SIGMA_SCALE = 0.5
"""sigma of the touch gaussian, in units of the part's taxel spacing: a contact midway between
two taxels gives each exp(-1/2) = 0.61, a neighbour of a taxel under the contact 0.14."""
DEFAULT_CUTOFF_SIGMAS = 3.0
DEFAULT_GATE = 0.01
"""m: the kinematic touch's gate, how close a hand's surface must be to a part's."""
DEFAULT_FORCE_SCALE = 0.5
"""N: physics touch saturation, 1 - exp(-F / force_scale) (0.86 at 1 N; a hand pushed onto
the body by its servo presses with 4-20 N, i.e. ~1)."""


def _taxel_params(geometry: BodyGeometry, sigma_scale: float, cutoff_sigmas: float):
    if not (sigma_scale > 0 and cutoff_sigmas > 0):
        raise ValueError(
            f"need sigma_scale > 0 and cutoff_sigmas > 0: {sigma_scale}, {cutoff_sigmas}"
        )
    sigma = sigma_scale * geometry.skin.spacing
    return 1.0 / (2.0 * sigma * sigma), cutoff_sigmas * sigma


class _SkinTouch:
    """What both touch models share: the skin, its geometry and the sensordata writer."""

    n_taxels: int
    max_activation: float

    def __init__(
        self, model: mujoco.MjModel, touchers: str, sigma_scale: float, cutoff_sigmas: float
    ):
        self.geometry = BodyGeometry(model, touchers=touchers)
        self.skin = self.geometry.skin
        self.n_taxels = self.skin.n
        self.touchers = touchers
        self.sigma_scale = float(sigma_scale)
        self.cutoff_sigmas = float(cutoff_sigmas)
        self.inv2s2, self.cutoff = _taxel_params(self.geometry, sigma_scale, cutoff_sigmas)

    def check_out(self, out: np.ndarray) -> None:
        """A (n_taxels,) float64 C-contiguous buffer, else ``ValueError``."""
        if not (
            isinstance(out, np.ndarray)
            and out.shape == (self.n_taxels,)
            and out.dtype == np.float64
            and out.flags.c_contiguous
        ):
            raise ValueError(f"out must be a C-contiguous ({self.n_taxels},) float64 array")

    def write_sensordata(self, data: mujoco.MjData, touch: np.ndarray) -> None:
        """Copy ``touch`` (n_taxels,) into the model's ``touch_*`` user sensors."""
        data.sensordata[self.skin.sensordata] = touch


class KinematicTouch(_SkinTouch):
    """Geometric touch (module docstring). ``self_collision()`` then tells, from the same pair
    distances, whether the posture collides (:class:`~.collision.SelfCollision`)."""

    mode = "kinematic"

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        gate: float = DEFAULT_GATE,
        sigma_scale: float = DEFAULT_SIGMA_SCALE,
        cutoff_sigmas: float = DEFAULT_CUTOFF_SIGMAS,
        touchers: str = "hands",
        tolerance: float = DEFAULT_TOLERANCE,
    ):
        super().__init__(model, touchers, sigma_scale, cutoff_sigmas)
        if not gate > 0:
            raise ValueError(f"gate must be > 0 m, got {gate!r}")
        self.gate = float(gate)
        self.collision = SelfCollision(model, tolerance=tolerance, geometry=self.geometry)
        # a taxel gets at most 1 from each touch pair its part is in
        g = self.geometry
        per_geom = np.bincount(g.pairs[g.touch_pair].ravel(), minlength=len(g.geoms))
        self.max_activation = float(per_geom.max()) if len(per_geom) else 0.0

    def observe(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """Touch of ``data``'s current posture into ``out`` (n_taxels,); returns ``out``."""
        self.check_out(out)
        g = self.geometry
        g.update(data)
        kernels.kinematic_touch(
            data.xpos,
            data.xmat,
            self.skin.body,
            self.skin.pos,
            g.skin_start,
            g.seg,
            g.radius,
            g.pairs,
            g.touch_pair,
            g.dist,
            self.gate,
            self.inv2s2,
            self.cutoff,
            out,
        )
        return out

    def self_collision(self) -> int:
        """First colliding pair (index into ``geometry.pairs``) of the last :meth:`observe`,
        or -1."""
        return self.collision.from_distances()

    def __repr__(self) -> str:
        return (
            f"KinematicTouch(gate={self.gate}, sigma_scale={self.sigma_scale}, "
            f"cutoff_sigmas={self.cutoff_sigmas}, touchers={self.touchers!r})"
        )


class PhysicsTouch(_SkinTouch):
    """Touch from MuJoCo's contacts and their normal forces (module docstring)."""

    mode = "physics"

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        force_scale: float | None = DEFAULT_FORCE_SCALE,
        sigma_scale: float = DEFAULT_SIGMA_SCALE,
        cutoff_sigmas: float = DEFAULT_CUTOFF_SIGMAS,
        touchers: str = "hands",
    ):
        super().__init__(model, touchers, sigma_scale, cutoff_sigmas)
        if force_scale is not None and not force_scale > 0:
            raise ValueError(f"force_scale must be > 0 N or None, got {force_scale!r}")
        self.force_scale = force_scale
        g = self.geometry
        # MuJoCo makes at most 2 contacts per capsule pair, each adding at most 1 (saturated)
        per_geom = np.bincount(g.pairs[g.touch_pair].ravel(), minlength=len(g.geoms))
        self.max_activation = 2.0 * float(per_geom.max()) if force_scale is not None else np.inf
        self.geom_skin = np.full(model.ngeom, -1, dtype=np.int64)
        self.geom_skin[g.geoms] = np.arange(len(g.geoms))
        self.geom_toucher = np.zeros(model.ngeom, dtype=np.bool_)
        self.geom_toucher[g.geoms[g.is_hand]] = True
        self.pyramidal = model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL

    def observe(self, model: mujoco.MjModel, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """Touch from ``data``'s contacts and constraint forces (after ``mj_step`` or
        ``mj_forward``) into ``out`` (n_taxels,); returns ``out``."""
        self.check_out(out)
        c = data.contact
        kernels.contact_touch(
            c.geom,
            c.pos,
            c.frame,
            c.dist,
            c.efc_address,
            c.dim,
            data.efc_force,
            self.pyramidal,
            self.geom_skin,
            self.geom_toucher,
            self.touchers == "all",
            data.xpos,
            data.xmat,
            self.skin.body,
            self.skin.pos,
            self.geometry.skin_start,
            self.inv2s2,
            self.cutoff,
            0.0 if self.force_scale is None else float(self.force_scale),
            self.max_activation,
            out,
        )
        return out

    def __repr__(self) -> str:
        return (
            f"PhysicsTouch(force_scale={self.force_scale}, sigma_scale={self.sigma_scale}, "
            f"cutoff_sigmas={self.cutoff_sigmas}, touchers={self.touchers!r})"
        )


def touch_model(mode: str, model: mujoco.MjModel, **kwargs) -> KinematicTouch | PhysicsTouch:
    """The touch model of ``mode`` (``"physics"`` | ``"kinematic"``) for ``model``."""
    if mode == "physics":
        return PhysicsTouch(model, **kwargs)
    if mode == "kinematic":
        return KinematicTouch(model, **kwargs)
    raise ValueError(f"unknown mode {mode!r}; expected 'physics' or 'kinematic'")


TOUCH_MODES = ("auto", "physics", "kinematic")


class BodyTouch:
    """The upper body's touch as the body interface gives it (:class:`mjgoals.body.Body`'s
    ``touch_model``): ``n_sensors``, ``max_activation``, ``observe(physics, out)`` and
    ``hand_terms(sensor_pos, hand_pos)``.

    ``mode``: ``"auto"`` (default) observes with the touch of the physics' own mode, the
    contact forces (:class:`PhysicsTouch`) in physics mode and the geometric touch
    (:class:`KinematicTouch`) in kinematic mode; ``"physics"`` / ``"kinematic"`` always use
    that one. ``physics``: an :class:`mjgoals.body.upper_body.physics.UpperBodyPhysics`.

    :meth:`hand_terms` is each hand's own share of touch from positions alone (the coverage
    of docs/benchmark.md): taxel i gets from hand h ``exp(-g^2 / (2 sigma_i^2))``, g the
    distance of the taxel beyond the sphere of radius ``R`` (the hand capsule's half length
    plus its radius, the sphere that holds the hand) around the hand's centre, if g is within
    the kinematic touch's gate, else 0 (sigma_i: the touch's, half the taxel's part
    spacing); a hand's own skin and its own forearm's get 0 from it.
    """

    def __init__(self, model: mujoco.MjModel, mode: str = "auto", **kwargs) -> None:
        if mode not in TOUCH_MODES:
            raise ValueError(f"unknown touch mode {mode!r}; expected one of {TOUCH_MODES}")
        self.mode = mode
        self.kinematic = KinematicTouch(model, **kwargs) if mode != "physics" else None
        self.physics = PhysicsTouch(model, **kwargs) if mode != "kinematic" else None
        some = self.kinematic or self.physics
        self.skin = some.skin
        self.n_sensors = self.skin.n
        self.max_activation = max(
            t.max_activation for t in (self.kinematic, self.physics) if t is not None
        )
        sigma = some.sigma_scale * self.skin.spacing
        self._inv2s2 = 1.0 / (2.0 * sigma * sigma)
        self._gate = self.kinematic.gate if self.kinematic is not None else DEFAULT_GATE
        g = some.geometry
        hands = [int(np.flatnonzero(g.is_hand)[k]) for k in range(int(g.is_hand.sum()))]
        self._reach = np.array([g.radius[i] + g.half[i] for i in hands])
        self._own = np.zeros((len(hands), self.n_sensors), dtype=np.bool_)
        for h, i in enumerate(hands):
            hand_body = int(model.geom_bodyid[g.geoms[i]])
            parent = int(model.body_parentid[hand_body])
            self._own[h] = np.isin(self.skin.body, [hand_body, parent])

    @classmethod
    def create(cls, model: mujoco.MjModel, mode: str = "auto") -> BodyTouch:
        """The touch of ``mode`` with the default settings (module docstring)."""
        return cls(model, mode)

    def _for(self, physics):
        if self.mode == "auto":
            return self.kinematic if physics.mode == "kinematic" else self.physics
        return self.kinematic if self.mode == "kinematic" else self.physics

    def observe(self, physics, out: np.ndarray) -> np.ndarray:
        """The (n_sensors,) touch of ``physics`` as it is now, into ``out``; returns ``out``."""
        return self._for(physics).observe(physics.model.ptr, physics.data.ptr, out)

    def hand_terms(
        self, sensor_pos: np.ndarray, hand_pos: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """(H, n) each hand's own touch of taxels at ``sensor_pos`` (n, 3) [m] from hands at
        ``hand_pos`` (H, 3) [m] (their centres), [left, right] (class docstring); into ``out``
        (H, n) float64 C-contiguous if given (returned), else a new array."""
        s = np.ascontiguousarray(sensor_pos, dtype=np.float64)
        h = np.ascontiguousarray(hand_pos, dtype=np.float64)
        if s.shape != (self.n_sensors, 3) or h.shape != (len(self._reach), 3):
            raise ValueError(
                f"hand_terms: sensor positions must be ({self.n_sensors}, 3) and hand "
                f"positions ({len(self._reach)}, 3), got {s.shape} and {h.shape}"
            )
        shape = (len(self._reach), self.n_sensors)
        if out is None:
            out = np.empty(shape)
        elif not (
            isinstance(out, np.ndarray)
            and out.shape == shape
            and out.dtype == np.float64
            and out.flags.c_contiguous
        ):
            raise ValueError(f"out must be a C-contiguous {shape} float64 array")
        kernels.hand_terms(s, h, self._reach, self._inv2s2, self._gate, self._own, out)
        return out

    def __repr__(self) -> str:
        return f"BodyTouch(mode={self.mode!r})"
