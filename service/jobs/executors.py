"""The executor seam: one small protocol, a process pool and a Dask cluster behind it.

Floor tasks are plain data in and plain data out (DESIGN.md: CasADi objects are not picklable),
so the same function runs in a local ``ProcessPoolExecutor`` or on Dask workers through
``Client.get_executor(pure=False)``. Both return ``concurrent.futures.Future`` objects.

A pool worker that dies (killed, out of memory, ``os._exit``) breaks the whole
``ProcessPoolExecutor``: every in-flight future fails with ``BrokenProcessPool``. The pool is then
rebuilt once per breakage (a generation number tells stale failures from fresh ones) and the
runner re-queues the affected floors. Dask reschedules tasks of a lost worker by itself.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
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

    def recover(self, generation: int) -> None:
        """Replace broken machinery if ``generation`` is still the current one."""
        ...

    def warm_up(self, function: TaskFunction, task: dict[str, Any]) -> None:
        """Start the workers this executor owns with ``function(task)`` each, before the first job needs them."""
        ...

    def shutdown(self) -> None:
        """Stop accepting tasks and release workers."""
        ...


# How often a pool worker checks that the server that started it is still alive [s].
ORPHAN_CHECK_INTERVAL_S = 1.0


def _init_worker(niceness: int, server_pid: int) -> None:
    """Pool worker initializer: a lower priority, and an exit when the server is gone.

    Solves yield the CPU to the API process, so polling stays fast under load. A server killed
    alone (``kill -9``, the OOM killer) left its workers behind for good: each finished its floor
    and then waited on its task pipe forever. They now exit once their parent changes or the
    server is gone (it may die before a new worker gets here), within a second when idle; a
    running IPOPT call holds the interpreter until it returns.
    """
    if niceness > 0:
        os.nice(niceness)
    threading.Thread(target=_exit_when_orphaned, args=(os.getppid(), server_pid), name="orphan-watch", daemon=True).start()


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, under another user
    return True


def _exit_when_orphaned(parent_pid: int, server_pid: int) -> None:
    while os.getppid() == parent_pid and _process_exists(server_pid):
        time.sleep(ORPHAN_CHECK_INTERVAL_S)
    logger.warning("pool worker %s: the server (pid %s) is gone; exiting", os.getpid(), server_pid)
    os._exit(1)


class ProcessPoolFloorExecutor:
    """A ``ProcessPoolExecutor`` (spawn or forkserver context) rebuilt when a worker dies."""

    backend = "process-pool"

    def __init__(self, workers: int, *, context: str = "spawn", niceness: int = 10) -> None:
        self._workers = workers
        self._niceness = niceness
        self._context = multiprocessing.get_context(context)
        self._lock = threading.Lock()
        self._generation = 0
        self._pool = self._new_pool()
        self.rebuilds = 0

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self._workers, mp_context=self._context, initializer=_init_worker, initargs=(self._niceness, os.getpid())
        )

    @property
    def capacity(self) -> int:
        """One task per worker: floors not yet handed to a worker stay cancellable in the store."""
        return self._workers

    def submit(self, function: TaskFunction, task: dict[str, Any]) -> tuple[Future[dict[str, Any]], int]:
        """Submit to the current pool, rebuilding it first if it is already known broken."""
        with self._lock:
            try:
                return self._pool.submit(function, task), self._generation
            except BrokenProcessPool:
                self._rebuild_locked()
                return self._pool.submit(function, task), self._generation

    def is_worker_lost(self, error: BaseException) -> bool:
        """A broken pool means a worker process died."""
        return isinstance(error, BrokenProcessPool)

    def recover(self, generation: int) -> None:
        """Rebuild the pool once per breakage."""
        with self._lock:
            if generation == self._generation:
                self._rebuild_locked()

    def _rebuild_locked(self) -> None:
        logger.warning("process pool broken (a worker died); rebuilding it")
        old = self._pool
        self._pool = self._new_pool()
        self._generation += 1
        self.rebuilds += 1
        old.shutdown(wait=False, cancel_futures=True)

    def warm_up(self, function: TaskFunction, task: dict[str, Any]) -> None:
        """Start every worker now with one small solve each, so the first job does not pay for the
        workers' start (spawn, imports, IPOPT's libraries); the pool starts a worker per task waiting."""
        with self._lock:
            futures = [self._pool.submit(function, task) for _ in range(self._workers)]
        started_s = time.monotonic()
        for future in futures:
            future.add_done_callback(lambda done, t0=started_s: _log_warm_up(done, time.monotonic() - t0))

    def worker_pids(self) -> list[int]:
        """Process ids of the current pool's live workers (for diagnostics and tests)."""
        processes = getattr(self._pool, "_processes", None) or {}
        return [pid for pid, process in dict(processes).items() if process.is_alive()]

    def shutdown(self) -> None:
        """Stop the pool and its workers without waiting: their floors stay ``running`` in the store and are re-queued on the next start."""
        with self._lock:
            processes = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                if process.is_alive():
                    process.terminate()
            for process in processes:
                process.join(timeout=5.0)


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

    def recover(self, generation: int) -> None:
        """Nothing to rebuild: the scheduler replaces lost workers' tasks."""

    def warm_up(self, function: TaskFunction, task: dict[str, Any]) -> None:
        """Nothing to start: the cluster's workers are started, and kept warm, by whoever runs the cluster."""

    def shutdown(self) -> None:
        """Close the client (the cluster keeps running)."""
        try:
            self._executor.shutdown(wait=False)
        finally:
            self._client.close()


def _log_warm_up(future: Future[dict[str, Any]], elapsed_s: float) -> None:
    if future.cancelled() or future.exception() is not None:
        logger.warning("pool warm-up did not finish: %r", None if future.cancelled() else future.exception())
    else:
        logger.info("pool worker warmed up in %.2f s", elapsed_s)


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


def make_executor(*, workers: int, dask_scheduler: str | None, pool_context: str = "spawn", worker_niceness: int = 10) -> FloorExecutor:
    """The process pool, or Dask when a scheduler address is given."""
    if dask_scheduler:
        return DaskFloorExecutor(dask_scheduler)
    return ProcessPoolFloorExecutor(workers, context=pool_context, niceness=worker_niceness)
