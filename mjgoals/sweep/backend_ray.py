"""The Ray backend: each run as a Ray task (one CPU each), on a local Ray instance or on a
multi-node cluster without shared storage.

A task runs into a node-local temp directory and ships its checkpoints, as they are written,
and finally its whole run directory to a :class:`~mjgoals.sweep.ray_sync.RunSync` actor
pinned to the driver's node, which writes them into the sweep directory on the driver's disk
(:mod:`mjgoals.sweep.ray_sync`). A task whose node dies is retried elsewhere
(:data:`RETRIES` times) and resumes from the last checkpoint that reached the driver, with
the same result as an uninterrupted run. How to run on a cluster: ``docs/cluster.md``.
"""

from __future__ import annotations

import signal
import socket
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from mjgoals.errors import UserError
from mjgoals.sweep.execute import one_line

RAY_HINT = "pip install 'mjgoals[ray]'"
RETRIES = 3  # attempts after the first when a task's worker or node dies
STOP_SECONDS = 60.0  # after a Ctrl-C: time for cancelled runs to checkpoint and ship it
ACTOR_START_SECONDS = 120.0


def import_ray():
    """The ``ray`` module, or a one-line UserError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError(f"--backend ray needs Ray, which is not installed: {RAY_HINT}") from None
    return ray


def check_address(address: str | None) -> None:
    """Refuse a Ray Client address (``ray://``): its driver is not on a node of the cluster,
    so the sweep directory would be written on the head node's disk, not this machine's."""
    if address and address.strip().lower().startswith("ray://"):
        raise UserError(
            f"--address {address}: Ray Client addresses are not supported (the sweep would be "
            "written on the cluster's head node); run mjgoals on a node of the cluster, e.g. "
            "the head node, with --address HOST:PORT"
        )


def check_reachable(address: str, *, timeout: float = 10.0) -> None:
    """A one-line UserError if nothing listens at ``address`` (``HOST:PORT``): ``ray.init``
    itself retries an unreachable address for minutes. Other forms (``auto``) are left to
    Ray."""
    host, sep, port = address.strip().rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise UserError(f"--address {address}: no Ray cluster answers there ({why})") from None


def _lost(exc: BaseException) -> str:
    """One line for a task that did not return: its node or worker died on every attempt, or
    it raised before running (e.g. the run directory is in use)."""
    from ray.exceptions import RayTaskError

    from mjgoals.sweep.ray_sync import error_cause

    cause = error_cause(exc)
    if isinstance(cause, UserError):
        return str(cause)
    if isinstance(exc, RayTaskError):  # the task itself raised (not retried): say what
        return one_line(cause)
    return (
        f"lost after {RETRIES + 1} attempts ({one_line(cause)}); re-run the sweep to resume "
        "it from its last checkpoint"
    )


def run_ray(
    jobs: Iterable[tuple[Any, Any, list[str] | None]],
    workers: int,
    address: str | None,
    on_result: Callable[[Any, dict], None],
    progress: Any,
) -> None:
    """Execute ``jobs`` ((planned run, run directory, command) each) as Ray tasks;
    ``on_result(run, result)`` as each ends. Uses the Ray session already initialised in this
    process, else connects to ``address`` or starts a private local instance of ``workers``
    CPUs. On KeyboardInterrupt the running tasks are cancelled (each checkpoints and ships
    it) and waited for up to :data:`STOP_SECONDS`; then the interrupt is raised again."""
    ray = import_ray()
    check_address(address)
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    from mjgoals.run.session import package_versions
    from mjgoals.sweep.ray_sync import RunSync, run_on_node, version_key, wait_ready

    # absolute: the actor's working directory is not this process's
    jobs = [(run, str(Path(path).absolute()), command) for run, path, command in jobs]
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"log_to_driver": False}
        term = signal.getsignal(signal.SIGTERM)
        try:
            if address:
                check_reachable(address)
                ray.init(address=address, **kwargs)
            else:  # "local": never join a cluster that happens to run on this machine
                ray.init(address="local", num_cpus=workers, include_dashboard=False, **kwargs)
        except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            raise UserError(f"cannot start or join {where}: {one_line(exc)}") from None
        finally:
            _restore_sigterm(term)
        started = True
    sync = None
    pending: dict[Any, Any] = {}
    try:
        here = ray.get_runtime_context().get_node_id()
        sync = (
            ray.remote(num_cpus=0, max_restarts=0)(RunSync)
            .options(scheduling_strategy=NodeAffinitySchedulingStrategy(here, soft=False))
            .remote([path for _, path, _ in jobs], version_key(package_versions()))
        )
        wait_ready(sync, ray, ACTOR_START_SECONDS)
        remote = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(run_on_node)
        for run, path, command in jobs:
            pending[remote.remote(sync, path, run.cfg, command)] = (run, path)
        slots = int(ray.cluster_resources().get("CPU", workers)) or workers
        while pending:
            _collect(ray, sync, pending, on_result, timeout=0.5)
            progress.status(min(slots, len(pending)))
    except KeyboardInterrupt:
        _stop(ray, sync, pending, on_result)
        raise
    finally:
        if sync is not None:
            try:
                ray.get(sync.close.remote(), timeout=30)
            except Exception:  # noqa: BLE001,S110 - the actor's end releases its locks anyway
                pass
            try:
                ray.kill(sync)
            except Exception:  # noqa: BLE001,S110 - already gone with its node or session
                pass
        if started:
            ray.shutdown()


def _restore_sigterm(handler) -> None:
    """Put back the SIGTERM handler ``ray.init`` replaced (its own exits at once): the
    sweep's, which stops the runs with a checkpoint."""
    if callable(handler) or handler in (signal.SIG_DFL, signal.SIG_IGN):
        try:
            signal.signal(signal.SIGTERM, handler)
        except ValueError:  # not the main thread: ray.init left it alone too
            pass


def _collect(ray, sync, pending: dict, on_result, *, timeout: float, stopping: bool = False):
    ready, _ = ray.wait(list(pending), num_returns=1, timeout=timeout)
    for ref in ready:
        run, path = pending.pop(ref)
        try:
            result = ray.get(ref)
        except Exception as exc:  # noqa: BLE001 - the task never returned: lost or cancelled
            if stopping and isinstance(exc, ray.exceptions.TaskCancelledError):
                result = {"status": "interrupted"}
            else:
                result = {"status": "failed", "error": _lost(exc)}
            try:
                sync.release.remote(path)
            except Exception:  # noqa: BLE001,S110 - released at close anyway
                pass
        on_result(run, result)


def _stop(ray, sync, pending: dict, on_result) -> None:
    for ref in pending:
        try:
            ray.cancel(ref)  # a running run gets a KeyboardInterrupt: it checkpoints and stops
        except Exception:  # noqa: BLE001,S110 - best effort on the way out
            pass
    deadline = time.monotonic() + STOP_SECONDS
    while pending and time.monotonic() < deadline:
        try:
            _collect(ray, sync, pending, on_result, timeout=0.2, stopping=True)
        except KeyboardInterrupt:  # another Ctrl-C: stop waiting
            break
