"""dm_control Physics for the body, with named readouts and a fast path for the agent's loop.

Coordinates of all readouts: body plane, x to the right, y up, link-length units (torso from
(-1, 0) to (1, 0)); angles in radians in ``JOINT_NAMES`` order.

Modes:

* ``"kinematic"``: a step sets qpos to the clipped target and runs ``mj_kinematics`` only (no
  dynamics); hand positions then equal the closed-form forward kinematics (to ~1e-15).
* ``"physics"``: a step sets ``ctrl`` to the clipped target (:func:`servo_command`) and runs
  ``substeps`` MuJoCo steps (``mj_step(model, data, nstep=substeps)``), then ``mj_kinematics``
  so that site positions match the new qpos. The position servo is in the model itself
  (body.xml, :func:`mjgoals.body.model.set_servo`): MuJoCo ``pid`` actuators whose commanded
  target moves toward ``ctrl`` at most ``MAX_TARGET_SPEED`` (``slewmax``), pulling with
  kp x (commanded target - joint) but never more than kp x ``MAX_SERVO_ERROR``
  (``forcerange``), with the damping on the joints. So ``mj_step`` with the action as
  ``ctrl``, ``mujoco.rollout`` and the viewer drive exactly this body: the package's step is
  that ``mj_step``. Both bounds keep joint speeds low enough that the stiff joint limits
  (body.xml) hold: a joint is never more than 0.05 rad outside its range, with margin
  (models/README.md, "Joint limits"). The commanded target is the actuators' activation
  ``data.act[0:6]``, part of MuJoCo's own state: ``get_state`` / ``set_state``
  (``mjSTATE_INTEGRATION``), copies and pickles carry it.

``BodyPhysics.render`` (dm_control's own rendering: ``Camera``, the ``pixels`` wrapper,
Shimmy's ``render``) draws on a GL context made for the backend available
(:func:`mjgoals.body.rendering.make_dm_control_context`), whatever was imported first.

Actions are checked at this edge (:func:`check_action`): anything that is not 6 finite numbers
raises a ``ValueError``; values outside ``JOINT_RANGES`` are clipped to it.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from numba import njit

from mjgoals.body import model as body_model
from mjgoals.body.model import MAX_SERVO_ERROR, MAX_TARGET_SPEED
from mjgoals.body.rendering import install_dm_control_contexts
from mjgoals.body.touch import gather_xy

__all__ = [
    "DEFAULT_SUBSTEPS",
    "MAX_SERVO_ERROR",
    "MAX_TARGET_SPEED",
    "MODES",
    "BodyPhysics",
    "apply_command",
    "as_action",
    "check_action",
    "check_mode",
    "kinematic_command",
    "servo_command",
]

MODES = ("physics", "kinematic")
DEFAULT_SUBSTEPS = 10
"""MuJoCo steps (timestep 2 ms) per environment step in physics mode: one env step = 20 ms."""

SERVO_STATE = slice(0, 6)
"""``data.act`` slots holding the servos' commanded targets [rad] (one per actuator)."""

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
"""What ``get_state`` saves: qpos, qvel, act (the servos' commanded targets), ctrl, warm
start, time, ... everything the next ``mj_step`` reads."""


def _describe(action) -> str:
    try:
        a = np.asarray(action)
    except Exception:  # noqa: BLE001 - any object; we only describe it
        return type(action).__name__
    if a.dtype == object or a.dtype.kind not in "biuf":
        return f"{type(action).__name__} {action!r:.60}"
    return f"shape {a.shape}, dtype {a.dtype}"


_EXPECTED = "action must be 6 finite numbers (target joint angles, rad, shape (6,))"


