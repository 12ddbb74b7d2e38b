"""A standalone driver of the upper body: targets in; touch and self-collision out.

:class:`UpperBody` holds a compiled model, its data, a touch model and the self-collision
test, and steps in either mode, as the planar body's physics does (mjgoals/body/physics.py):

* ``"kinematic"``: qpos = the target clipped to the joint ranges, ``mj_kinematics``; touch
  from :class:`~.touch.KinematicTouch`.
* ``"physics"``: the planar body's servo (the commanded target moves toward the clipped
  target at most ``MAX_TARGET_SPEED``, ctrl = commanded target + (kv/kp) x its velocity, never
  more than ``MAX_SERVO_ERROR`` from the joint), ``substeps`` ``mj_step`` calls (2 ms each),
  then ``mj_kinematics``; touch from :class:`~.touch.PhysicsTouch`. The commanded target
  lives in ``data.userdata`` (MuJoCo's state).

After each :meth:`UpperBody.step`, ``touch`` (n_taxels,) holds the touch and ``collision`` the
first colliding pair of parts, or -1.

Speed: MuJoCo places every site in every ``mj_kinematics`` (each substep), and the 376 taxel
sites cost more than the rest of the body's step (models/upper_body.md, "Speed"). Sites have
no effect on the dynamics, so by default the driver steps a *skinless twin*
(``build_model(skin=False)``: the same bodies, geoms, joints and actuators, with the same ids)
and the touch layer computes the taxels' positions from their bodies' frames.
``skin_data()`` gives the full model's data at the current posture, its ``touch_*`` sensors
filled, for rendering or reading by name.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjgoals.body.physics import DEFAULT_SUBSTEPS, MAX_TARGET_SPEED, servo_command
from mjgoals.body.upper_body import model as ub_model
from mjgoals.body.upper_body.collision import SelfCollision
from mjgoals.body.upper_body.touch import touch_model

MAX_SERVO_ERROR = 0.6
"""rad: this body's own bound on the servo's error (the planar body's is 0.25 since its
joint-limit fix; this body holds its limits with 0.6, tests/test_upper_body.py)."""

MODES = ("physics", "kinematic")


class UpperBody:
    """The upper body in one mode. ``model`` (with skin) defaults to
    ``build_model(neck=neck)``; ``twin`` (default when ``model`` is not given) steps the
    skinless twin instead of it (module docstring); ``touch_kwargs`` go to the mode's touch
    model. ``model`` / ``data`` are what is stepped, ``skin_model`` the model with the taxels."""

    def __init__(
        self,
        mode: str = "physics",
        *,
        neck: bool = False,
        substeps: int = DEFAULT_SUBSTEPS,
        model: mujoco.MjModel | None = None,
        twin: bool | None = None,
        touch_kwargs: dict | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.mode = mode
        self.substeps = substeps
        if twin is None:
            twin = model is None
        if twin and model is not None:
            raise ValueError("a skinless twin is built only for the default model (model=None)")
        self.skin_model = ub_model.build_model(neck=neck) if model is None else model
        self.model = ub_model.build_model(neck=neck, skin=False) if twin else self.skin_model
        self.data = mujoco.MjData(self.model)
        self._skin_data = mujoco.MjData(self.skin_model) if twin else self.data
        m = self.model
        if twin:
            _check_twin(self.skin_model, m)
        self.joint_names = tuple(m.actuator(a).name for a in range(m.nu))
        self.qpos_ids = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        self.dof_ids = np.array([m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        self.ranges = m.actuator_ctrlrange.copy()
        self.rest = ub_model.rest_posture(neck=m.nu > 2 * len(ub_model.ARM_JOINTS))
        self.touch_model = touch_model(mode, self.skin_model, **(touch_kwargs or {}))
        self.collision_test = (
            self.touch_model.collision
            if mode == "kinematic"
            else SelfCollision(self.skin_model, geometry=self.touch_model.geometry)
        )
        self._prm = servo_parameters(m, substeps)
        self._scratch = np.zeros((3, m.nu))
        self.touch = np.zeros(self.touch_model.n_taxels)
        self.collision = -1
        self.reset()

    @property
    def n_taxels(self) -> int:
        """Number of taxels (touch values)."""
        return self.touch_model.n_taxels

    def reset(self, posture=None) -> np.ndarray:
        """Put the body at rest (or at ``posture``, (nu,) rad, clipped), still; returns the
        touch there."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = self.rest if posture is None else self._target(posture)
        q = np.clip(q, self.ranges[:, 0], self.ranges[:, 1])
        d.qpos[self.qpos_ids] = q
        d.ctrl[:] = q
        d.userdata[: m.nu] = q
        if self.mode == "physics":
            mujoco.mj_forward(m, d)
        else:
            mujoco.mj_kinematics(m, d)
        self._observe()
        return self.touch

    def _target(self, target) -> np.ndarray:
        t = np.ascontiguousarray(target, dtype=np.float64)
        if t.shape != (self.model.nu,) or not np.isfinite(t).all():
            raise ValueError(
                f"a target must be {self.model.nu} finite joint angles [rad], got {t.shape}"
            )
        return t

    def step(self, target) -> np.ndarray:
        """One environment step toward ``target`` ((nu,) rad, clipped to the joint ranges);
        returns ``self.touch`` (n_taxels,), overwritten by the next step."""
        t = self._target(target)
        step_to(
            self.model,
            self.data,
            t,
            kinematic=self.mode == "kinematic",
            substeps=self.substeps,
            prm=self._prm,
            qpos_ids=self.qpos_ids,
            scratch=self._scratch,
        )
        self._observe()
        return self.touch

    def _observe(self) -> None:
        self.touch_model.observe(self.model, self.data, self.touch)
        if self._skin_data is self.data:
            self.touch_model.write_sensordata(self.data, self.touch)
        if self.mode == "kinematic":
            self.collision = self.touch_model.self_collision()
        else:
            self.collision = self.collision_test.check(self.data)

    def skin_data(self) -> mujoco.MjData:
        """The skinned model's data at the current state (``mj_kinematics`` done: taxel sites
        placed) with the last touch in its ``touch_*`` sensors; the same object every call."""
        d = self._skin_data
        if d is not self.data:
            d.qpos[:] = self.data.qpos
            d.qvel[:] = self.data.qvel
            mujoco.mj_kinematics(self.skin_model, d)
            self.touch_model.write_sensordata(d, self.touch)
        return d

    def posture(self) -> np.ndarray:
        """(nu,) joint angles now [rad], in actuator order."""
        return self.data.qpos[self.qpos_ids].copy()


