"""The body's step, touch and self-collision test as compiled code, for compiled trial loops.

:func:`body_step` does exactly what ``BodyTask.fast_step`` (``BodyPhysics.fast_step`` then the
touch model's ``observe``) and the self-collision test of :mod:`mjgoals.body.collision` do,
in the same order and with the same compiled kernels (the command
:func:`mjgoals.body.physics.apply_command`, the touch ``gaussian_observe_kernel``, the chain
test ``posture_collides``, the contact test's ``spheres_apart``): the one difference is how
MuJoCo is called. The Python path calls it through its bindings; here MuJoCo's C
functions (``mj_kinematics``, ``mj_step``, ``mj_geomDistance``) are called through their
addresses in the very ``libmujoco`` the ``mujoco`` package has loaded, with the raw pointers of
the model and data (``MjModel._address``, ``MjData._address``). Addresses are passed as
integer arguments (:class:`CompiledBody` collects them), never embedded in the compiled
code, so every kernel here is cached on disk like the others (``cache=True``).

Only the gaussian touch model (:class:`mjgoals.body.touch.GaussianTouch`) has a compiled form;
:meth:`CompiledBody.build` returns None for anything else, and the caller then keeps its
Python loop.
"""

from __future__ import annotations

import ctypes
import glob
import os
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from mjgoals.body.collision import (
    ChainSelfCollision,
    ContactSelfCollision,
    posture_collides,
    spheres_apart,
)
from mjgoals.body.physics import BodyPhysics, apply_command
from mjgoals.body.touch import GaussianTouch, gaussian_observe_kernel

__all__ = [
    "BodyBuffers",
    "COLLISION_CHAIN",
    "COLLISION_CONTACTS",
    "COLLISION_NONE",
    "NON_FINITE",
    "CompiledBody",
    "body_step",
    "contacts_collide",
    "mujoco_functions",
    "set_posture",
]

# self-collision method codes (ints[2] of CompiledBody)
COLLISION_NONE, COLLISION_CHAIN, COLLISION_CONTACTS = 0, 1, 2
NON_FINITE = -1
"""body_step's return value when the target holds a NaN or inf (nothing was done)."""

# slots of BodyBuffers.ints
I_MODEL, I_DATA, I_KINEMATICS, I_STEP, I_GEOM_DISTANCE = 0, 1, 2, 3, 4
I_KINEMATIC, I_SUBSTEPS, I_COLLISION, I_GAP, I_FORWARD = 5, 6, 7, 8, 9
N_INTS = 10


def _library() -> ctypes.CDLL:
    """The libmujoco shared library of the ``mujoco`` package (already loaded by it)."""
    here = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(here, "libmujoco.so*")))
    found += sorted(glob.glob(os.path.join(here, "libmujoco*.dylib")))
    found += sorted(glob.glob(os.path.join(here, "mujoco.dll")))
    if not found:
        raise RuntimeError(f"no libmujoco shared library next to {mujoco.__file__}")
    return ctypes.CDLL(found[0])


def mujoco_functions() -> tuple[int, int, int, int]:
    """Addresses of (mj_kinematics, mj_step, mj_geomDistance, mj_forward) in the package's
    libmujoco."""
    lib = _library()
    return tuple(
        ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
        for name in ("mj_kinematics", "mj_step", "mj_geomDistance", "mj_forward")
    )


