"""One BLAS thread for what mjgoals computes, so every path gives the same bytes.

The motor controller's reservoir and readout products are BLAS matrix-vector products
(``mjgoals/agent/motor_controller.py``: ``matvec_into``, numba's lowering of ``np.dot``, which
calls the BLAS of ``scipy.linalg.cython_blas``). OpenBLAS splits a large enough product over
its threads, and the split changes the order of the sums: with scipy 1.17's OpenBLAS 0.3.31 on
a 2-core machine, a run with two BLAS threads differed in the last bits, from the tenth trial
on, from the same run with one (a sweep worker's: one thread per core). Two guards:

- :func:`kernel_blas_one_thread`: every BLAS library loaded in the process (scipy's, which the
  compiled kernels call, and numpy's, which their plain-numpy form calls for the same bits)
  is set to one thread for the rest of the process, once, when the motor controller is
  imported. So an agent learning or recalling outside the runner (``agent.learn(body, n)``,
  the Gymnasium env, a notebook) computes what ``mjgoals run`` computes. Code of your own in
  that process that wants BLAS threads back can ask threadpoolctl for them, at the cost of
  these bytes while it holds them.
- :func:`one_blas_thread`: every BLAS library limited to one thread for a block and put back
  after; the runner and the evaluations run under it (numpy's BLAS in the memory agents
  included).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import ThreadpoolController, threadpool_limits


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Every BLAS library loaded in the process limited to one thread for the block (or the
    decorated function), restored after (threadpoolctl)."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def kernel_blas_one_thread() -> None:
    """Set every BLAS library loaded in the process to one thread, scipy's
    (``scipy.linalg.cython_blas``, which numba's compiled ``np.dot`` calls) and numpy's
    included. It stays so for the rest of the process."""
    import numpy  # noqa: F401  (loads numpy's BLAS)
    import scipy.linalg.cython_blas  # noqa: F401  (loads the BLAS numba binds)

    for c in ThreadpoolController().lib_controllers:
        if c.user_api == "blas":
            c.set_num_threads(1)