def servo_parameters(model: mujoco.MjModel, substeps: int) -> np.ndarray:
    """(4, nu) parameters of :func:`mjgoals.body.physics.servo_command` for this body's
    actuators (rows lo, hi [rad], kv/kp [s], (1 / env step [1/s], MAX_TARGET_SPEED,
    MAX_SERVO_ERROR)); the kinematic step uses rows lo, hi."""
    m = model
    kp = m.actuator_gainprm[:, 0]
    kv = -m.actuator_biasprm[:, 2]
    prm = np.zeros((4, m.nu))
    prm[0], prm[1], prm[2] = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1], kv / kp
    prm[3, :3] = (1.0 / (substeps * m.opt.timestep), MAX_TARGET_SPEED, MAX_SERVO_ERROR)
    return prm


def step_to(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    target: np.ndarray,
    *,
    kinematic: bool,
    substeps: int,
    prm: np.ndarray,
    qpos_ids: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """One environment step of the body toward ``target`` (nu,) [rad, finite]: kinematic,
    qpos = the clipped target then ``mj_kinematics``; physics, the servo's command
    (:func:`mjgoals.body.physics.servo_command`, its memory in ``data.userdata[:nu]``), then
    ``substeps`` ``mj_step`` and ``mj_kinematics``. ``prm``: :func:`servo_parameters`;
    ``scratch`` (3, nu) float64. The step of :class:`UpperBody` and of the body interface's
    physics (:mod:`mjgoals.body.upper_body.physics`)."""
    m, d = model, data
    if kinematic:
        d.qpos[qpos_ids] = np.clip(target, prm[0], prm[1])
        mujoco.mj_kinematics(m, d)
        return
    q, memory, ctrl = scratch[0], scratch[1], scratch[2]
    q[:] = d.qpos[qpos_ids]
    memory[:] = d.userdata[: m.nu]
    servo_command(target, prm, memory, q, ctrl)
    d.userdata[: m.nu] = memory
    d.ctrl[:] = ctrl
    mujoco.mj_step(m, d, substeps)
    mujoco.mj_kinematics(m, d)


def _check_twin(full: mujoco.MjModel, twin: mujoco.MjModel) -> None:
    """The twin has the same bodies, geoms, joints and actuators, with the same ids."""
    for obj, n in (
        (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
        (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
        (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    ):
        names = [mujoco.mj_id2name(full, obj, i) for i in range(getattr(full, n))]
        if names != [mujoco.mj_id2name(twin, obj, i) for i in range(getattr(twin, n))]:
            raise ValueError(f"the skinless twin differs from the model in its {n}")
