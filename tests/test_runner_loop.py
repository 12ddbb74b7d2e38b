"""The runner's hot loop with the agent: early stopping, trial reset, the paper preset."""

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.run.rundir import RunDir
from mjgoals.run.runner import run


@pytest.mark.slow
def test_early_stop_after_converged_hold(tmp_path):
    hold = 3000
    sets = ["body.mode=kinematic", "run.timesteps=400000", "run.seed=0"]
    s = run(load_config(sets=[*sets, f"run.converged_hold={hold}"]), tmp_path / "a", progress=False)
    assert s["stopped_early"] and s["finished"] and s["converged"]
    assert s["timesteps"] < 400000
    # it stops at the first trial end at least `hold` timesteps after the last convergence
    assert hold <= s["timesteps"] - s["converged_timestep"] < hold + 110
    t = RunDir(tmp_path / "a").trials()
    assert t["end_timestep"][-1] == s["timesteps"]
    # without early stopping the same seed runs on; converged_hold=0 stops at convergence
    s0 = run(load_config(sets=[*sets, "run.converged_hold=0"]), tmp_path / "b", progress=False)
    assert s0["stopped_early"] and s0["timesteps"] == s0["converged_timestep"]
    assert s0["converged_timestep"] == s["converged_timestep"] or s0["timesteps"] < s["timesteps"]
    cut = s["timesteps"] + 2000
    s1 = run(
        load_config(sets=[*sets, f"run.timesteps={cut}", "run.stop_when_converged=false"]),
        tmp_path / "c",
        progress=False,
    )
    assert not s1["stopped_early"] and s1["timesteps"] == cut


def _trials(path):
    return (path / "trials.csv").read_bytes()


def test_trial_reset_move_kinematic_equals_rest_physics_differs(tmp_path):
    def go(mode, reset, steps):
        out = tmp_path / f"{mode}-{reset}"
        sets = [f"body.mode={mode}", f"body.trial_reset={reset}", f"run.timesteps={steps}"]
        run(load_config(sets=sets), out, progress=False)
        return out

    # kinematic: the reset window's first step puts the body at rest either way
    a, b = go("kinematic", "rest", 6000), go("kinematic", "move", 6000)
    assert _trials(a) == _trials(b)
    # physics: with "move" the body must travel back during the reset window
    c, d = go("physics", "rest", 3000), go("physics", "move", 3000)
    assert _trials(c) != _trials(d)
    t = RunDir(d).trials()
    assert len(t["trial"]) > 10 and (t["duration"] <= 110).all()


def test_paper_preset_runs_from_the_command_line(tmp_path):
    out = tmp_path / "paper"
    argv = ["run", "--preset", "paper", "--mode", "kinematic", "--timesteps", "5000"]
    assert main([*argv, "--seed", "2", "--out", str(out), "--no-progress"]) == 0
    s = RunDir(out).summary()
    assert s["finished"] and s["timesteps"] == 5000 and s["trials"] > 40
    cfg = RunDir(out).config()
    assert cfg.motor_controller.noise == "cosine" and cfg.motor_controller.reservoir_size == 150
    assert np.isfinite(s["competence"]).all()
