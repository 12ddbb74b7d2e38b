"""One BLAS thread while a run or an evaluation computes, so every path gives the same bytes.

The motor controller's reservoir and readout products are BLAS matrix-vector products
(``mjgoals/agent/motor_controller.py``: ``matvec_into``, the call that ``W @ a`` makes).
OpenBLAS splits a large enough product over its threads, and the split changes the order of
the sums: with OpenBLAS 0.3.31 (numpy 2.4) a direct ``mjgoals run`` on a 2-core machine (two
BLAS threads) and the same run in a sweep worker (one thread per core) differed in the last
bits from the tenth trial on. Every run, resume and evaluation therefore computes under one
BLAS thread (:func:`one_blas_thread`), whatever the process's own setting; the setting is put
back afterwards. A sweep's workers also start with one thread each
(``mjgoals.sweep.backend_local``: one run per core).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import threadpool_limits


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Every BLAS library loaded in the process limited to one thread for the block (or the
    decorated function), restored after (threadpoolctl)."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
