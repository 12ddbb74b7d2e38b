"""dm_control Physics for the body, with named readouts and a fast path for the agent's loop.

Coordinates of all readouts: body plane, x to the right, y up, link-length units (torso from
(-1, 0) to (1, 0)); angles in radians in ``JOINT_NAMES`` order.

Modes:

* ``"kinematic"``: a step sets qpos to the clipped target and runs ``mj_kinematics`` only (no
  dynamics); hand positions then equal the closed-form forward kinematics (to ~1e-15).
* ``"physics"``: a step sets the 6 position-servo controls and runs ``substeps`` MuJoCo steps
  (``mj_step(model, data, nstep=substeps)``), then ``mj_kinematics`` so that site positions
  match the new qpos. The servo control is ``target + (kv/kp) * v_ff`` where ``v_ff`` is the
  target's velocity estimated from the previous step's target (clipped to ``max_ff_velocity``):
  a PD servo with velocity feed-forward, so the arms follow smoothly changing targets without
  the lag of a plain position servo.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from numba import njit

from mjgoals.body import model as body_model
from mjgoals.body.touch import gather_xy

MODES = ("physics", "kinematic")
DEFAULT_SUBSTEPS = 10
"""MuJoCo steps (timestep 2 ms) per environment step in physics mode: one env step = 20 ms."""


@njit(cache=True)
def clip_into(target, lo, hi, out):
    """out = clip(target, lo, hi), elementwise (6,)."""
    for j in range(out.shape[0]):
        v = target[j]
        out[j] = lo[j] if v < lo[j] else (hi[j] if v > hi[j] else v)


@njit(cache=True)
def servo_command(target, lo, hi, prev_target, inv_dt, max_v, ff_gain, clipped, ctrl):
    """Position-servo control with velocity feed-forward, in one pass (no allocation).

    clipped = clip(target); v = clip((clipped - prev_target) * inv_dt, +-max_v) [rad/s];
    ctrl[:6] = clipped + ff_gain * v (ff_gain = kv/kp [s]); prev_target = clipped.
    """
    clip_into(target, lo, hi, clipped)
    for j in range(clipped.shape[0]):
        v = (clipped[j] - prev_target[j]) * inv_dt
        v = -max_v if v < -max_v else (max_v if v > max_v else v)
        ctrl[j] = clipped[j] + ff_gain[j] * v
        prev_target[j] = clipped[j]


class BodyPhysics(dm_mujoco.Physics):
    """Physics of the body. Build it with :meth:`from_body`.

    Fast path (used by the agent's runner, bypassing dm_env): ``fast_step(target)`` then
    ``fast_positions()`` (or ``task.fast_step`` which also computes touch). Readouts returned by
    ``fast_*`` are preallocated buffers overwritten by the next call; copy them to keep them.
    """

    mode: str = "physics"
    substeps: int = DEFAULT_SUBSTEPS
    max_ff_velocity: float = 15.0  # rad/s cap on the feed-forward velocity estimate

    @classmethod
    def from_body(
        cls,
        mode: str = "physics",
        sensor_layout: str = "uniform",
        contacts: str = body_model.DEFAULT_CONTACTS,
        substeps: int = DEFAULT_SUBSTEPS,
        xml_path=body_model.SCENE_XML,
    ) -> BodyPhysics:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        m = body_model.build_model(sensor_layout, contacts, xml_path)
        physics = cls.from_model(dm_mujoco.wrapper.MjModel(m))
        physics.configure(mode, substeps)
        physics.sensor_layout = sensor_layout
        physics.contacts = contacts
        return physics

    def configure(self, mode: str, substeps: int = DEFAULT_SUBSTEPS) -> None:
        """Set the mode and substeps and (re)build the fast-path caches."""
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        self.mode = mode
        self.substeps = int(substeps)
        self._setup_fast_path()

    def _setup_fast_path(self) -> None:
        m, d = self.model.ptr, self.data.ptr
        self._m, self._d = m, d
        self._sensor_ids, self._hand_ids = body_model.site_ids(m)
        qadr = body_model.joint_qpos_ids(m)
        if not np.array_equal(qadr, np.arange(6)):
            raise ValueError("expected the 6 joints to occupy qpos[0:6] in JOINT_NAMES order")
        self._qpos = d.qpos  # numpy views on MuJoCo memory
        self._qpos6 = d.qpos[:6]
        self._qvel = d.qvel
        self._ctrl = d.ctrl
        self._site_xpos = d.site_xpos
        self._lo = np.ascontiguousarray(body_model.JOINT_RANGES[:, 0])
        self._hi = np.ascontiguousarray(body_model.JOINT_RANGES[:, 1])
        self._target = np.zeros(6)
        self._prev_target = np.zeros(6)
        self._sensor_buf = np.zeros((body_model.N_SENSORS, 2))
        self._hand_buf = np.zeros((2, 2))
        gp = m.actuator_gainprm[:6, 0]
        bp = m.actuator_biasprm[:6, 2]
        self._ff_gain = (-bp / gp).copy()  # kv / kp  [s]
        self._dt_step = m.opt.timestep * self.substeps
        self._inv_dt_step = 1.0 / self._dt_step

    # ------------------------------------------------------------------ readouts (copies)
    def joint_angles(self) -> np.ndarray:
        """(6,) joint angles [rad], ``JOINT_NAMES`` order (copy)."""
        return self.data.qpos[:6].copy()

    def hand_positions(self) -> np.ndarray:
        """(2, 2) [left, right] hand tip positions, body-plane link units (copy)."""
        return self.data.site_xpos[self._hand_ids, :2].copy()

    def sensor_positions(self) -> np.ndarray:
        """(30, 2) sensor site positions, body-plane link units (copy)."""
        return self.data.site_xpos[self._sensor_ids, :2].copy()

    # ------------------------------------------------------------------ fast path
    def fast_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(sensor_xy (30, 2), hand_xy (2, 2)) in preallocated buffers (overwritten next call).

        Valid after ``fast_step``, ``set_posture``, ``step`` or ``forward``."""
        gather_xy(self._site_xpos, self._sensor_ids, self._sensor_buf)
        gather_xy(self._site_xpos, self._hand_ids, self._hand_buf)
        return self._sensor_buf, self._hand_buf

    def apply_target(self, target) -> None:
        """Apply a (6,) target posture [rad] for the coming step (clipped to JOINT_RANGES).

        kinematic: qpos = clipped target, qvel = 0. physics: ctrl = servo command (see module
        docstring). Call ``step(substeps)`` (or use ``fast_step``) afterwards."""
        target = np.asarray(target, dtype=np.float64)
        if self.mode == "kinematic":
            clip_into(target, self._lo, self._hi, self._qpos6)
            self._qvel[:6] = 0.0
        else:
            servo_command(
                target,
                self._lo,
                self._hi,
                self._prev_target,
                self._inv_dt_step,
                self.max_ff_velocity,
                self._ff_gain,
                self._target,
                self._ctrl,
            )

    def step(self, nstep: int = 1) -> None:
        """Advance one environment step's worth of simulation.

        kinematic: ``mj_kinematics`` only (``nstep`` ignored). physics: ``mj_step`` ``nstep``
        times, then ``mj_kinematics`` so that site positions correspond to the new qpos."""
        m, d = self._m, self._d
        if self.mode == "kinematic":
            mujoco.mj_kinematics(m, d)
        else:
            with self.check_invalid_state():
                mujoco.mj_step(m, d, nstep)
            mujoco.mj_kinematics(m, d)

    def fast_step(self, target, mode: str | None = None) -> None:
        """Exactly what one environment step does to the physics, without dm_env overhead.

        target: (6,) target angles [rad] (clipped). ``mode`` defaults to ``self.mode`` (passing
        another mode switches this physics to it). No invalid-state check in physics mode; check
        ``data.warning`` yourself if needed. Read results with ``fast_positions()`` or
        ``data.qpos[:6]``."""
        if mode is not None and mode != self.mode:
            if mode not in MODES:
                raise ValueError(f"unknown mode {mode!r}")
            self.mode = mode
        self.apply_target(target)
        if self.mode == "kinematic":
            mujoco.mj_kinematics(self._m, self._d)
        else:
            mujoco.mj_step(self._m, self._d, self.substeps)
            mujoco.mj_kinematics(self._m, self._d)

    def set_posture(self, angles) -> None:
        """Teleport: qpos = clipped angles, qvel = 0, ctrl = angles (servo at rest there),
        kinematics computed. Also resets the feed-forward velocity estimate."""
        t = body_model.clip_angles(angles)
        d = self._d
        d.qpos[:6] = t
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:6] = t
        self._prev_target[:] = t
        mujoco.mj_forward(self._m, d)

    # ------------------------------------------------------------------ checkpointing
    def get_full_state(self) -> dict:
        """Everything a later step depends on: MuJoCo's integration state (qpos, qvel, act,
        ctrl, warm start, time ...) and the servo's feed-forward memory. For checkpoints."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self._m, spec))
        mujoco.mj_getState(self._m, self._d, state, spec)
        return {"state": state, "prev_target": self._prev_target.copy(), "mode": self.mode}

    def set_full_state(self, full: dict) -> None:
        """Restore :meth:`get_full_state` output; the next steps are then bit-identical."""
        if full["mode"] != self.mode:
            self.configure(full["mode"], self.substeps)
        mujoco.mj_setState(self._m, self._d, full["state"], mujoco.mjtState.mjSTATE_INTEGRATION)
        self._prev_target[:] = full["prev_target"]
        mujoco.mj_forward(self._m, self._d)
