"""The compiled body and the installed MuJoCo (mjgoals.body.compiled).

The compiled body calls MuJoCo's C functions by address, so it runs only on the MuJoCo
versions it is built for and only after a self-check of those calls; otherwise, and with
``MJGOALS_COMPILED_BODY=0``, the runner keeps its Python loop through MuJoCo's public API, and
both paths give byte-identical run directories. ``.ci/run`` runs this file on the oldest and
the newest supported MuJoCo.
"""

from __future__ import annotations

import contextlib
import copy
import ctypes
import sys
import tomllib
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest
import test_fastloop as fastloop_tests

from mjgoals.agent.agent import Agent
from mjgoals.body import compiled
from mjgoals.body.collision import make_self_collision
from mjgoals.body.compiled import (
    C_SIGNATURES,
    COMPILED_BODY_ENV,
    MUJOCO_SUPPORTED,
    CompiledBody,
    MujocoFallbackWarning,
    compiled_body_wanted,
    header_mismatch,
    header_signatures,
    mujoco_functions,
    mujoco_library,
    mujoco_unsupported,
    quiet_timers,
    self_check,
)
from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run.fastloop import FastLoop
from mjgoals.run.runner import run
from mjgoals.task import make_env

ROOT = Path(__file__).resolve().parents[1]


def _build(mode: str = "physics"):
    env = make_env(load_config(sets=[f"body.mode={mode}"]))
    return CompiledBody.build(env.physics, env.task.touch_model, make_self_collision(env.physics))


def _run(tmp_path, name: str, sets: list[str], monkeypatch) -> tuple[dict, int]:
    """A run into ``tmp_path / name``; its summary and how many compiled-loop calls it made."""
    calls = []
    original = FastLoop.run_trials

    def counted(self, left, logs=None, **kw):
        calls.append(left)
        return original(self, left, logs, **kw)

    with monkeypatch.context() as m:
        m.setattr(FastLoop, "run_trials", counted)
        summary = run(load_config(sets=sets), tmp_path / name, progress=False)
    return summary, len(calls)


# ----------------------------------------------------------------------------- the two paths
@pytest.mark.parametrize(
    "sets",
    [
        ["body.mode=kinematic", "run.timesteps=6000"],
        ["body.mode=physics", "run.timesteps=4000"],
    ],
    ids=["kinematic", "physics"],
)
def test_forced_fallback_gives_the_compiled_bodys_run(tmp_path, monkeypatch, sets):
    sets = [*sets, "run.seed=3", "run.stop_when_converged=false"]
    monkeypatch.delenv(COMPILED_BODY_ENV, raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MujocoFallbackWarning)
        fast, fast_calls = _run(tmp_path, "compiled", sets, monkeypatch)
        monkeypatch.setenv(COMPILED_BODY_ENV, "0")
        slow, slow_calls = _run(tmp_path, "fallback", sets, monkeypatch)  # no warning: asked
    assert fast_calls > 0 and slow_calls == 0
    assert fast["trials"] > 10
    assert fastloop_tests._strip(fast) == fastloop_tests._strip(slow)
    fastloop_tests._assert_same(
        fastloop_tests._files(tmp_path / "compiled"), fastloop_tests._files(tmp_path / "fallback")
    )


def test_the_switch_reads_0_or_1(monkeypatch):
    assert compiled_body_wanted({}) and compiled_body_wanted({COMPILED_BODY_ENV: "1"})
    assert compiled_body_wanted({COMPILED_BODY_ENV: ""})
    assert not compiled_body_wanted({COMPILED_BODY_ENV: " 0 "})
    with pytest.raises(UserError, match=f"{COMPILED_BODY_ENV} must be 0 or 1, not 'off'"):
        compiled_body_wanted({COMPILED_BODY_ENV: "off"})
    monkeypatch.setenv(COMPILED_BODY_ENV, "0")
    assert _build() is None
    monkeypatch.setenv(COMPILED_BODY_ENV, "1")
    assert _build() is not None


