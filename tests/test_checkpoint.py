"""Checkpoints as data: JSON + npz, no pickle; wrong content is a one-line error; repair."""

from __future__ import annotations

import json
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run import rundir
from mjgoals.run.checkpoint import load_checkpoint, save_checkpoint
from mjgoals.run.rundir import (
    CHECKPOINT,
    FORMAT_VERSION,
    MATCHES,
    RunDir,
    checkpoint_info,
    run_status,
)
from mjgoals.run.runner import run

ROOT = Path(__file__).resolve().parents[1]


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", "run.timesteps=1500", *sets])


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ck") / "run"
    run(_cfg("run.seed=2", "run.snapshot_every=5"), out, progress=False)
    return out


class _Payload:
    """Unpickling this creates the file ``target``: proof that code ran."""

    def __init__(self, target: Path):
        self.target = str(target)

    def __reduce__(self):
        return (Path.touch, (Path(self.target),))


def test_no_module_of_the_package_uses_pickle():
    for p in (ROOT / "mjgoals").rglob("*.py"):
        text = p.read_text()
        assert not re.search(
            r"^\s*(import pickle|from pickle|import dill|import cloudpickle)", text, re.M
        ), p


def test_a_pickle_in_a_run_directory_runs_no_code(finished, tmp_path, capsys):
    """A crafted checkpoint.pkl (the old format) in a run and a sweep directory: every
    command ignores it."""
    pwned = tmp_path / "PWNED"
    d = tmp_path / "shared"
    shutil.copytree(finished, d)
    blob = pickle.dumps({"format": 2, "state": _Payload(pwned)})
    (d / "checkpoint.pkl").write_bytes(blob)
    rnd = tmp_path / "rnd"
    run(_cfg("run.random=true", "run.timesteps=300"), rnd, progress=False)
    (rnd / "checkpoint.pkl").write_bytes(blob)
    main(["run", "--resume", str(d)])
    main(["evaluate", str(d), "--repeats", "1", "--max-steps", "5"])
    main(["figures", str(d), "--random-run", str(rnd)])
    (d / "figures" / "random_run").mkdir(exist_ok=True)
    (d / "figures" / "random_run" / "checkpoint.pkl").write_bytes(blob)
    main(["figures", str(d)])
    from mjgoals.body.rendering import gl_available

    if gl_available()[0]:
        main(["video", str(d), "--goal", "0", "--no-mosaic", "--size", "64x48"])
    # a sweep whose run holds a pickle instead of a checkpoint
    from mjgoals.sweep import plan_sweep, run_sweep

    sweep = plan_sweep(tmp_path / "sw", _cfg("run.timesteps=200"), seeds=1)
    run_sweep(sweep, workers=1, progress=False, echo=False)
    rd = sweep.run_dir(sweep.runs[0])
    (rd / "checkpoint.pkl").write_bytes(blob)
    (rd / "summary.json").unlink()
    run_sweep(sweep, workers=1, progress=False, echo=False)
    capsys.readouterr()
    assert not pwned.exists()


def test_checkpoint_holds_the_agent_state_and_body(tmp_path):
    """save_checkpoint -> load_checkpoint gives back the agent's exact state_dict and body
    spec, and the loaded agent steps on identically (no environment needed to load)."""
    from mjgoals.agent.agent import Agent
    from mjgoals.config import to_toml
    from mjgoals.run.rundir import CONFIG
    from mjgoals.run.state import Logs, RunState
    from mjgoals.task import make_env

    cfg = _cfg("run.seed=5")
    env = make_env(cfg)
    a = Agent.for_env(cfg, 5, env)
    rng = np.random.default_rng(0)
    posture = a.body.rest.copy()
    for _ in range(300):
        a.step(rng.uniform(0, 0.3, a.body.n_sensors) * (rng.random() < 0.2), posture)
    out = tmp_path / "ck"
    out.mkdir()
    (out / CONFIG).write_text(to_toml(cfg))
    save_checkpoint(out, cfg, RunState(agent=a, logs=Logs(n_sensors=a.body.n_sensors)))
    st, _ = load_checkpoint(out)
    b = st.agent
    d = a.state_dict()
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in d.values())
    for k, v in b.state_dict().items():
        assert np.array_equal(v, d[k], equal_nan=True), k
    assert np.array_equal(b.body.lower, a.body.lower) and b.body.n_sensors == a.body.n_sensors
    for _ in range(500):
        touch = rng.uniform(0, 0.3, a.body.n_sensors) * (rng.random() < 0.2)
        assert a.step(touch, posture) == b.step(touch, posture)
        assert np.array_equal(a.action, b.action)


def _corrupt(finished: Path, tmp_path: Path, name: str) -> Path:
    d = tmp_path / name
    shutil.copytree(finished, d)
    return d


