"""The executor seam: one small protocol, local worker processes and a Dask cluster behind it.

Floor tasks are plain data in and plain data out (DESIGN.md: CasADi objects are not picklable),
so the same function runs in our own worker processes (:mod:`.worker_processes`: one task each,
a dead, aborted or overdue worker replaced on its own) or on Dask workers through
``Client.get_executor(pure=False)``. Both return ``concurrent.futures.Future`` objects. Dask
reschedules tasks of a lost worker by itself.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, Protocol

logger = logging.getLogger(__name__)

TaskFunction = Callable[[dict[str, Any]], dict[str, Any]]


class FloorExecutor(Protocol):
    """Where floor tasks run."""

    backend: str

    @property
    def capacity(self) -> int:
        """How many tasks may usefully run at once."""
        ...

    def submit(self, function: TaskFunction, task: dict[str, Any]) -> tuple[Future[dict[str, Any]], int]:
        """Start ``function(task)``; returns the future and the executor generation it runs in."""
        ...

    def is_worker_lost(self, error: BaseException) -> bool:
        """Whether a task failed because its worker died rather than because the task raised."""
        ...

    def is_time_limit(self, error: BaseException) -> bool:
        """Whether a task was ended for running past its hard time limit."""
        ...

    def recover(self, generation: int) -> None:
        """Replace broken machinery if ``generation`` is still the current one."""
        ...

    def abort(self, future: Future[dict[str, Any]]) -> None:
        """Stop ``future``'s task, running or not (its job was cancelled or failed); the future then fails or is cancelled."""
        ...

    def warm_up(self, function: TaskFunction, task: dict[str, Any]) -> None:
        """Start the workers this executor owns with ``function(task)`` each, before the first job needs them."""
        ...

    def shutdown(self) -> None:
        """Stop accepting tasks and release workers."""
        ...


class DaskFloorExecutor:
    """Floor tasks on a Dask distributed cluster through ``Client.get_executor(pure=False)``."""

    backend = "dask"

    def __init__(self, address: str, *, timeout_s: float = 30.0) -> None:
        from distributed import Client

        self._client = Client(address, timeout=timeout_s, set_as_default=False)
        self._executor = self._client.get_executor(pure=False)
        self._capacity = 1
        self._capacity_checked_at = -float("inf")
        logger.info("connected to Dask scheduler %s", address)

    @property
    def capacity(self) -> int:
        """The cluster's total worker threads (at least one), asked of the scheduler every few seconds."""
        now = time.monotonic()
        if now - self._capacity_checked_at > 2.0:
            self._capacity_checked_at = now
            try:
                self._capacity = max(1, sum(self._client.nthreads().values()))
            except Exception:  # noqa: BLE001 - a scheduler hiccup must not stop dispatching
                logger.warning("could not ask the Dask scheduler for its workers", exc_info=True)
        return self._capacity

    def submit(self, function: TaskFunction, task: dict[str, Any]) -> tuple[Future[dict[str, Any]], int]:
        """Send the task to the cluster."""
        return self._executor.submit(function, task), 0

    def is_worker_lost(self, error: BaseException) -> bool:
        """Dask retries lost workers itself; a ``KilledWorker`` means it gave up."""
        return type(error).__name__ == "KilledWorker"

    def is_time_limit(self, error: BaseException) -> bool:
        """The cluster's workers have no hard limit of ours."""
        return False

    def recover(self, generation: int) -> None:
        """Nothing to rebuild: the scheduler replaces lost workers' tasks."""

    def abort(self, future: Future[dict[str, Any]]) -> None:
        """Ask the cluster to cancel the task (a running one is released by its worker when it can)."""
        future.cancel()

    def warm_up(self, function: TaskFunction, task: dict[str, Any]) -> None:
        """Nothing to start: the cluster's workers are started, and kept warm, by whoever runs the cluster."""

    def shutdown(self) -> None:
        """Close the client (the cluster keeps running)."""
        try:
            self._executor.shutdown(wait=False)
        finally:
            self._client.close()


def warm_up_task() -> dict[str, Any]:
    """A floor task that costs a worker a tenth of a second: 2 m straight on an empty 6 m x 4 m floor."""
    from planner_core import Mission, Scenario, prepare_mission

    building = Scenario.model_validate(
        {"name": "warm-up", "floors": [{"level": 1, "bounds": {"x_min": 0, "y_min": 0, "x_max": 6, "y_max": 4}}]}
    )
    mission = Mission.model_validate(
        {"start": {"level": 1, "x": 1, "y": 2, "heading": 0}, "goal": {"level": 1, "x": 3, "y": 2, "heading": 0}}
    )
    return prepare_mission(building.building(), mission).floor_tasks[0].model_dump(mode="json")


def make_executor(
    *,
    workers: int,
    dask_scheduler: str | None,
    pool_context: str = "spawn",
    worker_niceness: int = 10,
    task_time_limit_s: float = 0.0,
    memory_limit_mb: int = 0,
) -> FloorExecutor:
    """Local worker processes (with their hard limits), or Dask when a scheduler address is given."""
    if dask_scheduler:
        return DaskFloorExecutor(dask_scheduler)
    from service.jobs.worker_processes import WorkerProcessExecutor

    return WorkerProcessExecutor(
        workers, context=pool_context, niceness=worker_niceness, task_time_limit_s=task_time_limit_s, memory_limit_mb=memory_limit_mb
    )