# ----------------------------------------------------------------------------- the checks
def test_the_installed_mujoco_is_supported_and_its_library_is_the_loaded_one():
    assert mujoco_unsupported() is None, mujoco_unsupported()
    lib = mujoco_library()
    lib.mj_versionString.restype = ctypes.c_char_p
    assert lib.mj_versionString().decode() == mujoco.__version__
    if sys.platform.startswith("linux"):  # the very file the bindings mapped, no second copy
        mapped = {line.split()[-1] for line in open("/proc/self/maps")}
        mapped = {m for m in mapped if Path(m).name.startswith("libmujoco.so")}
        assert mapped == {str(Path(lib._name).resolve())}
    assert len(set(mujoco_functions())) == 4


@pytest.mark.parametrize("version", ["5.0.0", "4.0.0", "3.17.0", "4.x"])
def test_an_unsupported_version_falls_back_with_one_notice(monkeypatch, version):
    monkeypatch.setattr(mujoco, "__version__", version)
    assert mujoco_unsupported().startswith(f"mujoco {version} is outside")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("default")  # Python's own: once per place a warning is issued
        cfg = load_config(sets=["body.mode=physics"])
        env = make_env(cfg)
        agent, test = Agent.for_env(cfg, 0, env), make_self_collision(env.physics)
        for _ in range(3):
            assert FastLoop.build(agent, env, test, threshold=0.1) is None
    notices = [w for w in seen if issubclass(w.category, MujocoFallbackWarning)]
    assert len(notices) == 1
    text = str(notices[0].message)
    assert "\n" not in text and f"mujoco {version}" in text and "Python API" in text
    w = notices[0]  # as Python prints it: one line, no source line under it
    printed = warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line)
    assert printed.count("\n") == 1 and printed.endswith("(the same results, slower)\n")


def test_a_single_precision_build_falls_back(monkeypatch):
    monkeypatch.setattr(mujoco, "MJTNUM_BYTES", 4, raising=False)
    assert "single-precision" in mujoco_unsupported()
    with pytest.warns(MujocoFallbackWarning, match="single-precision"):
        assert _build() is None


def _header() -> str:
    path = Path(mujoco.__file__).parent / "include" / "mujoco" / "mujoco.h"
    if not path.is_file():
        pytest.skip("this mujoco package ships no C header")
    return path.read_text(errors="replace")


def test_the_installed_header_declares_the_signatures_the_calls_are_written_for():
    header = _header()
    assert header_signatures(header) == C_SIGNATURES
    assert header_mismatch(header, version=mujoco.__version__) is None
    # another parameter, another return type, a function gone, another version's header
    changed = header.replace("int geom2, mjtNum distmax", "int geom2, int flags, mjtNum distmax")
    assert "declares mj_geomDistance as mjtNum(mjModel*,mjData*,int,int,int,mjtNum,mjtNum*)" in (
        header_mismatch(changed, version="x")
    )
    changed = header.replace("MJAPI void mj_step(", "MJAPI int mj_step(")
    assert "declares mj_step as int(mjModel*,mjData*)" in header_mismatch(changed, version="x")
    changed = header.replace("MJAPI void mj_kinematics(", "MJAPI void mj_kinematics2(")
    assert "mj_kinematics as not declared" in header_mismatch(changed, version="x")
    changed = header.replace("#define mjVERSION_HEADER ", "#define mjVERSION_HEADER 9")
    assert "not that of its library" in header_mismatch(changed, version="x")


def test_other_c_signatures_fall_back(monkeypatch):
    _header()
    monkeypatch.setitem(C_SIGNATURES, "mj_step", "void(mjModel*,mjData*,int)")
    with pytest.warns(MujocoFallbackWarning, match="declares mj_step as void"):
        assert _build() is None


def test_bindings_without_raw_addresses_fall_back(monkeypatch):
    monkeypatch.delattr(mujoco.MjData, "_address")
    with pytest.warns(MujocoFallbackWarning, match="_address"):
        assert _build() is None