def as_action(action) -> np.ndarray:
    """``action`` as a C-contiguous (6,) float64 array (no copy if it already is one), or a
    one-line ``ValueError`` naming the expected shape and what arrived. Finiteness is checked
    by the step kernels (see :func:`check_action` for a standalone full check)."""
    if (
        type(action) is np.ndarray
        and action.dtype == np.float64
        and action.shape == (6,)
        and action.flags.c_contiguous
    ):
        return action
    try:
        a = np.ascontiguousarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{_EXPECTED}; got {_describe(action)}") from None
    if a.shape != (6,) or np.asarray(action).dtype.kind not in "biuf":
        raise ValueError(f"{_EXPECTED}; got {_describe(action)}")
    return a


def check_action(action) -> np.ndarray:
    """``action`` as a C-contiguous (6,) float64 array, or a one-line ``ValueError`` saying
    what was expected and what arrived (wrong shape, not numbers, NaN or inf). Values are not
    clipped here; the step clips them to ``JOINT_RANGES``."""
    a = as_action(action)
    if not np.isfinite(a).all():
        raise ValueError(f"{_EXPECTED}; got non-finite values {a.tolist()}")
    return a


def _non_finite(a: np.ndarray) -> ValueError:
    return ValueError(f"{_EXPECTED}; got non-finite values {a.tolist()}")


