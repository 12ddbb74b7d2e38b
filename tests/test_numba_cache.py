"""numba's cache of mjgoals' kernels is keyed on the package's sources (docs/compiled_cache.md).

The main test edits the predictor in a copy of the package and runs it again with a warm
cache: the run must change (numba alone keys ``kernel.trial_step`` and the fast loop on their
own files and would load the old equation). The others check where the cache goes, that
other libraries' kernels are left to numba, the digest, the pruning and the fallbacks.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
import types
from pathlib import Path

import pytest

from mjgoals import numba_cache

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mjgoals"
OLD = "psi[goal] += rate * err"
NEW = "psi[goal] += 0.5 * rate * err"


def copy_package(dest: Path) -> Path:
    shutil.copytree(PACKAGE, dest / "mjgoals", ignore=shutil.ignore_patterns("__pycache__"))
    return dest / "mjgoals"


def child_env(pythonpath: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "MJGOALS_"))}
    env.update(PYTHONPATH=str(pythonpath), **extra)
    return env


def run_copy(pkg_root: Path, out: Path, env: dict[str, str]) -> tuple[float, str, str]:
    """A short kinematic run of the copy (through kernel.trial_step and the fast loop):
    sum of the final competence psi, trials.csv, numba's cache log."""
    cmd = [sys.executable, "-m", "mjgoals", "run", "--mode", "kinematic", "--timesteps", "3000"]
    r = subprocess.run(
        [*cmd, "--out", str(out), "--no-progress"],
        cwd=pkg_root,
        env={**env, "NUMBA_DEBUG_CACHE": "1"},
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    return sum(summary["competence"]), (out / "trials.csv").read_text(), r.stdout


def cache_files(root: Path) -> dict[str, float]:
    return {
        str(p.relative_to(root)): p.stat().st_mtime_ns
        for p in root.rglob("*")
        if p.suffix in (".nbi", ".nbc")
    }


@pytest.mark.slow
def test_an_edit_in_another_module_changes_the_run_with_a_warm_cache(tmp_path):
    pkg_root = tmp_path / "copy"
    pkg = copy_package(pkg_root)
    cache = tmp_path / "numba-cache"
    env = child_env(pkg_root, NUMBA_CACHE_DIR=str(cache))
    probe = subprocess.run(
        [sys.executable, "-c", "import mjgoals; print(mjgoals.__file__)"],
        cwd=pkg_root,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(probe.stdout.strip()).parent == pkg

    psi_cold, trials_cold, _ = run_copy(pkg_root, tmp_path / "cold", env)
    files_cold = cache_files(cache)
    assert files_cold, "nothing was cached"

    # unchanged sources: everything loads from the cache, nothing is compiled or saved again
    t0 = time.perf_counter()
    psi_warm, trials_warm, log_warm = run_copy(pkg_root, tmp_path / "warm", env)
    warm_s = time.perf_counter() - t0
    assert (psi_warm, trials_warm) == (psi_cold, trials_cold)
    assert "data loaded from" in log_warm and "data saved to" not in log_warm
    assert cache_files(cache) == files_cold
    print(f"warm run {warm_s:.1f} s wall (noisy)")

    # edit one equation of the predictor (paper eq. 19) in the copy: the warm cache must not
    # hide it (numba alone would load kernel.trial_step and the fast loop as they were)
    predictor = pkg / "agent" / "predictor.py"
    src = predictor.read_text()
    assert src.count(OLD) == 1
    predictor.write_text(src.replace(OLD, NEW))
    psi_edit, trials_edit, log_edit = run_copy(pkg_root, tmp_path / "edited", env)
    assert psi_edit != psi_cold and trials_edit != trials_cold
    assert "data saved to" in log_edit

    # the edit undone: the first directory again, loaded, not compiled
    predictor.write_text(src)
    psi_back, trials_back, log_back = run_copy(pkg_root, tmp_path / "back", env)
    assert (psi_back, trials_back) == (psi_cold, trials_cold)
    assert "data saved to" not in log_back

    # two digest directories, both ours; the package copy itself holds no cache file
    dirs = sorted(p for p in (cache / "mjgoals").iterdir() if p.is_dir())
    assert len(dirs) == 2 and all(numba_cache.is_own_directory(d) for d in dirs)
    assert not cache_files(pkg)


def test_import_mjgoals_stays_light_and_the_order_of_imports_does_not_matter(tmp_path):
    check = textwrap.dedent(
        """
        import sys
        FIRST
        heavy = [m for m in ("numba", "matplotlib", "scipy", "dm_control", "mujoco",
                             "torch", "ray") if m in sys.modules]
        from mjgoals.agent import predictor
        from mjgoals import numba_cache
        cfg = numba_cache.current_settings()
        print(heavy, cfg.directory, predictor.predictor_update._cache.cache_path)
        """
    )
    env = child_env(ROOT, MJGOALS_CACHE_DIR=str(tmp_path / "c"))
    for first, light in (("import mjgoals", True), ("import numba; import mjgoals", False)):
        r = subprocess.run(
            [sys.executable, "-c", check.replace("FIRST", first)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        heavy, directory, path = r.stdout.rsplit(maxsplit=2)
        assert heavy == "[]" or not light, (first, r.stdout)
        assert Path(directory).parent == tmp_path / "c"
        # the dispatcher's cache (numba's private attribute, read only here)
        assert Path(path) == Path(directory) / "agent"


def test_other_libraries_kernels_keep_numbas_own_cache(tmp_path):
    mod = tmp_path / "otherlib_kernel.py"
    mod.write_text("from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x + 1\n")
    sys.path.insert(0, str(tmp_path))
    try:
        import otherlib_kernel
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("otherlib_kernel", None)
    from mjgoals.agent import predictor

    own = numba_cache.current_settings()
    assert own is not None
    assert Path(predictor.predictor_update._cache.cache_path) == own.directory / "agent"
    other = Path(otherlib_kernel.f._cache.cache_path)
    assert not other.is_relative_to(own.root)
    user_dir = os.environ.get("NUMBA_CACHE_DIR")
    assert other.is_relative_to(user_dir) if user_dir else other == tmp_path / "__pycache__"


def test_the_digest_follows_every_source_and_data_file_and_the_toolchain(tmp_path):
    pkg = copy_package(tmp_path)
    base = numba_cache.package_digest(pkg)
    assert base == numba_cache.package_digest(pkg)
    assert numba_cache.package_digest(pkg, extra=["numba=0.0"]) != base
    (pkg / "agent" / "__pycache__").mkdir(exist_ok=True)
    (pkg / "agent" / "__pycache__" / "x.nbi").write_bytes(b"cache")
    (pkg / "agent" / ".predictor.py.swp").write_bytes(b"editor")
    assert numba_cache.package_digest(pkg) == base
    for path, change in (
        (pkg / "agent" / "predictor.py", lambda s: s.replace(OLD, NEW)),
        (pkg / "body" / "mjcf" / "body.xml", lambda s: s + "\n"),
        (pkg / "run" / "new_module.py", lambda s: "X = 1\n"),
    ):
        before = path.read_text() if path.exists() else ""
        path.write_text(change(before))
        assert numba_cache.package_digest(pkg) != base, path
        if before:
            path.write_text(before)
        else:
            path.unlink()
    assert numba_cache.package_digest(pkg) == base


def make_own(root: Path, name: str, *, age_s: float, now: float) -> Path:
    d = root / name
    (d / "agent").mkdir(parents=True)
    (d / "agent" / "kernel.trial_step-233.py311.nbi").write_bytes(b"i")
    (d / "agent" / "kernel.trial_step-233.py311.1.nbc").write_bytes(b"c")
    (d / numba_cache.MARKER).write_text(json.dumps({"written_by": numba_cache.__name__}))
    os.utime(d / numba_cache.MARKER, (now - age_s, now - age_s))
    return d


def test_prune_removes_only_old_directories_that_are_provably_ours(tmp_path):
    now = time.time()
    day = 86400.0
    old = make_own(tmp_path, "0" * 16, age_s=30 * day, now=now)
    keep = make_own(tmp_path, "1" * 16, age_s=40 * day, now=now)  # the one in use
    recent = [make_own(tmp_path, f"{i:x}" * 16, age_s=i * 2 * 3600, now=now) for i in (2, 3, 4)]
    just_used = make_own(tmp_path, "f" * 16, age_s=60, now=now)
    user_file = make_own(tmp_path, "a" * 16, age_s=30 * day, now=now)
    (user_file / "notes.txt").write_text("a user's file: this directory is not only ours")
    not_named = make_own(tmp_path, "results", age_s=30 * day, now=now)
    no_marker = make_own(tmp_path, "b" * 16, age_s=30 * day, now=now)
    (no_marker / numba_cache.MARKER).unlink()
    link = tmp_path / ("c" * 16)
    link.symlink_to(old)

    removed = numba_cache.prune(tmp_path, keep=keep, now=now, keep_recent=3)
    # kept: `keep` and the two most recently used besides it (one of them used a minute ago)
    assert set(removed) == {old, recent[1], recent[2]}
    assert keep.exists() and just_used.exists() and recent[0].exists()
    assert user_file.exists() and not_named.exists() and no_marker.exists()
    assert link.is_symlink()
    # beyond the most recent, but used in the last hour: kept (a run may be using it)
    assert numba_cache.prune(tmp_path, keep=keep, now=now, keep_recent=1) == [recent[0]]
    assert just_used.exists()


def test_a_new_digest_directory_is_marked_and_prunes_the_old_ones(tmp_path):
    now = time.time()
    stale = make_own(tmp_path, "0" * 16, age_s=30 * 86400, now=now)
    cfg = numba_cache.CacheSettings(
        root=tmp_path,
        digest="9" * 16,
        directory=tmp_path / ("9" * 16),
        package_dir=PACKAGE,
        versions={"numba": "x"},
    )
    numba_cache.prepare(cfg)
    assert numba_cache.is_own_directory(cfg.directory) and not stale.exists()
    marker = cfg.directory / numba_cache.MARKER
    os.utime(marker, (now - 100, now - 100))
    numba_cache.prepare(cfg)  # used again: only the marker's time changes
    assert marker.stat().st_mtime > now - 10


def test_the_cache_root_in_order_and_a_read_only_home_falls_back_to_temp(tmp_path):
    ok = numba_cache.cache_root
    env = {"HOME": str(tmp_path / "home")}
    assert ok(environ=env) == tmp_path / "home" / ".cache" / "mjgoals" / "numba"
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    assert ok(environ=env) == tmp_path / "xdg" / "mjgoals" / "numba"
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "nb")
    assert ok(environ=env) == tmp_path / "nb" / "mjgoals"
    env["MJGOALS_CACHE_DIR"] = str(tmp_path / "mine")
    assert ok(environ=env) == tmp_path / "mine"

    # a read-only home (and package): a private temp directory, with one warning
    private = tmp_path / "private"
    with pytest.warns(RuntimeWarning, match="not writable"):
        got = ok(
            environ={"HOME": str(tmp_path / "ro")},
            writable=lambda p: not p.is_relative_to(tmp_path / "ro"),
            temp_dir=lambda: private,
        )
    assert got == private
    with pytest.warns(RuntimeWarning, match="no writable directory"):
        assert ok(environ={}, writable=lambda p: False, temp_dir=lambda: None) is None


def test_the_private_temp_directory_is_never_another_users(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    shared = tmp_path / f"mjgoals-numba-{os.getuid()}"
    shared.mkdir(mode=0o777)
    shared.chmod(0o777)  # writable by anyone: a cache there could be someone else's code
    got = numba_cache.private_temp_dir()
    assert got is not None and got != shared and got.parent == tmp_path
    assert got.stat().st_mode & 0o077 == 0
    shared.rmdir()
    assert numba_cache.private_temp_dir() == shared


def test_unexpected_numba_internals_fall_back_to_numba_cache_dir(tmp_path):
    fake = types.ModuleType("numba.core.caching")  # a numba whose locator list moved
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "nb")}
    with pytest.warns(RuntimeWarning, match="NUMBA_CACHE_DIR"):
        assert numba_cache.install(fake, environ=env) == "NUMBA_CACHE_DIR"
    directory = Path(env["NUMBA_CACHE_DIR"])
    assert directory.parent == tmp_path / "nb" / "mjgoals"
    assert numba_cache.is_own_directory(directory)
    # a child process inheriting the environment uses the same directory, not one inside it
    child = dict(env)
    with pytest.warns(RuntimeWarning, match="NUMBA_CACHE_DIR"):
        numba_cache.install(fake, environ=child)
    assert child["NUMBA_CACHE_DIR"] == str(directory)


def test_installing_twice_keeps_one_locator():
    import numba.core.caching as caching

    before = list(caching.CacheImpl._locator_classes)
    try:
        assert numba_cache.install(caching) == "locator"
        assert numba_cache.install(caching) == "locator"
        own = [c for c in caching.CacheImpl._locator_classes if numba_cache.is_own_locator(c)]
        assert len(own) == 1 and caching.CacheImpl._locator_classes[0] is own[0]
        assert len(caching.CacheImpl._locator_classes) == len(before)
    finally:
        caching.CacheImpl._locator_classes[:] = before


def test_compile_timer_counts_compiling_and_not_running():
    from numba import njit

    @njit(cache=False)
    def add_one(x):
        return x + 1.0

    with numba_cache.compile_timer() as first:
        assert add_one(1.0) == 2.0
    with numba_cache.compile_timer() as again:
        for _ in range(1000):
            add_one(1.0)
    assert first.seconds > 0.0 and again.seconds == 0.0


def test_a_read_only_install_caches_outside_the_package(tmp_path):
    """As a wheel in a read-only site-packages: the package directory is never written."""
    site = tmp_path / "site"
    pkg = copy_package(site)
    modes = {}
    for p in [pkg, *pkg.rglob("*")]:
        modes[p] = p.stat().st_mode
        p.chmod(modes[p] & ~0o222)
    before = sorted(str(p) for p in pkg.rglob("*"))
    call = (
        "import numpy as np; from mjgoals.agent.predictor import predictor_update as f; "
        "psi = np.zeros(3); f(psi, np.zeros(3), 1, 1.0, 0.0, 0.5, 1.0); print(psi[1])"
    )
    env = child_env(site, MJGOALS_CACHE_DIR=str(tmp_path / "c"))
    try:
        for _ in range(2):  # compiled and saved, then loaded
            r = subprocess.run(
                [sys.executable, "-c", call], env=env, capture_output=True, text=True, check=True
            )
            assert r.stdout.strip() == "0.5"
        assert sorted(str(p) for p in pkg.rglob("*")) == before
    finally:
        for p, mode in modes.items():
            p.chmod(mode)
    (directory,) = (tmp_path / "c").iterdir()
    assert any(p.suffix == ".nbc" for p in (directory / "agent").iterdir())