# ----------------------------------------------------------------------------- C calls
@intrinsic
def call_model_data(typingctx, fn, m, d):
    """``fn(m, d)`` for a C function ``void fn(const mjModel*, mjData*)``; all three are
    int64 addresses (mj_kinematics, mj_step)."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def call_geom_distance(typingctx, fn, m, d, g1, g2, distmax):
    """``mj_geomDistance(m, d, g1, g2, distmax, NULL)`` through its int64 address ``fn``."""
    sig = types.float64(
        types.int64, types.int64, types.int64, types.int64, types.int64, types.float64
    )

    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        i32, f64 = ir.IntType(32), ir.DoubleType()
        fnty = ir.FunctionType(f64, [vp, vp, i32, i32, f64, f64.as_pointer()])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(
            f,
            [
                builder.inttoptr(args[1], vp),
                builder.inttoptr(args[2], vp),
                builder.trunc(args[3], i32),
                builder.trunc(args[4], i32),
                args[5],
                ir.Constant(f64.as_pointer(), None),
            ],
        )

    return sig, codegen


# ----------------------------------------------------------------------------- the step
class BodyBuffers(NamedTuple):
    """What :func:`body_step` reads and writes, by name (numba takes the named tuple as one
    argument): views of MuJoCo's memory and of the touch model's and collision test's buffers,
    so a step through them is a step of the physics itself."""

    ints: np.ndarray  # (N_INTS,) int64: addresses, flags, substeps, collision code, touch gap
    prm: np.ndarray  # (4, 6) servo / clip parameters (BodyPhysics)
    qpos6: np.ndarray  # (6,) view of qpos
    qvel6: np.ndarray  # (6,) view of qvel
    qvel: np.ndarray  # (nv,) for set_posture
    qacc_warmstart: np.ndarray  # (nv,) for set_posture
    prev_target: np.ndarray  # (6,) the servo's memory
    ctrl: np.ndarray  # (nu,) view of ctrl
    site_xpos: np.ndarray  # (nsite, 3) view
    sensor_ids: np.ndarray
    hand_ids: np.ndarray
    sensor_buf: np.ndarray  # (S, 2) the sensors' (x, y) of the last body step
    hand_buf: np.ndarray  # (2, 2) the hands' (x, y)
    touch_prm: np.ndarray  # (sigma, contact_distance)
    chain_u: np.ndarray
    tp: np.ndarray
    sensordata: np.ndarray  # the touch_NN user sensors
    lo: np.ndarray  # (6,) joint limits of the chain test
    hi: np.ndarray
    pts: np.ndarray  # (8, 2) scratch of the chain test
    eps: float
    pairs: np.ndarray  # (P, 2) int32 geom pairs of the contact test
    limit: float
    geom_xpos: np.ndarray  # (ngeom, 3) view: geom centres (the contact test's pre-check)
    geom_rbound: np.ndarray  # (ngeom,) bounding-sphere radii


@dataclass
class CompiledBody:
    """The compiled form of one body step: its :class:`BodyBuffers`, built by :meth:`build`."""

    buffers: BodyBuffers

    @classmethod
    def build(cls, physics, touch_model, self_collision) -> CompiledBody | None:
        """The compiled form of one body step of ``physics`` with ``touch_model``, then
        ``self_collision`` (a :func:`mjgoals.body.collision.make_self_collision` test, or None
        for none); None if one of them has no compiled form (then use the Python path)."""
        if not isinstance(physics, BodyPhysics) or type(touch_model) is not GaussianTouch:
            return None
        pb = physics.fast_buffers()
        tb = touch_model.observe_buffers(physics)
        if tb is None:
            return None
        fk, fs, fg, ff = mujoco_functions()
        ints = np.zeros(N_INTS, dtype=np.int64)
        ints[I_MODEL] = physics.model.ptr._address
        ints[I_DATA] = physics.data.ptr._address
        ints[I_KINEMATICS], ints[I_STEP], ints[I_GEOM_DISTANCE] = fk, fs, fg
        ints[I_FORWARD] = ff
        ints[I_KINEMATIC] = 1 if pb["kinematic"] else 0
        ints[I_SUBSTEPS] = pb["substeps"]
        ints[I_GAP] = tb["gap"]
        lo = hi = np.zeros(6)
        pts = np.zeros((8, 2))
        eps, limit = 0.0, 0.0
        pairs = np.zeros((0, 2), dtype=np.int32)
        if self_collision is None:
            ints[I_COLLISION] = COLLISION_NONE
        elif type(self_collision) is ChainSelfCollision:
            c = self_collision.kernel_buffers()
            if c["qpos"].ctypes.data != pb["qpos6"].ctypes.data:
                return None
            ints[I_COLLISION] = COLLISION_CHAIN
            # lo, hi: writable copies, so that every build has the same argument types
            # (one compiled specialisation for all modes)
            lo, hi, pts, eps = np.array(c["lo"]), np.array(c["hi"]), c["pts"], c["eps"]
        elif type(self_collision) is ContactSelfCollision:
            c = self_collision.kernel_buffers()
            if c["model"] is not physics.model.ptr or c["data"] is not physics.data.ptr:
                return None
            ints[I_COLLISION] = COLLISION_CONTACTS
            pairs, limit = np.ascontiguousarray(c["pairs"], dtype=np.int32), c["limit"]
        else:
            return None
        return cls(
            BodyBuffers(
                ints=ints,
                prm=pb["prm"],
                qpos6=pb["qpos6"],
                qvel6=pb["qvel6"],
                qvel=pb["qvel"],
                qacc_warmstart=pb["qacc_warmstart"],
                prev_target=pb["prev_target"],
                ctrl=pb["ctrl"],
                site_xpos=tb["site_xpos"],
                sensor_ids=tb["sensor_ids"],
                hand_ids=tb["hand_ids"],
                sensor_buf=tb["sensor_buf"],
                hand_buf=tb["hand_buf"],
                touch_prm=tb["prm"],
                chain_u=tb["chain_u"],
                tp=tb["tp"],
                sensordata=physics.touch_sensordata(),
                lo=lo,
                hi=hi,
                pts=pts,
                eps=float(eps),
                pairs=pairs,
                limit=float(limit),
                geom_xpos=physics.data.ptr.geom_xpos,
                geom_rbound=np.ascontiguousarray(physics.model.ptr.geom_rbound, dtype=np.float64),
            )
        )

    def set_posture(self, clipped: np.ndarray) -> None:
        """``BodyPhysics.set_posture`` for angles already checked and clipped (6,) [rad]."""
        set_posture(clipped, self.buffers)


@njit(cache=True)
def contacts_collide(ints, pairs, limit, geom_xpos, geom_rbound):
    """The ``"contacts"`` self-collision test (``ContactSelfCollision``) on the current geom
    poses: True at the first pair (in order) with ``mj_geomDistance(m, d, a, b, 0, NULL) <
    limit``, skipping the pairs :func:`mjgoals.body.collision.spheres_apart` (as
    ``ContactSelfCollision`` does: the two differ only in how mj_geomDistance is called)."""
    m, d, fg = ints[I_MODEL], ints[I_DATA], ints[I_GEOM_DISTANCE]
    for k in range(pairs.shape[0]):
        a, b = pairs[k, 0], pairs[k, 1]
        if spheres_apart(a, b, geom_xpos, geom_rbound):
            continue
        if call_geom_distance(fg, m, d, a, b, 0.0) < limit:
            return True
    return False


@njit(cache=True, _nrt=False)
def body_step(target, touch, b):
    """One body step to ``target`` (6,) rad, its touch into ``touch`` (S,) (and the touch_NN
    user sensors), then the self-collision test. Returns 1 if the body self-collides, 0 if not,
    NON_FINITE (nothing done) if ``target`` holds a NaN or inf. ``b``: the
    :class:`BodyBuffers` (:attr:`CompiledBody.buffers`)."""
    ints = b.ints
    m, d = ints[I_MODEL], ints[I_DATA]
    kinematic = ints[I_KINEMATIC] == 1
    if not apply_command(target, b.prm, b.prev_target, b.qpos6, b.qvel6, b.ctrl, kinematic):
        return NON_FINITE
    if not kinematic:  # mj_step(m, d) substeps times, as BodyPhysics.fast_step's mj_step(nstep)
        for _ in range(ints[I_SUBSTEPS]):
            call_model_data(ints[I_STEP], m, d)
    call_model_data(ints[I_KINEMATICS], m, d)
    gaussian_observe_kernel(
        b.site_xpos,
        b.sensor_ids,
        b.hand_ids,
        b.sensor_buf,
        b.hand_buf,
        b.touch_prm,
        ints[I_GAP],
        touch,
        b.chain_u,
        b.tp,
    )
    sensordata = b.sensordata
    for k in range(touch.shape[0]):
        sensordata[k] = touch[k]
    method = ints[I_COLLISION]
    if method == COLLISION_CHAIN:
        return 1 if posture_collides(b.qpos6, b.lo, b.hi, b.pts, b.eps) else 0
    if method == COLLISION_CONTACTS:
        return 1 if contacts_collide(ints, b.pairs, b.limit, b.geom_xpos, b.geom_rbound) else 0
    return 0


@njit(cache=True, _nrt=False)
def set_posture(clipped, b):
    """What ``BodyPhysics.set_posture`` does after checking and clipping its angles: qpos =
    ``clipped`` (6,) [rad], qvel = 0, warm start = 0, ctrl = servo memory = ``clipped``, then
    ``mj_forward``. ``b``: the :class:`BodyBuffers`."""
    qpos6, qvel, qacc_warmstart, ctrl, prev_target = (
        b.qpos6,
        b.qvel,
        b.qacc_warmstart,
        b.ctrl,
        b.prev_target,
    )
    for j in range(6):
        qpos6[j] = clipped[j]
    for j in range(qvel.shape[0]):
        qvel[j] = 0.0
    for j in range(qacc_warmstart.shape[0]):
        qacc_warmstart[j] = 0.0
    for j in range(6):
        ctrl[j] = clipped[j]
        prev_target[j] = clipped[j]
    ints = b.ints
    call_model_data(ints[I_FORWARD], ints[I_MODEL], ints[I_DATA])
