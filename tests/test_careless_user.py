"""What a careless user meets first: settings without bounds, bad arguments to the API, the
help texts, ``--version``, the progress bar's last frame, a missing optional extra."""

from __future__ import annotations

import dataclasses
import math
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import (
    CHOICES,
    INFINITE_OK,
    RANGES,
    Config,
    ConfigError,
    bounds_table,
    load_config,
    validate,
)
from mjgoals.run.rundir import checkpoint_info

ROOT = Path(__file__).resolve().parents[1]


def _err(capsys, argv, code=2) -> str:
    assert main(argv) == code
    e = capsys.readouterr().err.strip()
    assert "\n" not in e and "Traceback" not in e, e
    return e


# ------------------------------------------------------------------------------ settings
def _settings():
    cfg = Config()
    for sec in fields(cfg):
        for f in fields(getattr(cfg, sec.name)):
            yield sec.name, f.name, getattr(getattr(cfg, sec.name), f.name)


def test_every_numeric_setting_has_finite_bounds_around_its_default():
    for section, key, default in _settings():
        if isinstance(default, bool):
            continue
        if isinstance(default, str):
            assert (section, key) in CHOICES, f"{section}.{key} has no choices"
            continue
        assert (section, key) in RANGES, f"{section}.{key} has no bounds"
        lo, hi = RANGES[(section, key)]
        assert math.isfinite(lo), f"{section}.{key}"
        assert math.isfinite(hi) or (section, key) in INFINITE_OK, f"{section}.{key}"
        for x in default if isinstance(default, tuple) else (default,):
            assert lo <= x <= hi, f"{section}.{key} default {x} outside [{lo}, {hi}]"
    assert {row[0] for row in bounds_table()} == {f"{s}.{k}" for s, k in RANGES}


@pytest.mark.parametrize(
    "sets, message",
    [
        (["run.reset_window=1000000000000000000"], "run.reset_window = 1000000000000000000 is"),
        (["run.goal_window=100000000"], "run.goal_window = 100000000 is out of range"),
        (["run.timesteps=1e15"], "run.timesteps = 1000000000000000 is out of range"),
        (["knowledge.memory_size=100000000"], "knowledge.memory_size = 100000000 is out"),
        (["touch.sigma=1e300"], "touch.sigma = 1e+300 is out of range"),
        (["goal_generator.retina_x=[-1e300, 1]"], "goal_generator.retina_x = (-1e+300, 1.0)"),
        (["goal_generator.retina_sensor_y=1e9"], "goal_generator.retina_sensor_y = 1000000000"),
        (["run.seed=" + "9" * 5000], "run.seed must be an integer, got '999"),
    ],
)
def test_settings_out_of_bounds_are_one_line_errors(sets, message):
    with pytest.raises(ConfigError) as exc:
        load_config(sets=sets)
    text = str(exc.value)
    assert message in text and "\n" not in text and len(text) < 200, text


def test_validate_refuses_values_of_the_wrong_type():
    cfg = Config()
    for section, key, bad in (
        ("run", "seed", "x"),
        ("run", "reset_window", 2.5),
        ("run", "stop_when_converged", 1),
        ("body", "mode", None),
        ("goal_generator", "retina_x", (0.0,)),
    ):
        sec = dataclasses.replace(getattr(cfg, section), **{key: bad})
        with pytest.raises(ConfigError, match=f"{section}.{key} must be of type"):
            validate(dataclasses.replace(cfg, **{section: sec}))
    # an int is a float setting's value; a huge int is a range error, not an OverflowError
    validate(dataclasses.replace(cfg, predictor=dataclasses.replace(cfg.predictor, tau_xi=2)))
    huge = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=10**400))
    with pytest.raises(ConfigError, match="run.seed = .* is out of range"):
        validate(huge)


def test_deeply_nested_and_huge_config_files_are_one_line_errors(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("[goal_generator]\nretina_x = " + "[" * 5000 + "]" * 5000 + "\n")
    assert "nested too deeply" in _err(capsys, ["config", "--config", str(deep)])
    nested = tmp_path / "nested.toml"  # parseable, but a list of lists is not two numbers
    nested.write_text("[goal_generator]\nretina_x = " + "[" * 50 + "]" * 50 + "\n")
    assert "must be a list of 2 numbers" in _err(capsys, ["config", "--config", str(nested)])
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 200_000)
    assert "not a config file" in _err(capsys, ["config", "--config", str(big)])


