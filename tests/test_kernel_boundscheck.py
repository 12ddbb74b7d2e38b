"""The kernel tests once more with numba's bounds checking on (an index error then raises)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_kernel_tests_pass_with_numba_boundscheck(tmp_path):
    env = dict(os.environ)
    env.update(
        NUMBA_BOUNDSCHECK="1",
        NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"),  # never mix with the unchecked cache
        PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
    )
    tests = [
        "tests/test_agent.py",
        "tests/test_reference.py::test_kernel_equals_reference[default]",
        "tests/test_reference.py::test_kernel_equals_reference[goal_generator.learning_rule=paper]",
        "tests/test_goal_generator.py",
        "tests/test_motor_controller.py",
        "tests/test_goal_selector.py",
        "tests/test_predictor.py",
    ]
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert " passed" in r.stdout