def test_a_library_that_is_not_the_loaded_one_falls_back(monkeypatch, tmp_path):
    # the package's directory without its library (as if the wheel's layout had changed)
    fake = tmp_path / "mujoco" / "__init__.py"
    fake.parent.mkdir()
    fake.write_text("")
    monkeypatch.setattr(mujoco, "__file__", str(fake))
    assert "was not found" in mujoco_unsupported()
    with pytest.warns(MujocoFallbackWarning, match="was not found"):
        assert _build() is None


def test_the_self_check_passes_and_catches_wrong_calls(monkeypatch):
    for mode in ("kinematic", "physics"):
        env = make_env(load_config(sets=[f"body.mode={mode}"]))
        before = env.physics.get_state().tobytes(), copy.copy(env.physics.data.ptr.qacc)
        assert self_check(env.physics) is None
        assert env.physics.get_state().tobytes() == before[0]  # its copies only
        assert env.physics.data.ptr.qacc.tobytes() == before[1].tobytes()
    kin, step, dist, fwd = mujoco_functions()
    swapped = (kin, fwd, dist, step)  # mj_step and mj_forward exchanged: same signature
    assert "differs from the public API" in self_check(env.physics, functions=swapped)
    monkeypatch.setattr(compiled, "mujoco_functions", lambda: swapped)
    with pytest.warns(MujocoFallbackWarning, match="differs from the public API"):
        assert _build() is None


def test_pyproject_asks_for_the_supported_range():
    path = ROOT / "pyproject.toml"
    if not path.is_file():
        pytest.skip("not in a source checkout")
    deps = tomllib.loads(path.read_text())["project"]["dependencies"]
    (spec,) = [d for d in deps if d.startswith("mujoco")]
    lo, hi = (".".join(map(str, v)) for v in MUJOCO_SUPPORTED)
    assert spec.replace(" ", "") in {f"mujoco>={lo},<{hi}", f"mujoco>={lo},<{hi.split('.')[0]}"}


# ----------------------------------------------------------------------------- the timers
def _stepped(model, data, n: int = 20):
    d = copy.copy(data)
    d.qvel[:] = 0.5
    for _ in range(n):
        mujoco.mj_step(model, d)
    return d


def test_quiet_timers_stops_the_clock_not_the_physics():
    env = make_env(load_config(sets=["body.mode=physics"]))
    model, data = env.physics.model.ptr, env.physics.data.ptr
    step = mujoco.mjtTimer.mjTIMER_STEP
    timed = _stepped(model, data)
    assert timed.timer[step].number == 20 and timed.timer[step].duration > 0
    with quiet_timers():
        quiet = _stepped(model, data)
    assert quiet.timer[step].number == 20 and quiet.timer[step].duration == 0.0
    assert _stepped(model, data).timer[step].duration > 0  # the default clock is back
    for name in ("time", "qpos", "qvel", "qacc", "act", "sensordata", "site_xpos"):
        a, b = np.asarray(getattr(timed, name)), np.asarray(getattr(quiet, name))
        assert a.tobytes() == b.tobytes(), name


def test_quiet_timers_puts_back_a_users_clock():
    ticks = []

    def clock():
        ticks.append(1)
        return float(len(ticks))

    mujoco.set_mjcb_time(clock)
    try:
        with quiet_timers():
            assert mujoco.get_mjcb_time() is not clock
        assert mujoco.get_mjcb_time() is clock
    finally:
        mujoco.set_mjcb_time(None)


def test_runs_with_and_without_quiet_timers_agree(tmp_path, monkeypatch):
    import mjgoals.run.runner as runner

    sets = ["body.mode=physics", "run.timesteps=3000", "run.seed=5"]
    run(load_config(sets=sets), tmp_path / "quiet", progress=False)
    monkeypatch.setattr(runner, "quiet_timers", contextlib.nullcontext)
    run(load_config(sets=sets), tmp_path / "timed", progress=False)
    fastloop_tests._assert_same(
        fastloop_tests._files(tmp_path / "quiet"), fastloop_tests._files(tmp_path / "timed")
    )
