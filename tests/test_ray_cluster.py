"""Sweeps on a multi-node Ray cluster without shared storage (mjgoals.sweep.ray_sync).

The fast tests check the file shipping on its own: the writing order, what is read (regular
files only), the consistent snapshot of a run being written, the attempt tokens and the
package-version check of the driver-side actor (as a plain object, no Ray).

The slow test starts a real two-node cluster as separate ``ray start`` processes in a private
network namespace (loopback only): the head node, and a worker node in its own mount and PID
namespaces with a tmpfs over the whole test directory, so it sees neither the sweep directory
nor the head's files. It runs a small sweep with ``--backend ray --address``, kills the
worker node (SIGKILL to its PID namespace: every process of the node at once) while it runs
a run whose checkpoint has reached the driver, and checks that the sweep completes on the
head's CPU, that the lost run resumed from that checkpoint, and that every run directory is
the one the local backend writes. Needs root (namespaces, mount) and the ``ray`` CLI; skipped
with the reason otherwise.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run.rundir import CHECKPOINT, DERIVED, LOCK, SUMMARY, run_status
from mjgoals.run.runner import run
from mjgoals.run.session import package_versions
from mjgoals.sweep.execute import execute_run
from mjgoals.sweep.ray_sync import (
    CheckpointShipper,
    RunSync,
    consistent_snapshot,
    read_run_files,
    version_key,
    write_run_files,
)

REPO = Path(__file__).resolve().parents[1]
RUN_SETS = ["body.mode=kinematic", "run.checkpoint_seconds=0.5"]


# ----------------------------------------------------------------------------- fast tests
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ship") / "run"
    run(load_config(sets=[*RUN_SETS, "run.timesteps=2000"]), out, progress=False)
    return out


def test_ship_round_trip_is_a_finished_run(finished_run, tmp_path):
    files = read_run_files(finished_run, everything=True)
    assert LOCK not in files
    assert CHECKPOINT in files and SUMMARY in files
    arrays = [n for n in files if n.startswith("checkpoint-")]
    assert arrays == [json.loads(files[CHECKPOINT])["arrays"]]
    order = write_run_files(tmp_path / "copy", files, complete=True)
    # the runner's order: the arrays before checkpoint.json, the summary last
    assert order.index(arrays[0]) < order.index(CHECKPOINT) < order.index(SUMMARY)
    assert order[-1] == SUMMARY and order[0] == "mjgoals.json"
    assert run_status(tmp_path / "copy") == "finished"
    for name, data in files.items():
        assert (tmp_path / "copy" / name).read_bytes() == data


def test_read_skips_symlinks_fifos_and_stale_arrays(finished_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(finished_run, d)
    victim = tmp_path / "victim.txt"
    victim.write_text("secret")
    (d / "trials.csv").unlink()
    (d / "trials.csv").symlink_to(victim)
    os.mkfifo(d / "matches.npz.fifo")
    (d / "matches.npz").unlink()
    os.mkfifo(d / "matches.npz")  # a read would block for good
    (d / "checkpoint-999.npz").write_bytes(b"stale")
    files = read_run_files(d, everything=True)
    assert "trials.csv" not in files and "matches.npz" not in files
    assert "checkpoint-999.npz" not in files
    assert victim.read_text() == "secret"


def test_write_refuses_a_symlink_and_never_touches_its_target(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("secret")
    (d / "summary.json").symlink_to(victim)
    with pytest.raises(UserError, match="symbolic link"):  # docs/rundir.md, "What is ours"
        write_run_files(d, {"summary.json": b"{}\n"})
    assert victim.read_text() == "secret"
    assert (d / "summary.json").is_symlink()
    with pytest.raises(UserError, match="file name"):
        write_run_files(d, {"../escape": b"x"})
    with pytest.raises(UserError, match="file name"):
        write_run_files(d, {LOCK: b"x"})
    assert not (tmp_path / "escape").exists()


def test_complete_push_removes_only_format_names(finished_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(finished_run, d)
    (d / "random_touch.npz").write_bytes(b"old")  # a derived name the new set lacks
    (d / "notes.txt").write_text("mine")  # the user's: never deleted
    files = read_run_files(finished_run, everything=True)
    write_run_files(d, files, complete=True)
    assert not (d / "random_touch.npz").exists()
    assert (d / "notes.txt").read_text() == "mine"


def test_snapshot_refuses_a_checkpoint_being_written(finished_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(finished_run, d)
    snap = consistent_snapshot(d)
    assert snap is not None and SUMMARY in snap
    info = json.loads((d / CHECKPOINT).read_text())
    # a newer checkpoint.json whose derived files are not written yet
    newer = dict(info, timestep=info["timestep"] + 1)
    (d / CHECKPOINT).write_text(json.dumps(newer))
    assert consistent_snapshot(d) is None
    (d / CHECKPOINT).write_text(json.dumps(info))
    (d / info["arrays"]).write_bytes(b"torn")  # the arrays do not match the checksum
    assert consistent_snapshot(d) is None


def test_actor_tokens_locks_and_versions(finished_run, tmp_path):
    path = tmp_path / "runs" / "a"
    versions = package_versions()
    sync = RunSync([str(path)], version_key(versions))
    with pytest.raises(UserError, match="not a run directory of this sweep"):
        sync.begin(str(tmp_path / "other"), versions, "n1")
    other = dict(versions, numpy="0.0.1")
    with pytest.raises(UserError, match=r"numpy 0\.0\.1 \(driver "):
        sync.begin(str(path), other, "n1")
    first = sync.begin(str(path), versions, "n1")
    assert first["status"] == "absent" and first["files"] == {}
    second = sync.begin(str(path), versions, "n2")  # a retry after n1 was lost
    assert second["token"] > first["token"]
    files = read_run_files(finished_run, everything=True)
    assert not sync.push(str(path), first["token"], files)  # the lost attempt is refused
    assert not (path / SUMMARY).exists()
    # the lock is held for the run: another writer is refused in one line
    from mjgoals.run.lock import DirLock

    with pytest.raises(UserError, match="in use"):
        DirLock(path).acquire()
    assert sync.push(str(path), second["token"], files, complete=True)
    assert run_status(path) == "finished"
    DirLock(path).acquire().release()  # released with the complete push
    again = sync.begin(str(path), versions, "n3")
    assert again["files"] is None and again["summary"]["finished"] is True
    sync.close()


def test_actor_refuses_foreign_and_resumes_interrupted(finished_run, tmp_path):
    foreign = tmp_path / "runs" / "f"
    foreign.mkdir(parents=True)
    (foreign / "thesis.tex").write_text("x")
    part = tmp_path / "runs" / "p"
    shutil.copytree(finished_run, part)
    summary = json.loads((part / SUMMARY).read_text())
    (part / SUMMARY).write_text(json.dumps(dict(summary, finished=False)))
    info = json.loads((part / CHECKPOINT).read_text())
    (part / CHECKPOINT).write_text(json.dumps(dict(info, finished=False)))
    (part / "notes.txt").write_text("not shipped to the node")
    versions = package_versions()
    sync = RunSync([str(foreign), str(part)], version_key(versions))
    with pytest.raises(UserError, match="not an mjgoals run directory"):
        sync.begin(str(foreign), versions, "n1")
    got = sync.begin(str(part), versions, "n1")
    assert got["status"] == "interrupted"
    assert set(got["files"]) == {
        n for n in os.listdir(part) if n in {*DERIVED, CHECKPOINT, info["arrays"]}
    } | {"mjgoals.json", "config.toml", "meta.json"}
    sync.close()


def test_shipper_mirrors_only_consistent_checkpoints(tmp_path):
    """A real run checkpointing after every trial, its checkpoints shipped while it writes
    them: after every shipment the mirror is a resumable run directory whose derived files
    belong to its checkpoint, and the final shipment is the run directory itself."""
    local, mirror = tmp_path / "local", tmp_path / "mirror"
    shipped: list[int] = []

    def send(files: dict[str, bytes]) -> bool:
        write_run_files(mirror, files)
        info = json.loads((mirror / CHECKPOINT).read_text())
        blob = (mirror / info["arrays"]).read_bytes()
        assert hashlib.sha256(blob).hexdigest() == info["arrays_sha256"]
        summary = json.loads((mirror / SUMMARY).read_text())
        assert (summary["timesteps"], summary["finished"]) == (info["timestep"], info["finished"])
        assert run_status(mirror) in ("interrupted", "finished")
        assert sorted(p.name for p in mirror.glob("checkpoint-*.npz")) == [info["arrays"]]
        shipped.append(info["timestep"])
        return True

    cfg = load_config(
        sets=["body.mode=kinematic", "run.checkpoint_seconds=0", "run.timesteps=20000"]
    )
    shipper = CheckpointShipper(local, send, {}, poll_seconds=0.0005)  # racing the writer
    shipper.start()
    try:
        result = execute_run(cfg, str(local), None)
    finally:
        shipper.stopping.set()
        shipper.join()
    assert shipper.error is None, shipper.error  # (an error interrupts the run: check it first)
    assert result["status"] == "ok", result
    print(f"{len(shipped)} shipments")
    assert len(shipped) >= 3 and shipped == sorted(shipped), shipped
    write_run_files(mirror, read_run_files(local, everything=True), complete=True)
    assert _comparable(mirror) == _comparable(local)
    for name in os.listdir(local):
        if name != LOCK:
            assert (mirror / name).read_bytes() == (local / name).read_bytes(), name


# ----------------------------------------------------------------------------- the cluster
RAY_CLI = Path(sys.executable).with_name("ray")
PORT = 6379  # inside a private network namespace: no clash with anything on the machine
OBJECT_STORE = 100 * 1024 * 1024
CLUSTER_SETS = [*RUN_SETS, "run.timesteps=300000"]
SEEDS = 3
HEALTH = {  # the head notices a dead node within ~2 s (defaults: ~30 s)
    "RAY_health_check_period_ms": "500",
    "RAY_health_check_timeout_ms": "1000",
    "RAY_health_check_failure_threshold": "4",
    "RAY_health_check_initial_delay_ms": "1000",
}


def _why_no_cluster() -> str | None:
    try:
        import ray  # noqa: F401
    except ImportError:
        return "ray is not installed"
    if not RAY_CLI.is_file():
        return f"no ray CLI beside {sys.executable}"
    for tool in ("unshare", "nsenter", "mount", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} is not available"
    if os.geteuid() != 0:
        return "needs root (network, mount and PID namespaces, mount -t tmpfs)"
    probe = tempfile.mkdtemp(prefix="mjrc-probe-")
    try:
        cmd = ["unshare", "--net", "--mount", "--propagation", "private", "--pid", "--fork"]
        cmd += ["--mount-proc", "sh", "-c", f"mount -t tmpfs tmpfs {probe} && touch {probe}/x"]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
        if res.returncode != 0 or (Path(probe) / "x").exists():
            return f"namespaces or tmpfs mounts unavailable: {res.stderr.strip()[:200]}"
    finally:
        shutil.rmtree(probe, ignore_errors=True)
    return None


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


class Cluster:
    """A head and a worker node, each ``ray start --block`` in its own PID namespace, in one
    private network namespace (only ``lo``). ``kill_worker()`` kills the worker node's PID
    namespace; ``close()`` kills everything this started."""

    def __init__(self, base: Path, env: dict[str, str]) -> None:
        self.base, self.env = base, env
        self.procs: list[subprocess.Popen] = []
        self.logs = base / "logs"
        self.logs.mkdir()
        self.netns = self.spawn(
            ["unshare", "--net", "sh", "-c", "ip link set lo up && exec sleep 3600"], "netns"
        )
        deadline = time.monotonic() + 20
        while self._ns(self.netns.pid) == self._ns(os.getpid()) or not self._lo_up():
            assert time.monotonic() < deadline, "the network namespace did not come up"
            time.sleep(0.05)

    @staticmethod
    def _ns(pid: int) -> str:
        return os.readlink(f"/proc/{pid}/ns/net")

    def _lo_up(self) -> bool:
        res = subprocess.run(
            self.enter(["ip", "-o", "link", "show", "lo"]), capture_output=True, text=True
        )
        return "UP" in res.stdout

    def enter(self, cmd: list[str]) -> list[str]:
        return ["nsenter", f"--net=/proc/{self.netns.pid}/ns/net", *cmd]

    def spawn(self, cmd: list[str], name: str) -> subprocess.Popen:
        log = open(self.logs / f"{name}.log", "wb")  # noqa: SIM115 - closed with the process
        proc = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=self.env, start_new_session=True
        )
        log.close()
        self.procs.append(proc)
        return proc

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def _node(self, name: str, script: str) -> subprocess.Popen:
        ns = ["unshare", "--mount", "--propagation", "private", "--pid", "--fork", "--mount-proc"]
        return self.spawn(self.enter([*ns, "sh", "-c", script]), name)

    def _wait_started(self, name: str, proc: subprocess.Popen, timeout: float = 90) -> None:
        deadline = time.monotonic() + timeout
        while "Ray runtime started" not in self.log(name):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"ray {name} did not start:\n{self.log(name)[-3000:]}")
            time.sleep(0.2)

    def start(self) -> None:
        common = (
            f"--node-ip-address=127.0.0.1 --num-cpus=1 --object-store-memory={OBJECT_STORE} "
            "--disable-usage-stats --block"
        )
        head = f"--head --port={PORT} --include-dashboard=false --temp-dir={self.base}/head"
        self.head = self._node("head", f"exec {RAY_CLI} start {head} {common}")
        self._wait_started("head", self.head)
        # the worker node: a tmpfs over the whole test directory (sweep, head, logs: all gone)
        private = f"{self.base}/node"
        self.worker = self._node(
            "worker",
            f"mount -t tmpfs -o size=512m tmpfs {self.base} "
            f"&& mkdir -p {private}/ray {private}/tmp && TMPDIR={private}/tmp "
            f"exec {RAY_CLI} start --address=127.0.0.1:{PORT} --temp-dir={private}/ray {common}",
        )
        self._wait_started("worker", self.worker)

    def worker_root(self) -> Path:
        """The worker node's view of ``/`` (through its namespace's init process)."""
        return Path(f"/proc/{_children(self.worker.pid)[0]}/root")

    def kill_worker(self) -> None:
        for init in _children(self.worker.pid):  # the namespace's PID 1: the kernel kills all
            with contextlib.suppress(ProcessLookupError):
                os.kill(init, signal.SIGKILL)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.worker.pid, signal.SIGKILL)
        self.worker.wait(timeout=30)

    def close(self) -> None:
        for proc in reversed(self.procs):
            for init in _children(proc.pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(init, signal.SIGKILL)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        for proc in self.procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=30)


def _sweep_cmd(out: Path, *extra: str) -> list[str]:
    cmd = [sys.executable, "-m", "mjgoals", "sweep", "--out", str(out), "--seeds", str(SEEDS)]
    for item in CLUSTER_SETS:
        cmd += ["--set", item]
    return [*cmd, "--no-progress", *extra]


#: what differs between two runs of one config: wall times, meta.json's times, command and
#: resume record, and the checkpoint's generation (how many checkpoints the clock allowed)
VOLATILE = {
    "meta.json": ("created", "command", "resumed"),
    SUMMARY: ("wall_seconds", "timesteps_per_second", "benchmark_seconds"),
    CHECKPOINT: ("wall_seconds", "benchmark_seconds", "generation", "arrays"),
}


def _comparable(run_dir: Path) -> dict[str, object]:
    """Every file of a run directory but the lock, with what legitimately differs between two
    runs of the same config taken out: the wall times, meta.json's times, command and resume
    record, and the checkpoint's generation (how many checkpoints the wall clock allowed;
    its arrays file is compared by content under a fixed name)."""
    out: dict[str, object] = {}
    for p in sorted(run_dir.iterdir()):
        name = p.name
        if name == LOCK:
            continue
        data = p.read_bytes()
        if name.startswith("checkpoint-"):
            out["checkpoint-G.npz"] = hashlib.sha256(data).hexdigest()
            continue
        if name in VOLATILE:
            obj = json.loads(data)
            for key in VOLATILE[name]:
                obj.pop(key, None)
            out[name] = obj
            continue
        out[name] = hashlib.sha256(data).hexdigest()
    return out


@pytest.mark.slow
def test_cluster_without_shared_storage_survives_a_lost_node():
    why = _why_no_cluster()
    if why:
        pytest.skip(why)
    t0 = time.monotonic()
    base = Path(tempfile.mkdtemp(prefix="mjrc-", dir="/tmp"))  # short: Ray's socket paths
    env = dict(os.environ)
    for key in [k for k in env if k.startswith("RAY_")]:
        env.pop(key)
    env.update(HEALTH)
    env.update(
        {
            "RAY_AUTH_TOKEN": secrets.token_hex(32),  # a private token for this cluster
            "RAY_USAGE_STATS_ENABLED": "0",
            "PYTHONPATH": os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(
                os.pathsep
            ),
        }
    )
    cluster = Cluster(base, env)
    try:
        # the reference: the local backend, meanwhile the cluster starts
        ref = base / "driver" / "local"
        local = subprocess.Popen(
            _sweep_cmd(ref, "--workers", "2"),
            env=env,
            start_new_session=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        cluster.procs.append(local)
        cluster.start()
        print(f"cluster up at {time.monotonic() - t0:.1f} s")
        out = base / "driver" / "ray"
        driver = cluster.spawn(
            cluster.enter(_sweep_cmd(out, "--backend", "ray", "--address", f"127.0.0.1:{PORT}")),
            "driver",
        )
        root = cluster.worker_root()
        assert not (root / str(out).lstrip("/")).exists()  # the worker node cannot see the sweep
        scratch = root / str(base / "node" / "tmp").lstrip("/")
        victim, shipped = None, None
        deadline = time.monotonic() + 150
        while victim is None:
            assert driver.poll() is None, (
                f"the sweep ended before the kill:\n{cluster.log('driver')}"
            )
            assert time.monotonic() < deadline, (
                f"no run reached a checkpoint on the worker:\n{cluster.log('driver')}"
            )
            for task_dir in scratch.glob("mjgoals-ray-*/*"):  # a run the worker node executes
                info = out / "runs" / task_dir.name / CHECKPOINT
                with contextlib.suppress(OSError, ValueError):
                    ckpt = json.loads(info.read_text())
                    if ckpt["timestep"] > 0 and not ckpt["finished"]:
                        victim, shipped = task_dir.name, ckpt["timestep"]
                        break
            time.sleep(0.1)
        cluster.kill_worker()
        print(
            f"killed the worker node at {time.monotonic() - t0:.1f} s, running {victim} "
            f"(checkpoint at timestep {shipped} on the driver)"
        )
        local_text, _ = local.communicate(timeout=300)
        assert local.returncode == 0, local_text
        rc = driver.wait(timeout=240)
        print(f"sweep done at {time.monotonic() - t0:.1f} s")
        assert rc == 0, cluster.log("driver")
        agg = json.loads((out / "sweep.json").read_text())
        assert agg["complete"] and agg["invocation"]["backend"] == "ray"
        # the lost run went on elsewhere from a checkpoint the driver had, not from scratch
        meta = json.loads((out / "runs" / victim / "meta.json").read_text())
        resumed = [r["at_timestep"] for r in meta.get("resumed", [])]
        assert resumed and resumed[0] >= shipped > 0, meta
        names = sorted(p.name for p in (ref / "runs").iterdir())
        assert names == sorted(p.name for p in (out / "runs").iterdir()) and len(names) == SEEDS
        for name in names:
            assert _comparable(out / "runs" / name) == _comparable(ref / "runs" / name), name
    finally:
        cluster.close()
        shutil.rmtree(base, ignore_errors=True)


@pytest.mark.slow
def test_sigterm_of_a_ray_sweep_checkpoints_and_resumes(tmp_path):
    """``ray.init`` replaces the sweep's SIGTERM handler with one that exits at once; the
    backend puts the sweep's back, so a SIGTERM cancels the runs, each ships a checkpoint,
    and the same command resumes to the local backend's run directories."""
    pytest.importorskip("ray")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    sets = [
        "--seeds",
        "1",
        "--set",
        "run.timesteps=150000",
        "--set",
        "run.stop_when_converged=false",
    ]
    out, ref = tmp_path / "ray", tmp_path / "local"

    def cmd(path: Path, *extra: str) -> list[str]:
        base = _sweep_cmd(path, *extra)
        i = base.index("--seeds")
        return [*base[:i], *sets, *base[i + 2 :]]

    sweep = subprocess.Popen(
        cmd(out, "--backend", "ray", "--workers", "1"),
        env=env,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        info = out / "runs" / "base__seed00" / CHECKPOINT
        deadline = time.monotonic() + 150
        seen = 0
        while seen <= 0:
            assert sweep.poll() is None, sweep.communicate()[0].decode()
            assert time.monotonic() < deadline, "no checkpoint reached the sweep directory"
            with contextlib.suppress(OSError, ValueError, KeyError):
                seen = json.loads(info.read_text())["timestep"]
            time.sleep(0.1)
        sweep.send_signal(signal.SIGTERM)
        text = sweep.communicate(timeout=120)[0].decode()
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(sweep.pid, signal.SIGKILL)
    assert sweep.returncode == 130, text
    agg = json.loads((out / "sweep.json").read_text())
    assert agg["invocation"]["interrupted"] is True
    assert run_status(out / "runs" / "base__seed00") == "interrupted"
    stopped = json.loads(info.read_text())["timestep"]
    assert stopped >= seen
    for path, extra in ((out, ("--backend", "ray", "--workers", "1")), (ref, ())):
        res = subprocess.run(
            cmd(path, *extra), env=env, capture_output=True, text=True, timeout=300
        )
        assert res.returncode == 0, res.stdout + res.stderr
    meta = json.loads((out / "runs" / "base__seed00" / "meta.json").read_text())
    assert [r["at_timestep"] for r in meta["resumed"]] == [stopped]
    assert _comparable(out / "runs" / "base__seed00") == _comparable(ref / "runs" / "base__seed00")