def test_a_checkpoint_holding_the_wrong_thing_is_one_line(finished, tmp_path, capsys):
    info = checkpoint_info(finished)
    arrays = finished / info["arrays"]
    cases = {
        "list": lambda d: (d / CHECKPOINT).write_text("[1, 2, 3]"),
        "utf8": lambda d: (d / CHECKPOINT).write_bytes(b"\xff\xfe{"),
        "types": lambda d: (d / CHECKPOINT).write_text(
            json.dumps({**info, "trial": "many", "finished": False})
        ),
        "escape": lambda d: (d / CHECKPOINT).write_text(
            json.dumps({**info, "arrays": "../../etc/passwd", "finished": False})
        ),
        "checksum": lambda d: (d / info["arrays"]).write_bytes(arrays.read_bytes()[:-10]),
        "shapes": lambda d: _rewrite_arrays(d, info, {"agent/predictor.psi": np.zeros(7)}),
        "object": lambda d: _rewrite_arrays(d, info, {"logs/trials": "x"}),
    }
    for name, damage in cases.items():
        d = _corrupt(finished, tmp_path, name)
        damage(d)
        with pytest.raises(UserError) as exc:
            load_checkpoint(d)
        assert "\n" not in str(exc.value) and "corrupt" in str(exc.value), name
        assert main(["run", "--resume", str(d)]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "Traceback" not in err, (name, err)


def _rewrite_arrays(d: Path, info: dict, changes: dict) -> None:
    """Write a self-consistent checkpoint (good checksum) with some arrays replaced."""
    import hashlib

    with np.load(d / info["arrays"]) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        arrays[k] = np.asarray(v)
    blob = rundir.npz_bytes(arrays)
    (d / info["arrays"]).write_bytes(blob)
    new = {**info, "arrays_sha256": hashlib.sha256(blob).hexdigest(), "finished": False}
    (d / CHECKPOINT).write_text(json.dumps(new))


@pytest.mark.parametrize(
    "damage",
    ["summary_missing", "trials_truncated", "matches_corrupt", "snapshots_missing", "all"],
)
def test_repair_regenerates_derived_files_byte_identical(finished, tmp_path, capsys, damage):
    d = _corrupt(finished, tmp_path, damage)
    names = ["summary.json", "trials.csv", "matches.npz", "snapshots.npz"]
    original = {n: (finished / n).read_bytes() for n in names}
    if damage in ("summary_missing", "all"):
        (d / "summary.json").unlink()
    if damage in ("trials_truncated", "all"):
        text = (d / "trials.csv").read_text().splitlines(keepends=True)
        (d / "trials.csv").write_text("".join(text[: len(text) // 2]))
    if damage in ("matches_corrupt", "all"):
        (d / "matches.npz").write_bytes(original["matches.npz"][:100])
    if damage in ("snapshots_missing", "all"):
        (d / "snapshots.npz").unlink()
    if damage != "trials_truncated":
        assert run_status(d) == "damaged"
    assert main(["run", "--resume", str(d), "--no-progress"]) == 0
    assert "repaired" in capsys.readouterr().out
    for n in names:
        assert (d / n).read_bytes() == original[n], n
    assert run_status(d) == "finished"
    assert main(["run", "--resume", str(d)]) == 2  # nothing left to repair
    assert "intact" in capsys.readouterr().err


def test_figures_name_an_inconsistent_derived_file(finished, tmp_path, capsys):
    d = _corrupt(finished, tmp_path, "short")
    lines = (d / "trials.csv").read_text().splitlines(keepends=True)
    (d / "trials.csv").write_text("".join(lines[:-3]))  # whole rows lost: still parses
    rnd = tmp_path / "rnd"
    run(_cfg("run.random=true", "run.timesteps=300"), rnd, progress=False)
    assert main(["figures", str(d), "--random-run", str(rnd)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "trials.csv" in err and "summary.json" in err
    shutil.copy(finished / "trials.csv", d / "trials.csv")
    with np.load(finished / MATCHES) as z:
        m = {k: z[k][:-1] for k in z.files}
    rundir.write_npz(d / MATCHES, m)
    assert main(["figures", str(d), "--random-run", str(rnd)]) == 2
    assert "matches.npz" in capsys.readouterr().err


def test_format_version_everywhere_and_documented(finished):
    assert json.loads((finished / "mjgoals.json").read_text()) == {
        "kind": "run",
        "format_version": FORMAT_VERSION,
    }
    assert RunDir(finished).meta()["format_version"] == FORMAT_VERSION
    assert checkpoint_info(finished)["format_version"] == FORMAT_VERSION
    doc = (ROOT / "docs" / "rundir.md").read_text()
    assert f"format version {FORMAT_VERSION}" in doc.lower()
    names = [
        rundir.MARKER,
        rundir.LOCK,
        rundir.CONFIG,
        rundir.META,
        rundir.CHECKPOINT,
        rundir.TRIALS,
        rundir.MATCHES,
        rundir.SNAPSHOTS,
        rundir.RANDOM_TOUCH,
        rundir.SUMMARY,
    ]
    for n in [*names, *rundir.TRIAL_COLUMNS, *rundir.MATCH_ARRAYS, *rundir.SNAPSHOT_ARRAYS]:
        assert f"`{n}`" in doc, n
    for n in [*rundir.RANDOM_TOUCH_ARRAYS, *rundir.SUMMARY_KEYS]:
        assert f"`{n}`" in doc, n
    # what the doc says is what is on disk
    assert (finished / "trials.csv").read_text().splitlines()[0] == ",".join(rundir.TRIAL_COLUMNS)
    with np.load(finished / "snapshots.npz") as z:
        assert set(z.files) == set(rundir.SNAPSHOT_ARRAYS)


def test_old_pickle_run_directory_is_refused_in_one_line(tmp_path):
    d = tmp_path / "old"
    d.mkdir()
    (d / "config.toml").write_text("")
    (d / "checkpoint.pkl").write_bytes(b"\x80\x04N.")
    r = subprocess.run(
        [sys.executable, "-m", "mjgoals", "run", "--resume", str(d)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
