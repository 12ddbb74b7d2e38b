"""What mjgoals computes uses one BLAS thread, so a direct run, a sweep worker's, a resumed one
and an agent learning outside the runner give the same bytes whatever the process's BLAS
threads (mjgoals/blas.py)."""

import os
import subprocess
import sys

from threadpoolctl import threadpool_info, threadpool_limits

from mjgoals.blas import one_blas_thread
from mjgoals.config import load_config
from mjgoals.run.runner import run

SETS = ["body.mode=kinematic", "run.timesteps=20000", "run.trials=0", "run.seed=819382448"]


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_one_blas_thread_limits_and_restores():
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        with one_blas_thread():
            assert _blas_threads() and set(_blas_threads()) == {1}
        assert _blas_threads() == before


def test_the_kernels_blas_is_one_thread_once_the_motor_controller_is_imported():
    import mjgoals.agent.motor_controller  # noqa: F401

    libs = [i for i in threadpool_info() if i["user_api"] == "blas"]
    scipys = [i for i in libs if "scipy.libs" in i["filepath"] or "/scipy/" in i["filepath"]]
    assert scipys, libs
    assert all(i["num_threads"] == 1 for i in scipys)


def test_a_run_is_the_same_bytes_with_two_blas_threads_as_with_one(tmp_path):
    # in this process, BLAS may use two threads; the subprocess is a sweep worker's setting
    with threadpool_limits(limits=2, user_api="blas"):
        run(load_config(sets=SETS), tmp_path / "two", progress=False)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    code = (
        "import sys; from mjgoals.config import load_config; from mjgoals.run.runner import run;"
        f"run(load_config(sets={SETS!r}), sys.argv[1], progress=False)"
    )
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "one")], check=True, env=env)
    for name in ("trials.csv", "matches.npz", "snapshots.npz", "benchmark.csv"):
        two, one = (tmp_path / d / name for d in ("two", "one"))
        assert two.read_bytes() == one.read_bytes(), name