def test_a_huge_reset_window_is_refused_before_the_run_starts(tmp_path):
    """It used to pass validation: a 3,000-timestep run then never ended (the benchmark's
    recall stepped through the reset window in Python, collecting every step) and ignored
    the first SIGTERM. Now the run exits at once with one line, whenever the signal comes."""
    out = tmp_path / "r"
    cmd = [sys.executable, "-m", "mjgoals", "run", "--mode", "kinematic", "--no-progress"]
    cmd += ["--timesteps", "3000", "--out", str(out)]
    cmd += ["--set", "run.reset_window=1000000000000000000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # still running: it must honour a SIGTERM
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 2, err
    assert len(err.strip().splitlines()) == 1 and "run.reset_window" in err, err
    assert not out.exists()


@pytest.mark.slow
def test_sigterm_is_prompt_at_the_longest_trials_the_bounds_allow(tmp_path):
    """The compiled loop serves signals at trial ends: at the largest reset and goal windows
    a SIGTERM during the loop still ends the run within seconds, with its one line."""
    lo_hi = {k: RANGES[("run", k)][1] for k in ("reset_window", "goal_window")}
    out = tmp_path / "r"
    cmd = [sys.executable, "-m", "mjgoals", "run", "--mode", "kinematic", "--no-progress"]
    cmd += ["--timesteps", str(RANGES[("run", "timesteps")][1]), "--out", str(out)]
    for key, value in lo_hi.items():
        cmd += ["--set", f"run.{key}={value}"]
    cmd += ["--set", "run.stop_when_converged=false", "--set", "run.checkpoint_seconds=0.5"]
    cmd += ["--set", "benchmark.schedule=linear", "--set", "benchmark.evaluations=0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240  # imports and (cold cache) compilation
        while time.monotonic() < deadline and proc.poll() is None:
            info = checkpoint_info(out) if (out / "checkpoint.json").exists() else None
            if info is not None and info["timestep"] > 0:  # inside the trial loop
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1]
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        waited = time.monotonic() - sent
    finally:
        proc.kill()
    assert waited < 10, f"{waited:.1f} s after SIGTERM"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted: checkpoint at timestep" in lines[0], err
    assert proc.returncode == 130


# ------------------------------------------------------------------------- the API
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"seed": "x"}, "seed must be None, an integer in"),
        ({"seed": -1}, "seed must be None, an integer in"),
        ({"seed": 2**40}, "seed must be None, an integer in"),
        ({"seed": 1.5}, "seed must be None, an integer in"),
        ({"substeps": 10**9}, "substeps must be in [1, 100]"),
        ({"time_limit": float("nan")}, "time_limit must be a number > 0"),
        ({"time_limit": "10"}, "time_limit must be a number > 0"),
        ({"step_limit": 0}, "step_limit must be None or an integer >= 1"),
        ({"step_limit": 2.5}, "step_limit must be None or an integer >= 1"),
        ({"environment_kwargs": {"bogus": 1}}, "unknown option(s) bogus"),
    ],
)
def test_load_refuses_bad_arguments_with_a_value_error(kwargs, message):
    import mjgoals

    with pytest.raises(ValueError) as exc:
        mjgoals.load("kinematic", **kwargs)
    assert message in str(exc.value)


def test_load_accepts_every_documented_seed():
    import mjgoals

    for seed in (None, 0, 2**32 - 1, np.int64(7), np.random.RandomState(3)):
        mjgoals.load("kinematic", seed=seed).reset()


def test_gym_reset_refuses_a_bad_seed_with_a_value_error():
    gymnasium = pytest.importorskip("gymnasium")
    import mjgoals.gym  # noqa: F401

    env = gymnasium.make("mjgoals/BodyKinematic-v0")
    for seed in (-1, "x", 1.5, True):
        with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
            env.reset(seed=seed)
    a, _ = env.reset(seed=np.int64(5))
    b, _ = env.reset(seed=5)
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_gym_without_gymnasium_names_the_extra():
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "try:\n    import mjgoals.gym\n"
        "except ModuleNotFoundError as e:\n    print(e.name, '|', e)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.stdout.startswith("gymnasium |"), res.stdout + res.stderr
    assert "pip install 'mjgoals[gym]'" in res.stdout


