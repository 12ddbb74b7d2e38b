"""dm_control Physics of the upper body, with named readouts and the fast path of the run loop.

:class:`UpperBodyPhysics` is a ``dm_control.mujoco.Physics`` of the body's *skinless twin*
(``build_model(skin=False)``: the same bodies, geoms, joints and actuators, with the same ids,
without the 376 taxel sites that MuJoCo would otherwise place at every substep;
models/upper_body.md, "Speed"); the touch layer computes taxel positions from their bodies'
frames. Its :meth:`~UpperBodyPhysics.skin_physics` is a Physics of the model with skin at the
same state (taxel sites placed, the last touch in the ``touch_*`` sensors), for rendering and
reading the skin by name; :meth:`~UpperBodyPhysics.render` renders that one, through dm_control's
own ``Physics.render`` (taxels: geom group 3, switch it on with a ``scene_option``).

Modes (:func:`mjgoals.body.upper_body.sim.step_to`, the one step of this body): kinematic, qpos
= the clipped target, ``mj_kinematics``; physics, ctrl = the clipped target and the model's
own servo (its ``pid`` actuators, ``mjgoals.body.model.set_servo``), ``substeps`` ``mj_step``
of 2 ms, then ``mj_kinematics``. The servo's commanded target is ``data.act`` (MuJoCo's state), so
``get_state`` / ``set_state`` (``mjSTATE_INTEGRATION``), ``copy`` and pickles carry it and a
replay from a saved state is bit-identical.

Readouts (copies): ``joint_angles`` (J,) rad in the body's joint order; ``hand_positions``
(2, 3) [left, right] hand centres and ``sensor_positions`` (n, 3) taxel positions, metres,
world frame. Fast path (buffers overwritten by the next call): ``fast_step(target)``,
``set_posture(angles)``, ``fast_positions()``, ``posture_view()``.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco

from mjgoals.body.physics import DEFAULT_SUBSTEPS, MODES, check_mode
from mjgoals.body.rendering import install_dm_control_contexts
from mjgoals.body.upper_body import kernels
from mjgoals.body.upper_body import model as ub_model
from mjgoals.body.upper_body.collision import SelfCollision
from mjgoals.body.upper_body.sim import servo_parameters, step_to

__all__ = ["STATE_SPEC", "SkinPhysics", "UpperBodyPhysics"]

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
"""What ``get_state`` saves: qpos, qvel, act (the servos' commanded targets), ctrl, warm
start, time."""


class SkinPhysics(dm_mujoco.Physics):
    """A plain dm_control Physics of the upper body with its skin (what
    :meth:`UpperBodyPhysics.skin_physics` gives), rendering on the available GL backend."""

    def _make_rendering_contexts(self) -> None:
        install_dm_control_contexts(self)


class UpperBodyPhysics(dm_mujoco.Physics):
    """Physics of the upper body (module docstring). Build it with :meth:`from_body`."""

    mode: str = "physics"
    substeps: int = DEFAULT_SUBSTEPS
    neck: bool = False

    @classmethod
    def from_body(
        cls,
        mode: str = "physics",
        *,
        substeps: int = DEFAULT_SUBSTEPS,
        neck: bool = False,
        skin_model: mujoco.MjModel | None = None,
    ) -> UpperBodyPhysics:
        """The body's physics in ``mode``; ``skin_model``: the compiled model with skin (built
        if None; the body interface passes its own)."""
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        twin = ub_model.build_model(neck=neck, skin=False)
        physics = cls.from_model(dm_mujoco.wrapper.MjModel(twin))
        physics.neck = bool(neck)
        physics._skin_model = skin_model
        physics.configure(mode, substeps)
        physics.set_posture(ub_model.rest_posture(neck=neck))
        return physics

    def configure(self, mode: str, substeps: int = DEFAULT_SUBSTEPS) -> None:
        """Set the mode and substeps and (re)build the fast-path caches."""
        self.mode, self.substeps = check_mode(mode, substeps)
        self._setup_fast_path()

    def _setup_fast_path(self) -> None:
        m, d = self.model.ptr, self.data.ptr
        self._m, self._d = m, d
        if getattr(self, "_skin_model", None) is None:
            self._skin_model = ub_model.build_model(neck=self.neck)
        skin = ub_model.skin(self._skin_model)
        self._taxel_body = skin.body
        self._taxel_pos = skin.pos
        self.n_sensors = skin.n
        self.n_joints = int(m.nu)
        self._qpos_ids = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        self._contiguous = bool(np.array_equal(self._qpos_ids, np.arange(m.nu)))
        self._posture = d.qpos[: m.nu] if self._contiguous else np.zeros(m.nu)
        self._hand_geoms = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, h) for h in ub_model.HAND_BODIES]
        )
        self._prm = servo_parameters(m)
        self._kinematic = self.mode == "kinematic"
        self._sensor_buf = np.zeros((self.n_sensors, 3))
        self._hand_buf = np.zeros((len(self._hand_geoms), 3))
        self._touch = np.zeros(self.n_sensors)
        self._collision = SelfCollision(self._skin_model)
        self._skin_physics: SkinPhysics | None = None

    # ------------------------------------------------------------------ copy / pickle
    def copy(self, share_model: bool = False) -> UpperBodyPhysics:
        """A copy with its own data (and model unless ``share_model``), same mode/substeps."""
        new = super().copy(share_model=share_model)
        new.neck, new._skin_model = self.neck, self._skin_model
        new.configure(self.mode, self.substeps)
        new._touch[:] = self._touch
        new._sync_posture()
        return new

    def __getstate__(self) -> dict:
        return {
            "data": self.data,
            "mode": self.mode,
            "substeps": self.substeps,
            "neck": self.neck,
            "touch": self._touch.copy(),
        }

    def __setstate__(self, state) -> None:
        super().__setstate__(state["data"])
        self.neck = bool(state["neck"])
        self._skin_model = None
        self.configure(state["mode"], state["substeps"])
        self._touch[:] = state["touch"]
        self._sync_posture()

    # ------------------------------------------------------------------ the skin, rendering
    @property
    def skin_model(self) -> mujoco.MjModel:
        """The compiled model with skin (taxel sites, ``touch_*`` sensors)."""
        return self._skin_model

    def skin_physics(self) -> SkinPhysics:
        """A dm_control Physics of the model with skin at this physics' state: kinematics
        done (taxel sites placed), the last touch in its ``touch_*`` sensors. The same object
        every call (brought up to date by each call)."""
        if self._skin_physics is None:
            self._skin_physics = SkinPhysics.from_model(dm_mujoco.wrapper.MjModel(self._skin_model))
        sp = self._skin_physics
        sm, sd = sp.model.ptr, sp.data.ptr
        size = mujoco.mj_stateSize(self._m, STATE_SPEC)
        state = np.empty(size)
        mujoco.mj_getState(self._m, self._d, state, STATE_SPEC)
        mujoco.mj_setState(sm, sd, state, STATE_SPEC)
        mujoco.mj_kinematics(sm, sd)
        sd.sensordata[ub_model.skin(sm).sensordata] = self._touch
        return sp

    def render(self, *args, **kwargs) -> np.ndarray:
        """``dm_control.mujoco.Physics.render`` of :meth:`skin_physics` (same arguments; the
        body's camera is ``"body"``)."""
        return self.skin_physics().render(*args, **kwargs)

    def _make_rendering_contexts(self) -> None:
        install_dm_control_contexts(self)

    # ------------------------------------------------------------------ readouts (copies)
    def joint_angles(self) -> np.ndarray:
        """(J,) joint angles [rad] in the body's joint order (copy)."""
        return self._d.qpos[self._qpos_ids].copy()

    def hand_positions(self) -> np.ndarray:
        """(2, 3) [left, right] hand centres [m, world frame] (copy)."""
        return self._d.geom_xpos[self._hand_geoms].copy()

    def sensor_positions(self) -> np.ndarray:
        """(n, 3) taxel positions [m, world frame] (copy)."""
        return self.fast_positions()[0].copy()

    def touch(self) -> np.ndarray:
        """(n,) the last touch the task computed (copy)."""
        return self._touch.copy()

    def touch_sensordata(self) -> np.ndarray:
        """(n,) the buffer the task writes each step's touch into (the skin physics'
        ``touch_*`` sensors get it, :meth:`skin_physics`)."""
        return self._touch

    def self_collision_test(self):
        """A callable ``() -> bool``: does the body collide with itself now (the upper body's
        test, models/upper_body.md "Self-collision")."""
        check, d = self._collision.check, self._d
        return lambda: check(d) >= 0

    # ------------------------------------------------------------------ fast path
    def _target(self, target) -> np.ndarray:
        j = self.n_joints
        if not (
            type(target) is np.ndarray
            and target.dtype == np.float64
            and target.shape == (j,)
            and target.flags.c_contiguous
        ):
            try:
                target = np.ascontiguousarray(target, dtype=np.float64)
            except (TypeError, ValueError):
                target = None
        if target is None or target.shape != (j,) or not np.isfinite(target).all():
            got = "not numbers" if target is None else f"shape {target.shape}"
            if target is not None and target.shape == (j,):
                got = f"non-finite values {target.tolist()}"
            raise ValueError(
                f"action must be {j} finite numbers (target joint angles, rad, shape ({j},)); "
                f"got {got}"
            )
        return target

    def _sync_posture(self) -> None:
        if not self._contiguous:
            self._posture[:] = self._d.qpos[self._qpos_ids]

    def posture_view(self) -> np.ndarray:
        """(J,) the joint angles now [rad], a buffer kept current by every step, posture and
        state change (a view of qpos where the joints fill qpos in order)."""
        return self._posture

    def fast_step(self, target) -> None:
        """Exactly what one environment step does to the physics, without dm_env overhead.
        ``target`` (J,) rad: ValueError unless J finite numbers; clipped to the ranges."""
        step_to(
            self._m,
            self._d,
            self._target(target),
            kinematic=self._kinematic,
            substeps=self.substeps,
            prm=self._prm,
            qpos_ids=self._qpos_ids,
        )
        self._sync_posture()

    def fast_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(sensor positions (n, 3), hand centres (2, 3)) [m] in preallocated buffers
        (overwritten next call)."""
        d = self._d
        kernels.taxel_positions(d.xpos, d.xmat, self._taxel_body, self._taxel_pos, self._sensor_buf)
        self._hand_buf[:] = d.geom_xpos[self._hand_geoms]
        return self._sensor_buf, self._hand_buf

    def set_posture(self, angles) -> None:
        """Teleport: qpos = clipped angles, qvel = 0, ctrl and the servos' commanded targets
        (act) = the clipped angles (at rest there), ``mj_forward``. ValueError unless J
        finite numbers."""
        t = np.clip(self._target(angles), self._prm[0], self._prm[1])
        m, d = self._m, self._d
        d.qpos[self._qpos_ids] = t
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = t
        d.act[: m.nu] = t
        mujoco.mj_forward(m, d)
        self._sync_posture()

    # dm_env's path: the task's before_step applies the target, the environment steps
    def apply_target(self, target) -> None:
        """Keep ``target`` (J,) rad (checked) for the coming :meth:`step`."""
        self._pending = self._target(target).copy()

    def step(self, nstep: int = 1) -> None:
        """One environment step to the target of the last :meth:`apply_target` (``nstep``
        is this body's ``substeps``, which it uses)."""
        pending = getattr(self, "_pending", None)
        if pending is None:
            pending = self.joint_angles()
        self.fast_step(pending)
        self._pending = None

    # ------------------------------------------------------------------ state
    def get_state(self, sig=None) -> np.ndarray:
        """(mj_stateSize,) float64: MuJoCo's ``mjSTATE_INTEGRATION`` state by default
        (the servo memory included): everything the next step reads."""
        return super().get_state(STATE_SPEC if sig is None else sig)

    def set_state(self, physics_state, sig=None) -> None:
        """Restore a :meth:`get_state` array (then ``mj_forward``); the following steps are
        bit-identical to those after the save."""
        spec = STATE_SPEC if sig is None else sig
        a = np.asarray(physics_state, dtype=np.float64)
        size = mujoco.mj_stateSize(self._m, spec)
        if a.shape != (size,):
            raise ValueError(f"physics state must have shape ({size},), got {a.shape}")
        super().set_state(a, spec)
        mujoco.mj_forward(self._m, self._d)
        self._sync_posture()

    def get_full_state(self) -> dict:
        """``{"state": get_state(), "mode": str}``, as the planar body's physics."""
        return {"state": self.get_state(), "mode": self.mode}

    def set_full_state(self, full: dict) -> None:
        """Restore :meth:`get_full_state` output; the next steps are then bit-identical."""
        if full["mode"] != self.mode:
            self.configure(str(full["mode"]), self.substeps)
        self.set_state(full["state"])
