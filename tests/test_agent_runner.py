"""The runner with the non-paper agents (mjgoals.run.agent_job), with babbling."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from mjgoals.benchmark.targets_v2 import load_targets_v2
from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run import agent_job
from mjgoals.run.agent_job import evaluation_timesteps, load_agent_checkpoint
from mjgoals.run.rundir import BENCHMARK_COLUMNS, RunDir, checkpoint_info, run_status
from mjgoals.run.runner import repair, run


def _cfg(*sets, steps=20_000):
    return load_config(
        sets=["body.mode=kinematic", "agent.name=babbling", f"run.timesteps={steps}", *sets]
    )


def _rows(path):
    lines = (path / "benchmark.csv").read_text().splitlines()
    assert tuple(lines[0].split(",")) == BENCHMARK_COLUMNS
    return [[float(x) for x in line.split(",")] for line in lines[1:]]


def _agent_arrays(path):
    st, _ = load_agent_checkpoint(path)
    return st.agent.state_dict(), st


def _same_learning(a, b):
    for name in ("benchmark.csv", "coverage.npz"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    sa, sta = _agent_arrays(a)
    sb, stb = _agent_arrays(b)
    assert sa.keys() == sb.keys()
    for k in sa:
        same = np.array_equal(sa[k], sb[k]) if isinstance(sa[k], np.ndarray) else sa[k] == sb[k]
        assert same, k
    assert np.array_equal(sta.body.posture, stb.body.posture)
    ja, jb = RunDir(a).summary(), RunDir(b).summary()
    for k in ("agent", "timesteps", "benchmark_success", "coverage", "finished"):
        assert ja[k] == jb[k], k


def test_evaluation_timesteps():
    # the default, log: 1-2-5 per decade from 1,000, then the end
    assert evaluation_timesteps(_cfg(steps=1_000_000)) == [
        *(m * 10**d for d in (3, 4, 5) for m in (1, 2, 5)),
        1_000_000,
    ]
    assert evaluation_timesteps(_cfg(steps=30_000)) == [1000, 2000, 5000, 10_000, 20_000, 30_000]
    assert evaluation_timesteps(_cfg("benchmark.evaluations=0", steps=2000)) == [1000, 2000]
    assert evaluation_timesteps(_cfg(steps=800)) == [800]
    lin = "benchmark.schedule=linear"
    assert evaluation_timesteps(_cfg(lin, steps=1000)) == list(range(100, 1001, 100))
    assert evaluation_timesteps(_cfg(lin, "benchmark.evaluations=3", steps=1000)) == [
        333,
        666,
        1000,
    ]
    assert evaluation_timesteps(_cfg(lin, "benchmark.evaluations=0", steps=1000)) == [1000]
    assert evaluation_timesteps(_cfg(lin, "benchmark.evaluations=10", steps=4)) == [1, 2, 3, 4]


def test_babbling_run_writes_every_contract_file(tmp_path):
    out = tmp_path / "r"
    s = run(_cfg("run.seed=4", steps=100_000), out, progress=False, command=["x"])
    names = {p.name for p in out.iterdir()}
    assert {
        "mjgoals.json",
        "config.toml",
        "meta.json",
        "checkpoint.json",
        "benchmark.csv",
        "coverage.npz",
        "summary.json",
    } <= names
    assert any(n.startswith("checkpoint-") and n.endswith(".npz") for n in names)
    assert json.loads((out / "mjgoals.json").read_text())["kind"] == "run"
    rd = RunDir(out)
    assert rd.config() == _cfg("run.seed=4", steps=100_000)
    meta = rd.meta()
    assert meta["agent"] == "babbling" and meta["seed"] == 4 and meta["mode"] == "kinematic"
    assert meta["command"] == ["x"] and "mujoco" in meta["versions"] and meta["format_version"]
    rows = _rows(out)
    assert [r[0] for r in rows] == [1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000]
    n_targets = len(load_targets_v2("dev"))  # the default benchmark: v2, development set
    assert all(r[3] == n_targets and 0 <= r[1] <= 1 and r[2] >= r[1] for r in rows)
    with np.load(out / "coverage.npz", allow_pickle=False) as z:
        counts = z["counts"]
    assert counts.shape == (2, 30) and counts.dtype == np.int64 and counts.sum() > 0
    assert s == rd.summary()
    assert s["agent"] == "babbling" and s["finished"] and s["timesteps"] == 100_000
    assert s["benchmark_success"] == rows[-1][1]
    assert s["coverage"] == {
        "left": int((counts[0] > 0).sum()),
        "right": int((counts[1] > 0).sum()),
    }
    assert s["wall_seconds"] > 0 and s["timesteps_per_second"] > 0
    assert run_status(out) == "finished"


def test_babbling_learns_something_measurable(tmp_path):
    run(_cfg("benchmark.schedule=linear", steps=1000), tmp_path / "r", progress=False)
    rows = _rows(tmp_path / "r")
    assert rows[0][0] == 100 and rows[-1][0] == 1000
    assert rows[-1][1] > rows[0][1]


def test_evaluation_does_not_perturb_learning(tmp_path):
    run(_cfg(), tmp_path / "a", progress=False)  # log: 1k, 2k, 5k, 10k, 20k
    once = ["benchmark.schedule=linear", "benchmark.evaluations=0"]  # only at the end
    run(_cfg(*once), tmp_path / "b", progress=False)
    assert len(_rows(tmp_path / "a")) == 5 and len(_rows(tmp_path / "b")) == 1
    assert _rows(tmp_path / "a")[-1] == _rows(tmp_path / "b")[-1]
    assert (tmp_path / "a/coverage.npz").read_bytes() == (tmp_path / "b/coverage.npz").read_bytes()
    sa, _ = _agent_arrays(tmp_path / "a")
    sb, _ = _agent_arrays(tmp_path / "b")
    assert all(
        np.array_equal(sa[k], sb[k]) if isinstance(sa[k], np.ndarray) else sa[k] == sb[k]
        for k in sa
    )


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_resume_after_sigterm_equals_uninterrupted(tmp_path, mode):
    steps = 50_000 if mode == "kinematic" else 30_000
    sets = [f"body.mode={mode}", "run.seed=2", "benchmark.evaluations=4"]
    run(_cfg(*sets, steps=steps), tmp_path / "whole", progress=False)
    cfg = _cfg(*sets, "run.checkpoint_seconds=0", steps=steps)
    out = tmp_path / "cut"

    def killer():  # SIGTERM once a checkpoint after timestep 0 exists
        while (checkpoint_info(out) or {}).get("timestep", 0) == 0:
            time.sleep(0.005)
        os.kill(os.getpid(), signal.SIGTERM)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    with pytest.raises(KeyboardInterrupt) as exc:
        run(cfg, out, progress=False)
    th.join()
    s = RunDir(out).summary()
    assert not s["finished"] and 0 < s["timesteps"] < steps
    assert exc.value.checkpoint_timestep == s["timesteps"]
    assert run_status(out) == "interrupted"
    final = run(None, out, resume=True, progress=False)
    assert final["finished"] and final["timesteps"] == steps
    assert RunDir(out).meta()["resumed"][0]["at_timestep"] == s["timesteps"]
    _same_learning(tmp_path / "whole", out)


def test_resume_from_the_start_equals_uninterrupted(tmp_path):
    # a run stopped right after its checkpoint at timestep 0 (a signal before the first step)
    run(_cfg("run.seed=1"), tmp_path / "whole", progress=False)
    out = tmp_path / "cut"
    original = agent_job.save_agent_checkpoint

    def save_then_signal(*a, **k):
        original(*a, **k)
        if checkpoint_info(out)["timestep"] == 0:
            os.kill(os.getpid(), signal.SIGTERM)

    agent_job.save_agent_checkpoint = save_then_signal
    try:
        with pytest.raises(KeyboardInterrupt) as exc:
            run(_cfg("run.seed=1"), out, progress=False)
    finally:
        agent_job.save_agent_checkpoint = original
    assert exc.value.checkpoint_timestep == 0
    run(None, out, resume=True, progress=False)
    _same_learning(tmp_path / "whole", out)


def test_repair_regenerates_derived_files_byte_identically(tmp_path):
    out = tmp_path / "r"
    run(_cfg(steps=5000), out, progress=False)
    originals = {n: (out / n).read_bytes() for n in ("benchmark.csv", "coverage.npz")}
    summary = (out / "summary.json").read_bytes()
    (out / "benchmark.csv").unlink()
    assert run_status(out) == "damaged"
    s = run(None, out, resume=True, progress=False)
    assert s["repaired"] == ["benchmark.csv"]
    assert (out / "benchmark.csv").read_bytes() == originals["benchmark.csv"]
    (out / "coverage.npz").write_bytes(b"garbage")
    assert repair(out) == ["coverage.npz"]
    for n, data in originals.items():
        assert (out / n).read_bytes() == data
    assert (out / "summary.json").read_bytes() == summary
    assert repair(out) == []
    with pytest.raises(UserError, match="already finished"):
        run(None, out, resume=True, progress=False)


def test_new_run_refuses_a_used_directory_and_force_replaces_a_run(tmp_path):
    out = tmp_path / "r"
    run(_cfg(steps=500), out, progress=False)
    with pytest.raises(UserError, match="finished run"):
        run(_cfg(steps=500), out, progress=False)
    run(_cfg(steps=700), out, force=True, progress=False)
    assert RunDir(out).summary()["timesteps"] == 700
    foreign = tmp_path / "f"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(UserError, match="refuses"):
        run(_cfg(steps=500), foreign, force=True, progress=False)
    assert (foreign / "notes.txt").read_text() == "mine"


def test_corrupt_checkpoint_is_one_line(tmp_path):
    out = tmp_path / "r"
    run(_cfg("run.checkpoint_seconds=inf", steps=2000), out, progress=False)
    info = json.loads((out / "checkpoint.json").read_text())
    info["finished"] = False
    info["agent_scalars"]["timestep"] = ["int", "12"]
    (out / "checkpoint.json").write_text(json.dumps(info))
    with pytest.raises(UserError, match="corrupt.*timestep") as exc:
        run(None, out, resume=True, progress=False)
    assert "\n" not in str(exc.value)


def test_a_checkpoint_with_non_finite_benchmark_rows_is_one_line(tmp_path):
    # a checkpoint whose checksum was recomputed over a NaN row: refused, never resumed into
    # a benchmark.csv holding NaN
    import hashlib
    import io

    out = tmp_path / "r"
    run(_cfg("run.checkpoint_seconds=inf", steps=2000), out, progress=False)
    load_agent_checkpoint(out)  # inf, written as null in checkpoint.json, reads back
    info = json.loads((out / "checkpoint.json").read_text())
    npz = out / info["arrays"]
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["benchmark/rows"] = arrays["benchmark/rows"].copy()
    arrays["benchmark/rows"][-1, 1] = np.nan
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    npz.write_bytes(buf.getvalue())
    text = (out / "checkpoint.json").read_text()
    sha = hashlib.sha256(buf.getvalue()).hexdigest()
    (out / "checkpoint.json").write_text(text.replace(info["arrays_sha256"], sha))
    with pytest.raises(UserError, match="non-finite benchmark rows") as exc:
        load_agent_checkpoint(out)
    assert "\n" not in str(exc.value)


def test_run_refuses_paper_only_options(tmp_path):
    with pytest.raises(UserError, match="run.trials"):
        run(load_config(sets=["agent.name=babbling", "run.trials=5"]), tmp_path / "a")
    with pytest.raises(UserError, match="run.random"):
        run(load_config(sets=["agent.name=babbling", "run.random=true"]), tmp_path / "b")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


class _Lazy:
    """An agent that steps the body one time too few."""

    name = "babbling"

    def __init__(self, spec):
        self.spec, self.timestep = spec, 0

    @classmethod
    def create(cls, cfg, spec, seed):
        return cls(spec)

    def learn(self, body, timesteps):
        for _ in range(max(0, timesteps - 1)):
            body.step(self.spec.rest)
        self.timestep += timesteps

    def recall(self, target, *, max_steps):
        return self.spec.rest[None, :]

    def state_dict(self):
        return {"timestep": self.timestep}

    def load_state_dict(self, state):
        self.timestep = state["timestep"]


def test_the_runner_checks_the_timesteps_an_agent_learnt(tmp_path, monkeypatch):
    monkeypatch.setattr(agent_job, "agent_class", lambda name: _Lazy)
    with pytest.raises(RuntimeError, match="asked for 1000 timesteps"):
        run(_cfg(steps=3000), tmp_path / "r", progress=False)  # the first point: 1,000


def test_cli_agent_option_and_one_line_errors(tmp_path, capsys):
    out = tmp_path / "r"
    args = ["run", "--agent", "babbling", "--mode", "kinematic", "--timesteps", "500"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    assert RunDir(out).config().agent.name == "babbling"
    assert "agent babbling, 500 timesteps" in capsys.readouterr().out

    def err(argv):
        assert main(argv) == 2
        e = capsys.readouterr().err
        assert e.count("\n") == 1, e
        return e

    e = err(["run", "--agent", "nope", "--out", str(tmp_path / "x")])
    assert "unknown agent 'nope'" in e and "babbling" in e and "intrinsic-goals" in e
    assert not (tmp_path / "x").exists()
    for command in ("figures", "video", "report", "evaluate"):
        assert "agent 'babbling'" in err([command, str(out)])
    assert "takes no config" in err(["run", "--resume", str(out), "--agent", "babbling"])
    assert main(["config", "--agent", "babbling"]) == 0
    assert 'name = "babbling"' in capsys.readouterr().out
