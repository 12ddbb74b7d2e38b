"""The Ray backend: each run as a Ray task (one CPU each)."""

from __future__ import annotations

from typing import Any

from mjgoals.errors import UserError
from mjgoals.sweep.execute import execute_run, one_line

RAY_HINT = "pip install 'mjgoals[ray]'"


def import_ray():
    try:
        import ray
    except ImportError:
        raise UserError(f"--backend ray needs Ray, which is not installed: {RAY_HINT}") from None
    return ray


def run_ray(jobs, workers: int, address: str | None, on_result, progress) -> None:
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"log_to_driver": False}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, **kwargs)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
    pending: dict[Any, Any] = {}
    try:
        for run, path, command in jobs:
            pending[remote.remote(run.cfg, str(path), command)] = run
        slots = int(ray.cluster_resources().get("CPU", workers)) or workers
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in ready:
                run = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - task or worker failure
                    result = {"status": "failed", "error": one_line(exc)}
                on_result(run, result)
            progress.status(min(slots, len(pending)))
    except KeyboardInterrupt:
        for ref in pending:
            try:
                ray.cancel(ref)
            except Exception:  # noqa: BLE001,S110 - best effort on the way out
                pass
        raise
    finally:
        if started:
            ray.shutdown()