def test_the_gym_extra_brings_what_record_video_needs():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    gym = " ".join(extras["optional-dependencies"]["gym"])
    assert "gymnasium" in gym and "moviepy" in gym


def test_record_video_writes_an_mp4(tmp_path):
    gymnasium = pytest.importorskip("gymnasium")
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    from mjgoals.body.rendering import gl_available

    if not gl_available()[0]:
        pytest.skip("no GL backend")
    import mjgoals.gym  # noqa: F401

    env = gymnasium.make("mjgoals/BodyKinematic-v0", render_mode="rgb_array", max_episode_steps=20)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True)
    env.reset(seed=0)
    for _ in range(20):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


# -------------------------------------------------------------------------- the CLI
def test_version(capsys):
    import mjgoals

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"mjgoals {mjgoals.__version__}"


def test_config_bounds_lists_every_bounded_key(capsys):
    assert main(["config", "--bounds"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    assert rows[0] == ["key", "default", "min", "max"]
    table = {r[0]: r[1:] for r in rows[1:]}
    assert table["run.reset_window"] == ["10", "1", "1000"]
    assert table["run.checkpoint_seconds"][2] == "inf"
    assert len(table) == len(RANGES)


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["sweep", "--out", "S", "--seeds", "100000000"],
            "--seeds must be <= 10_000, got 100000000",
        ),
        (
            ["sweep", "--out", "S", "--seeds", "2", "--workers", "100000"],
            "--workers must be <= 1024",
        ),
        (
            ["sweep", "--out", "S", "--seeds", "2", "--base-seed", "99999999999"],
            "--base-seed must be <=",
        ),
        (
            [
                "sweep",
                "--out",
                "S",
                "--seeds",
                "101",
                "--grid",
                "predictor.tau_xi=1,2,3,4,5,6,7,8,9,10",
            ]
            + ["--grid", "predictor.learning_rate=0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1.0"],
            "100 x 101 seeds = 10_100 runs; at most",
        ),
        (
            ["compare", "--out", "C", "--agents", "random,babbling", "--seeds", "100000000"]
            + ["--mode", "kinematic", "--timesteps", "100"],
            "--seeds must be <= 10_000, got 100000000",
        ),
        (["episode", "--steps", "1000000000000"], "--steps must be in [1, 1_000_000]"),
        (["evaluate", "NOWHERE", "--repeats", "100000000"], "--repeats must be in [1, 1000]"),
        (["evaluate", "NOWHERE", "--max-steps", "10000000"], "--max-steps must be in"),
        (["evaluate", "NOWHERE", "--start-noise", "1e300"], "--start-noise must be in"),
    ],
)
def test_counts_without_bounds_are_one_line_errors(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert message in _err(capsys, argv)
    assert list(tmp_path.iterdir()) == []  # refused before anything was written


def _help(capsys, command: str) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return capsys.readouterr().out


def test_help_texts_are_plain_and_give_defaults(capsys):
    episode = _help(capsys, "episode")
    assert "``" not in episode
    assert episode.count("(default:") == 4  # every option described, with its default
    run = " ".join(_help(capsys, "run").split())
    d = Config()
    assert f"run.seed; default {d.run.seed}" in run
    assert f"body.mode; default {d.body.mode}" in run
    assert f"run.timesteps; default {d.run.timesteps:_}" in run


# ---------------------------------------------------------------------- progress bar
def test_the_progress_bar_ends_on_the_final_state(capsys):
    from mjgoals.run.paper_job import status_line
    from mjgoals.run.progress import Progress

    cfg = load_config(sets=["run.timesteps=20000"])
    bar = Progress(cfg, 0, 0)
    bar.update(18_000, 240, status_line(240, np.full(25, 0.5)))
    psi = np.zeros(25)
    psi[:6] = 0.95
    bar.update(20_000, 273, status_line(273, psi))  # within the refresh interval: not drawn yet
    bar.close()
    last = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert "100%" in last and "20.0k/20.0k" in last, last
    assert "trial 273" in last and "competent 6/25" in last, last
    # the run's end inside a trial, given to close
    bar = Progress(cfg, 0, 0)
    bar.update(19_950, 272, status_line(272, psi))
    bar.close(20_000, 272, status_line(272, psi))
    last = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert "20.0k/20.0k" in last and "trial 272" in last, last