def check_mode(mode, substeps) -> tuple[str, int]:
    """(mode, substeps) of a body's physics, checked: ``mode`` one of ``MODES``, ``substeps``
    an integer >= 1 (MuJoCo steps per environment step); a ValueError naming the bad one."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
    if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer):
        raise ValueError(f"substeps must be an integer, got {substeps!r}")
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    return mode, int(substeps)


@njit(cache=True)
def kinematic_command(target, prm, qpos6, qvel6):
    """qpos6 = clip(target, prm[0], prm[1]), qvel6 = 0; returns False (writing nothing) if
    ``target`` (6,) holds a NaN or inf."""
    for j in range(6):
        if not np.isfinite(target[j]):
            return False
    for j in range(6):
        v = target[j]
        lo, hi = prm[0, j], prm[1, j]
        qpos6[j] = lo if v < lo else (hi if v > hi else v)
        qvel6[j] = 0.0
    return True


@njit(cache=True)
def servo_command(target, prm, ctrl):
    """ctrl = clip(target, prm[0], prm[1]) [rad], for any number of joints n (the planar
    body's 6, the upper body's): the input of the model's own servo (its ``pid`` actuators,
    :func:`mjgoals.body.model.set_servo`), which MuJoCo runs in every ``mj_step``. Returns
    False, writing nothing, if ``target`` (n,) holds a NaN or inf. prm (2, n): rows lo, hi."""
    for j in range(target.shape[0]):
        if not np.isfinite(target[j]):
            return False
    for j in range(target.shape[0]):
        v = target[j]
        lo, hi = prm[0, j], prm[1, j]
        ctrl[j] = lo if v < lo else (hi if v > hi else v)
    return True


@njit(cache=True)
def apply_command(target, prm, qpos6, qvel6, ctrl, kinematic):
    """The command of one body step to ``target`` (6,) [rad], before MuJoCo runs: kinematic
    (:func:`kinematic_command`: qpos6, qvel6 written) or the servo's input
    (:func:`servo_command`: ctrl written). Returns False, writing nothing, if ``target`` holds
    a NaN or inf. The one command code of every body step: ``BodyPhysics.fast_step`` /
    ``apply_target`` (then MuJoCo through its Python bindings) and the compiled
    ``mjgoals.body.compiled.body_step`` (then MuJoCo through its C functions)."""
    if kinematic:
        return kinematic_command(target, prm, qpos6, qvel6)
    return servo_command(target, prm, ctrl)


class BodyPhysics(dm_mujoco.Physics):
    """Physics of the body. Build it with :meth:`from_body`.

    A normal dm_control ``Physics``: ``copy()``, pickling and ``copy.deepcopy`` keep the mode,
    substeps and layout; ``get_state()`` / ``set_state()`` save and restore everything the
    next step depends on (MuJoCo's ``mjSTATE_INTEGRATION``, the servos' state included), so a
    replay from a saved state is bit-identical in both modes.

    Fast path (used by the agent's runner, bypassing dm_env): ``fast_step(target)`` then
    ``fast_positions()`` (or ``task.fast_step`` which also computes touch). Readouts returned by
    ``fast_*`` are preallocated buffers overwritten by the next call; copy them to keep them.
    """

    mode: str = "physics"
    substeps: int = DEFAULT_SUBSTEPS
    sensor_layout: str = "uniform"
    contacts: str = body_model.DEFAULT_CONTACTS

    @classmethod
    def from_body(
        cls,
        mode: str = "physics",
        sensor_layout: str = "uniform",
        contacts: str = body_model.DEFAULT_CONTACTS,
        substeps: int = DEFAULT_SUBSTEPS,
        xml_path=body_model.SCENE_XML,
        *,
        n_sensors: int = body_model.N_SENSORS,
    ) -> BodyPhysics:
        """Build the body's physics. ``n_sensors`` sensor sites (30 in the paper) are placed
        by ``sensor_layout``; see :func:`mjgoals.body.model.build_model`."""
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        m = body_model.build_model(sensor_layout, contacts, xml_path, n_sensors=n_sensors)
        physics = cls.from_model(dm_mujoco.wrapper.MjModel(m))
        physics.sensor_layout = sensor_layout
        physics.contacts = contacts
        physics.configure(mode, substeps)
        return physics

    def configure(self, mode: str, substeps: int = DEFAULT_SUBSTEPS) -> None:
        """Set the mode and substeps and (re)build the fast-path caches."""
        self.mode, self.substeps = check_mode(mode, substeps)
        self._setup_fast_path()

    def _setup_fast_path(self) -> None:
        m, d = self.model.ptr, self.data.ptr
        self._m, self._d = m, d
        self._sensor_ids, self._hand_ids = body_model.site_ids(m)
        self.n_sensors = len(self._sensor_ids)
        qadr = body_model.joint_qpos_ids(m)
        if not np.array_equal(qadr, np.arange(6)):
            raise ValueError("expected the 6 joints to occupy qpos[0:6] in JOINT_NAMES order")
        if not (
            m.nu == 6
            and np.array_equal(m.actuator_actadr, np.arange(6))
            and np.array_equal(m.actuator_actnum, np.ones(6))
            and (m.actuator_dyntype == mujoco.mjtDyn.mjDYN_PID).all()
        ):
            raise ValueError(
                "expected 6 pid servo actuators holding their commanded targets in act[0:6]"
            )
        self._qpos = d.qpos  # numpy views on MuJoCo memory
        self._qpos6 = d.qpos[:6]
        self._qvel = d.qvel
        self._ctrl = d.ctrl
        self._site_xpos = d.site_xpos
        self._servo_state = d.act[SERVO_STATE]
        self._touch_data = d.sensordata[body_model.touch_sensordata_slice(m)]
        self._qvel6 = d.qvel[:6]
        self._sensor_buf = np.zeros((self.n_sensors, 2))
        self._hand_buf = np.zeros((2, 2))
        self._position_sources = (
            self._site_xpos,
            self._sensor_ids,
            self._hand_ids,
            self._sensor_buf,
            self._hand_buf,
        )
        self._kinematic = self.mode == "kinematic"
        self._prm = np.ascontiguousarray(body_model.JOINT_RANGES.T)  # (2, 6) lo, hi [rad]

    # ------------------------------------------------------------------ copy / pickle
    def copy(self, share_model: bool = False) -> BodyPhysics:
        """A copy with its own data (and model unless ``share_model``), same mode/substeps."""
        new = super().copy(share_model=share_model)
        new.sensor_layout, new.contacts = self.sensor_layout, self.contacts
        new.configure(self.mode, self.substeps)
        return new

    def __getstate__(self) -> dict:
        return {
            "data": self.data,
            "mode": self.mode,
            "substeps": self.substeps,
            "sensor_layout": self.sensor_layout,
            "contacts": self.contacts,
        }

    def __setstate__(self, state) -> None:
        if not isinstance(state, dict):  # a plain dm_control pickle: MjData only
            state = {"data": state}
        super().__setstate__(state["data"])
        self.sensor_layout = state.get("sensor_layout", type(self).sensor_layout)
        self.contacts = state.get("contacts", type(self).contacts)
        self.configure(state.get("mode", "physics"), state.get("substeps", DEFAULT_SUBSTEPS))

    # ------------------------------------------------------------------ rendering
    def _make_rendering_contexts(self) -> None:
        """dm_control's rendering contexts on a GL context made for the backend available
        (:func:`mjgoals.body.rendering.install_dm_control_contexts`), not on the one
        dm_control fixed when it was first imported."""
        install_dm_control_contexts(self)

    # ------------------------------------------------------------------ readouts (copies)
    def joint_angles(self) -> np.ndarray:
        """(6,) joint angles [rad], ``JOINT_NAMES`` order (copy)."""
        return self.data.qpos[:6].copy()

    def hand_positions(self) -> np.ndarray:
        """(2, 2) [left, right] hand tip positions, body-plane link units (copy)."""
        return self.data.site_xpos[self._hand_ids, :2].copy()

    def sensor_positions(self) -> np.ndarray:
        """(n_sensors, 2) sensor site positions, body-plane link units (copy)."""
        return self.data.site_xpos[self._sensor_ids, :2].copy()

    def touch_sensordata(self) -> np.ndarray:
        """(n_sensors,) view of the ``touch_NN`` user sensors in ``data.sensordata``: the last
        touch the task computed (the model disables MuJoCo's own sensor evaluation)."""
        return self._touch_data

    # ------------------------------------------------------------------ fast path
    def fast_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(sensor_xy (n_sensors, 2), hand_xy (2, 2)) in preallocated buffers (overwritten
        next call). Valid after ``fast_step``, ``set_posture``, ``step`` or ``forward``."""
        gather_xy(self._site_xpos, self._sensor_ids, self._sensor_buf)
        gather_xy(self._site_xpos, self._hand_ids, self._hand_buf)
        return self._sensor_buf, self._hand_buf

    def fast_position_sources(self) -> tuple:
        """(site_xpos (nsite, 3) view, sensor site ids (n,), hand site ids (2,), sensor_xy
        buffer (n, 2), hand_xy buffer (2, 2)): what ``fast_positions`` gathers from and into,
        for touch models that gather inside their own compiled kernel."""
        return self._position_sources

    def fast_buffers(self) -> dict:
        """What ``fast_step`` reads and writes, for compiled loops that do the same step
        (``mjgoals.body.compiled``): ``kinematic`` (bool), ``substeps`` (int), ``prm`` (2, 6)
        the joint ranges of :func:`kinematic_command` / :func:`servo_command`, and views of
        MuJoCo's memory ``qpos6``, ``qvel6``, ``ctrl``, ``servo_state`` (act[0:6], the servos'
        commanded targets) and, for ``set_posture``, ``qvel`` and ``qacc_warmstart`` (nv,).
        Rebuilt by ``configure``: fetch them again after a mode change."""
        return {
            "kinematic": self._kinematic,
            "substeps": self.substeps,
            "prm": self._prm,
            "qpos6": self._qpos6,
            "qvel6": self._qvel6,
            "ctrl": self._ctrl,
            "servo_state": self._servo_state,
            "qvel": self._qvel,
            "qacc_warmstart": self.data.ptr.qacc_warmstart,
        }

    def apply_target(self, target) -> None:
        """Apply a (6,) target posture [rad] for the coming step.

        ``target`` must be 6 finite numbers (else ``ValueError``, see :func:`check_action`);
        it is clipped to ``JOINT_RANGES``. kinematic: qpos = clipped target, qvel = 0.
        physics: ctrl = clipped target, the model's servo's input (see module docstring).
        Call ``step(substeps)`` (or use ``fast_step``) afterwards."""
        target = as_action(target)
        if not self._command(target):
            raise _non_finite(target)

    def step(self, nstep: int = 1) -> None:
        """Advance one environment step's worth of simulation.

        kinematic: ``mj_kinematics`` only (``nstep`` ignored). physics: ``mj_step`` ``nstep``
        times, then ``mj_kinematics`` so that site positions correspond to the new qpos."""
        m, d = self._m, self._d
        if self._kinematic:
            mujoco.mj_kinematics(m, d)
        else:
            with self.check_invalid_state():
                mujoco.mj_step(m, d, nstep)
            mujoco.mj_kinematics(m, d)

    def fast_step(self, target, mode: str | None = None) -> None:
        """Exactly what one environment step does to the physics, without dm_env overhead.

        target: (6,) target angles [rad], checked like :meth:`apply_target` (ValueError unless
        6 finite numbers) and clipped. ``mode`` defaults to ``self.mode`` (passing another mode
        switches this physics to it). No invalid-state check in physics mode; check
        ``data.warning`` yourself if needed. Read results with ``fast_positions()`` or
        ``data.qpos[:6]``."""
        if mode is not None and mode != self.mode:
            self.configure(mode, self.substeps)
        target = as_action(target)
        if not self._command(target):
            raise _non_finite(target)
        if not self._kinematic:
            mujoco.mj_step(self._m, self._d, self.substeps)
        mujoco.mj_kinematics(self._m, self._d)

    def _command(self, target: np.ndarray) -> bool:
        """:func:`apply_command` on this physics' buffers (False: not finite, nothing done)."""
        return apply_command(
            target,
            self._prm,
            self._qpos6,
            self._qvel6,
            self._ctrl,
            self._kinematic,
        )

    def set_posture(self, angles) -> None:
        """Teleport: qpos = clipped angles, qvel = 0, ctrl = the servos' commanded targets
        (act) = angles (servo at rest there), kinematics computed. ``angles``: 6 finite
        numbers [rad] (else ``ValueError``)."""
        t = body_model.clip_angles(check_action(angles))
        d = self._d
        d.qpos[:6] = t
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:6] = t
        self._servo_state[:] = t
        mujoco.mj_forward(self._m, d)

    # ------------------------------------------------------------------ state
    def get_state(self, sig=None) -> np.ndarray:
        """(mj_stateSize,) float64: MuJoCo's ``mjSTATE_INTEGRATION`` state by default
        (qpos, qvel, act = the servos' commanded targets, ctrl, warm start, time, ...), i.e.
        everything the next step reads. ``sig``: another ``mjtState`` signature."""
        return super().get_state(STATE_SPEC if sig is None else sig)

    def set_state(self, physics_state, sig=None) -> None:
        """Restore a :meth:`get_state` array (then recompute positions with ``mj_forward``);
        the following steps are bit-identical to those after the save."""
        spec = STATE_SPEC if sig is None else sig
        a = np.asarray(physics_state, dtype=np.float64)
        size = mujoco.mj_stateSize(self._m, spec)
        if a.shape != (size,):
            raise ValueError(f"physics state must have shape ({size},), got {a.shape}")
        super().set_state(a, spec)
        mujoco.mj_forward(self._m, self._d)

    def get_full_state(self) -> dict:
        """``{"state": get_state() (float64 array), "mode": str}``: a flat dict for
        checkpoints; everything a later step depends on, plus the mode."""
        return {"state": self.get_state(), "mode": self.mode}

    def set_full_state(self, full: dict) -> None:
        """Restore :meth:`get_full_state` output; the next steps are then bit-identical."""
        if full["mode"] != self.mode:
            self.configure(str(full["mode"]), self.substeps)
        self.set_state(full["state"])
