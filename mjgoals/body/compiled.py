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

Calling C functions by address is safe only where their signatures are the ones written
here, so :meth:`CompiledBody.build` first checks the installed MuJoCo
(:func:`mujoco_unsupported`: a version in :data:`MUJOCO_SUPPORTED`, double-precision
``mjtNum``, structs with ``_address``, the library the package loaded found where its wheels
put it) and then the calls themselves (:func:`self_check`: one forward, step, kinematics and
geom distance of a scratch copy through the compiled calls, bit for bit against
``mujoco.mj_forward`` & co. on another copy; this checks the raw pointers too: ``_address``
is undocumented, though the bindings' own tests hold to it). If either fails it returns None
with one warning (:class:`MujocoFallbackWarning`): the caller then keeps its Python loop
through MuJoCo's public API (``BodyTask.fast_step``), which gives the same results, only
slower. ``MJGOALS_COMPILED_BODY=0`` in the environment asks for that path without a warning.

Only the gaussian touch model (:class:`mjgoals.body.touch.GaussianTouch`) has a compiled form;
:meth:`CompiledBody.build` returns None for anything else, and the caller then keeps its
Python loop.

:func:`quiet_timers` stops MuJoCo's profiler clock for a block (see there).
"""

from __future__ import annotations

import copy
import ctypes
import os
import re
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from llvmlite import ir
from numba import cfunc, njit, types
from numba.extending import intrinsic

from mjgoals.body.collision import (
    ChainSelfCollision,
    ContactSelfCollision,
    posture_collides,
    spheres_apart,
)
from mjgoals.body.physics import BodyPhysics, apply_command
from mjgoals.body.touch import GaussianTouch, gaussian_observe_kernel
from mjgoals.errors import UserError

__all__ = [
    "BodyBuffers",
    "COLLISION_CHAIN",
    "COLLISION_CONTACTS",
    "COLLISION_NONE",
    "C_SIGNATURES",
    "COMPILED_BODY_ENV",
    "MUJOCO_SUPPORTED",
    "NON_FINITE",
    "CompiledBody",
    "MujocoFallbackWarning",
    "body_step",
    "compiled_body_wanted",
    "contacts_collide",
    "fallback_notice",
    "header_mismatch",
    "header_signatures",
    "mujoco_functions",
    "mujoco_library",
    "mujoco_unsupported",
    "quiet_timers",
    "self_check",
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

MUJOCO_SUPPORTED = ((4, 0, 1), (5, 0, 0))
"""The ``mujoco`` versions the compiled body is built for: from the first (included) to the
second (excluded), the range ``pyproject.toml`` asks for; both ends are tested (``.ci/run``:
4.0.1 and the newest, 4.2.0 when written). Their packages ship the library they load next to
themselves (``libmujoco.so.<version>``, ``libmujoco.<version>.dylib``, ``mujoco.dll``) and
their C header declares the four functions as :data:`C_SIGNATURES` says (checked against the
installed header where the package ships it, as its wheels do)."""

C_SIGNATURES = {
    "mj_kinematics": "void(mjModel*,mjData*)",
    "mj_step": "void(mjModel*,mjData*)",
    "mj_geomDistance": "mjtNum(mjModel*,mjData*,int,int,mjtNum,mjtNum*)",
    "mj_forward": "void(mjModel*,mjData*)",
}
"""The C signatures the compiled calls are written for (``const`` and parameter names
dropped, arrays as pointers), as :func:`header_signatures` reads them from ``mujoco.h``."""

COMPILED_BODY_ENV = "MJGOALS_COMPILED_BODY"
"""Environment variable: ``0`` turns the compiled body off (``1`` or unset: on where the
checks pass)."""


class MujocoFallbackWarning(RuntimeWarning):
    """The compiled body is off for the installed MuJoCo; runs take the public API path."""


def fallback_notice(reason: str) -> None:
    """The one-line :class:`MujocoFallbackWarning` that the compiled body is off for
    ``reason``: issued at line 0 of this module, so that it prints as one line (no source
    line under it) and, under Python's default warning filter, once per process."""
    warnings.warn_explicit(
        f"mjgoals: the compiled body is off: {reason}; the body steps through MuJoCo's "
        "Python API (the same results, slower)",
        MujocoFallbackWarning,
        __file__,
        0,
        module=__name__,
        registry=globals().setdefault("__warningregistry__", {}),
    )


def compiled_body_wanted(environ: dict[str, str] | None = None) -> bool:
    """Whether :data:`COMPILED_BODY_ENV` (in ``environ``, default ``os.environ``) allows the
    compiled body: unset, empty or ``1`` yes, ``0`` no; anything else is a
    :class:`mjgoals.errors.UserError`."""
    value = (os.environ if environ is None else environ).get(COMPILED_BODY_ENV, "").strip()
    if value in ("", "1"):
        return True
    if value == "0":
        return False
    raise UserError(f"{COMPILED_BODY_ENV} must be 0 or 1, not {value!r}")


def _version_tuple(text: str) -> tuple[int, int, int] | None:
    """(major, minor, patch) of a version string such as ``4.0.1`` (``4.2.0rc1``: its
    release part); None if it does not start with three numbers."""
    found = re.match(r"(\d+)\.(\d+)\.(\d+)", text)
    return None if found is None else (int(found[1]), int(found[2]), int(found[3]))


def _library_name(version: str) -> str:
    """The file name of libmujoco in the ``mujoco`` package of ``version`` on this platform."""
    if sys.platform == "win32":
        return "mujoco.dll"
    if sys.platform == "darwin":
        return f"libmujoco.{version}.dylib"
    return f"libmujoco.so.{version}"


def mujoco_library() -> ctypes.CDLL:
    """The libmujoco that the ``mujoco`` package has loaded (its Python extensions link it
    by name; on Windows its ``__init__`` loads it by path), taken where the package ships it
    and, where the platform allows, only if already loaded (``RTLD_NOLOAD``), so that this is
    never a second copy. OSError if it is not there."""
    path = os.path.join(os.path.dirname(mujoco.__file__), _library_name(mujoco.__version__))
    if not os.path.isfile(path):
        raise OSError(f"no {os.path.basename(path)} in {os.path.dirname(path)}")
    mode = ctypes.DEFAULT_MODE | getattr(os, "RTLD_NOLOAD", 0)
    return ctypes.CDLL(path, mode=mode)


def header_signatures(header: str) -> dict[str, str]:
    """The signatures of the :data:`C_SIGNATURES` functions declared (``MJAPI ...;``) in the
    text of ``mujoco.h``, in the same form; a function not declared is left out."""
    found = {}
    for name in C_SIGNATURES:
        decl = re.search(rf"MJAPI\s+([\w\s*]+?)\s*\b{name}\s*\(([^)]*)\)\s*;", header)
        if decl is None:
            continue
        params = []
        for param in decl[2].split(","):
            tokens = re.findall(r"\w+|\*|\[", param)  # const mjModel* m -> const mjModel * m
            tokens = [tok for tok in tokens if tok != "const"]
            array = "[" in tokens  # mjtNum fromto[6] -> mjtNum* (the 6 dropped with the name)
            tokens = tokens[: tokens.index("[")] if array else tokens
            words = [tok for tok in tokens if tok != "*"]
            if len(words) > 1 and tokens[-1] == words[-1]:
                tokens = tokens[:-1]  # the parameter's name
            params.append("".join(tokens) + ("*" if array else ""))
        result = "".join(decl[1].split())
        found[name] = f"{result}({','.join(params)})"
    return found


def header_mismatch(header: str, *, version: str) -> str | None:
    """Why ``header`` (the text of ``mujoco.h``) does not declare what :data:`C_SIGNATURES`
    says or is not the header of the loaded library (its ``mjVERSION_HEADER`` against
    ``mujoco.mj_version()``), in a few words; None if it does and is. ``version``: the
    ``mujoco`` version, for the message."""
    stated = re.search(r"#define\s+mjVERSION_HEADER\s+(\d+)", header)
    if stated is None or int(stated[1]) != mujoco.mj_version():
        return f"the C header of mujoco {version} is not that of its library"
    declared = header_signatures(header)
    for name, want in C_SIGNATURES.items():
        if declared.get(name) != want:
            got = declared.get(name, "not declared")
            return f"mujoco {version} declares {name} as {got}, not {want}"
    return None


def mujoco_unsupported() -> str | None:
    """None if the installed ``mujoco`` is one the compiled body is built for; otherwise
    why not, in a few words (a version outside :data:`MUJOCO_SUPPORTED`, a single-precision
    build, no ``_address`` on the structs, the library not where the package ships it or not
    the one it loaded, C signatures in its header other than :data:`C_SIGNATURES`)."""
    version = str(getattr(mujoco, "__version__", "?"))
    parsed = _version_tuple(version)
    lo, hi = MUJOCO_SUPPORTED
    if parsed is None or not lo <= parsed < hi:
        span = f"{'.'.join(map(str, lo))} to before {'.'.join(map(str, hi))}"
        return f"mujoco {version} is outside the versions it is built for ({span})"
    if getattr(mujoco, "MJTNUM_BYTES", 8) != 8:
        return f"mujoco {version} is built with single-precision mjtNum"
    if not (hasattr(mujoco.MjModel, "_address") and hasattr(mujoco.MjData, "_address")):
        return f"mujoco {version} does not give its structs' addresses (MjModel._address)"
    try:
        lib = mujoco_library()
    except OSError as e:
        return f"the library of mujoco {version} was not found ({e})"
    lib.mj_versionString.restype = ctypes.c_char_p
    loaded = lib.mj_versionString().decode(errors="replace")
    if loaded != version or mujoco.mj_versionString() != version:
        return f"mujoco {version} has loaded libmujoco {loaded}"
    path = os.path.join(os.path.dirname(mujoco.__file__), "include", "mujoco", "mujoco.h")
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            header = f.read()
    except OSError:
        return None  # a package without its C header: the version and the self-check stand
    return header_mismatch(header, version=version)


def mujoco_functions() -> tuple[int, int, int, int]:
    """Addresses of (mj_kinematics, mj_step, mj_geomDistance, mj_forward) in the package's
    libmujoco (:func:`mujoco_library`)."""
    lib = mujoco_library()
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


# ----------------------------------------------------------------------------- checks
@njit(cache=True, _nrt=False)
def self_check_calls(functions, m, d, g1, g2):
    """``mj_forward``, ``mj_step``, ``mj_kinematics`` of the model and data at addresses
    ``m``, ``d`` through the compiled C calls, then ``mj_geomDistance(m, d, g1, g2, 1, NULL)``
    (0.0 without a pair, ``g1`` < 0). ``functions``: (4,) int64, :func:`mujoco_functions`."""
    call_model_data(functions[3], m, d)
    call_model_data(functions[1], m, d)
    call_model_data(functions[0], m, d)
    if g1 < 0:
        return 0.0
    return call_geom_distance(functions[2], m, d, g1, g2, 1.0)


# what self_check compares: every mjData array the compiled body's calls write or read back
SELF_CHECK_FIELDS = (
    "time",
    "qpos",
    "qvel",
    "qacc",
    "qacc_warmstart",
    "act",
    "qfrc_actuator",
    "qfrc_constraint",
    "xpos",
    "xquat",
    "geom_xpos",
    "geom_xmat",
    "site_xpos",
    "sensordata",
)


def _geom_pair(model) -> tuple[int, int]:
    """Two solid geoms (sphere to box) on different bodies, (-1, -1) if there are none."""
    solid = [
        g
        for g in range(model.ngeom)
        if int(mujoco.mjtGeom.mjGEOM_SPHERE) <= model.geom_type[g] <= int(mujoco.mjtGeom.mjGEOM_BOX)
    ]
    for g1 in solid:
        for g2 in solid:
            if model.geom_bodyid[g2] != model.geom_bodyid[g1]:
                return g1, g2
    return -1, -1


def self_check(physics, *, functions: tuple[int, int, int, int] | None = None) -> str | None:
    """None if one ``mj_forward``, ``mj_step``, ``mj_kinematics`` and ``mj_geomDistance`` of
    a scratch copy of ``physics``'s data (joints moving, actuators pushing) through the
    compiled calls (:func:`self_check_calls` with ``functions``, default
    :func:`mujoco_functions`) leave it bit for bit as the public API (``mujoco.mj_forward``
    & co.) leaves another copy; otherwise the first field that differs, in a few words.
    ``physics`` itself is not touched."""
    model, data = physics.model.ptr, physics.data.ptr
    fns = np.array(mujoco_functions() if functions is None else functions, dtype=np.int64)
    compiled, public = copy.copy(data), copy.copy(data)
    for d in (compiled, public):
        d.qvel[:] = np.linspace(-1.0, 1.0, model.nv)
        d.ctrl[:] = np.linspace(-0.5, 0.5, model.nu)
    g1, g2 = _geom_pair(model)
    got = self_check_calls(fns, model._address, compiled._address, g1, g2)
    mujoco.mj_forward(model, public)
    mujoco.mj_step(model, public)
    mujoco.mj_kinematics(model, public)
    want = mujoco.mj_geomDistance(model, public, g1, g2, 1.0, None) if g1 >= 0 else 0.0
    for name in SELF_CHECK_FIELDS:
        a, b = np.asarray(getattr(compiled, name)), np.asarray(getattr(public, name))
        if a.tobytes() != b.tobytes():
            return f"a step through the compiled calls differs from the public API ({name})"
    if np.float64(got).tobytes() != np.float64(want).tobytes():
        return "mj_geomDistance through the compiled call differs from the public API"
    return None


def _zero_clock() -> float:
    return 0.0


@contextmanager
def quiet_timers() -> Iterator[None]:
    """MuJoCo's profiler clock stopped for the block, restored after.

    The ``mujoco`` bindings install a timer callback (``mjcb_time``) that reads the system's
    monotonic clock twice per timed stage of every ``mj_step`` and ``mj_forward``, for the
    statistics in ``mjData.timer``, which mjgoals never reads; on a physics-mode body step
    that is about a sixth of the time. MuJoCo has no switch for its timers (no ``mjDSBL_``
    flag); its Python bindings' manual (Callbacks) documents installing a native callback:
    a ctypes pointer to a native function passed to ``mujoco.set_mjcb_time``, called without
    the GIL. This installs a native clock that always reads 0, so the timers record 0, as
    MuJoCo's do with no callback installed (Programming, Simulation: "Otherwise all timer
    durations are 0"); the physics does not read the clock and stays the same to the bit
    (``tests/test_compiled_mujoco.py``). ``mujoco.set_mjcb_time(None)`` does not stop the
    clock: in mujoco 4 it puts the bindings' default clock back. On exit the callback that
    was there (``mujoco.get_mjcb_time()``; None: the bindings' default) is put back. Like
    every ``mjcb_`` callback, it is global to the process."""
    compiled_clock = cfunc(types.float64(), cache=True)(_zero_clock)
    clock = compiled_clock.ctypes
    # the ctypes pointer keeps its machine code alive for as long as the bindings hold it
    # (another block may restore it after this one has ended)
    clock.compiled = compiled_clock
    previous = mujoco.get_mjcb_time()
    mujoco.set_mjcb_time(clock)
    try:
        yield
    finally:
        mujoco.set_mjcb_time(previous)


# ----------------------------------------------------------------------------- the step
class BodyBuffers(NamedTuple):
    """What :func:`body_step` reads and writes, by name (numba takes the named tuple as one
    argument): views of MuJoCo's memory and of the touch model's and collision test's buffers,
    so a step through them is a step of the physics itself."""

    ints: np.ndarray  # (N_INTS,) int64: addresses, flags, substeps, collision code, touch gap
    prm: np.ndarray  # (2, 6) joint ranges lo, hi [rad] of the command (BodyPhysics)
    qpos6: np.ndarray  # (6,) view of qpos
    qvel6: np.ndarray  # (6,) view of qvel
    qvel: np.ndarray  # (nv,) for set_posture
    qacc_warmstart: np.ndarray  # (nv,) for set_posture
    servo_state: np.ndarray  # (6,) view of act: the servos' commanded targets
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
        for none); None if one of them has no compiled form, if :data:`COMPILED_BODY_ENV` is
        0, or (with a :class:`MujocoFallbackWarning`) if the installed MuJoCo fails
        :func:`mujoco_unsupported` or :func:`self_check`: then use the Python path."""
        if not isinstance(physics, BodyPhysics) or type(touch_model) is not GaussianTouch:
            return None
        if not compiled_body_wanted():
            return None
        pb = physics.fast_buffers()
        tb = touch_model.observe_buffers(physics)
        if tb is None:
            return None
        reason = mujoco_unsupported()
        functions = None if reason else mujoco_functions()
        reason = reason or self_check(physics, functions=functions)
        if reason is not None:
            fallback_notice(reason)
            return None
        fk, fs, fg, ff = functions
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
                servo_state=pb["servo_state"],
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
    if not apply_command(target, b.prm, b.qpos6, b.qvel6, b.ctrl, kinematic):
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
    ``clipped`` (6,) [rad], qvel = 0, warm start = 0, ctrl = the servos' commanded targets
    (act) = ``clipped``, then ``mj_forward``. ``b``: the :class:`BodyBuffers`."""
    qpos6, qvel, qacc_warmstart, ctrl, servo_state = (
        b.qpos6,
        b.qvel,
        b.qacc_warmstart,
        b.ctrl,
        b.servo_state,
    )
    for j in range(6):
        qpos6[j] = clipped[j]
    for j in range(qvel.shape[0]):
        qvel[j] = 0.0
    for j in range(qacc_warmstart.shape[0]):
        qacc_warmstart[j] = 0.0
    for j in range(6):
        ctrl[j] = clipped[j]
        servo_state[j] = clipped[j]
    ints = b.ints
    call_model_data(ints[I_FORWARD], ints[I_MODEL], ints[I_DATA])
