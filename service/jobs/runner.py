"""The job runner: hands pending floors to the executor and records what comes back.

One dispatcher thread in the API process. It keeps at most ``executor.capacity`` floors in
flight, so floors not handed out stay ``pending`` in the store, where a cancel withdraws them
before they start (DESIGN.md: floors not yet started are not solved). Each finished floor is
written to the store at once (progress); when the last floor of a job is in, the job's result is
assembled from the stored floor results. The runner holds nothing a restart would need: on
start-up the store re-queues what was running (:meth:`Store.recover`). A cancelled or failed
job's floors are aborted in the executor, running ones included (their workers are ended).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

from service.jobs.executors import FloorExecutor, TaskFunction
from service.problems import problem
from service.store import FloorClaim, Store, utc_ago

logger = logging.getLogger(__name__)

# How often finished jobs past their retention are deleted [s] (or more often, for a shorter retention).
PURGE_INTERVAL_S = 60.0

# (plan, floor results, backend) -> the job's result, and the problem that fails the job despite
# it (the result is kept with it), or None to succeed.
AssembleFunction = Callable[[dict[str, Any], list[dict[str, Any]], str], tuple[dict[str, Any], dict[str, Any] | None]]


def worker_lost_problem(detail: str) -> dict[str, Any]:
    """The problem recorded when a job's worker died more often than allowed."""
    return problem(500, "worker-lost", "Worker lost", detail)


def _floor_name(claim: FloorClaim) -> str:
    """How a problem names the floor: its level when the task has one (a mission's floors do)."""
    level = claim.task.get("level")
    return f"level {level}" if level is not None else f"floor {claim.index}"


@dataclass
class _InFlight:
    claim: FloorClaim
    generation: int


class JobRunner:
    """Dispatch floor tasks of queued jobs to an executor and collect their results."""

    def __init__(
        self,
        *,
        store: Store,
        executor: FloorExecutor,
        task_function: TaskFunction,
        assemble_function: AssembleFunction,
        max_floor_attempts: int = 3,
        idle_wait_s: float = 0.5,
        lease_renew_s: float = 10.0,
        retention_s: float | None = None,
    ) -> None:
        self._store = store
        self._executor = executor
        self._task_function = task_function
        self._assemble = assemble_function
        self._max_floor_attempts = max_floor_attempts
        self._idle_wait_s = idle_wait_s
        self._lease_renew_s = lease_renew_s
        self._leases_renewed_at = time.monotonic()
        self._retention_s = retention_s
        self._purged_at = -float("inf")
        self._in_flight: dict[Future[dict[str, Any]], _InFlight] = {}
        self._completions: queue.SimpleQueue[Future[dict[str, Any]]] = queue.SimpleQueue()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def backend(self) -> str:
        """The executor's name as recorded in results."""
        return self._executor.backend

    def start(self) -> None:
        """Start the dispatcher thread."""
        self._thread = threading.Thread(target=self._run, name="job-runner", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop dispatching; floors in flight stay ``running`` in the store and are re-queued on the next start."""
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def notify(self) -> None:
        """Something changed in the store (a new job, a cancel): look again now."""
        self._wake.set()

    def _run(self) -> None:
        while not self._stopping.is_set():
            try:
                self._step()
            except Exception:  # noqa: BLE001 - the dispatcher must survive anything one job does
                logger.exception("job runner step failed")
                self._stopping.wait(1.0)
            self._wake.wait(self._idle_wait_s)
            self._wake.clear()

    def _step(self) -> None:
        if self._in_flight and time.monotonic() - self._leases_renewed_at >= self._lease_renew_s:
            # A shared store's claims last a lease: renewed while the floors are solved (a no-op on SQLite).
            self._store.renew_leases()
            self._leases_renewed_at = time.monotonic()
        if self._retention_s is not None and time.monotonic() - self._purged_at >= min(PURGE_INTERVAL_S, self._retention_s):
            self._purged_at = time.monotonic()
            deleted = self._store.delete_finished_jobs(utc_ago(self._retention_s))
            if deleted:
                logger.info("deleted %d jobs finished more than %g s ago (retention)", deleted, self._retention_s)
        self._collect_completions()
        self._withdraw_cancelled()
        while len(self._in_flight) < self._executor.capacity and not self._stopping.is_set():
            claim = self._store.claim_next_floor()
            if claim is None:
                break
            self._submit(claim)
        self._assemble_finished_floors()

    def _submit(self, claim: FloorClaim) -> None:
        try:
            future, generation = self._executor.submit(self._task_function, claim.task)
        except Exception as error:  # noqa: BLE001 - e.g. the Dask scheduler is unreachable
            logger.exception("could not submit floor %s of job %s", claim.index, claim.job_id)
            if claim.attempts < self._max_floor_attempts:
                self._store.requeue_floor(claim.job_id, claim.index, attempt=claim.attempts)
                self._stopping.wait(1.0)  # give a restarting scheduler a moment
            else:
                detail = f"could not submit {_floor_name(claim)} ({claim.attempts} attempts): {error}"
                self._fail(claim.job_id, problem(503, "executor-unavailable", "Executor unavailable", detail))
            return
        self._in_flight[future] = _InFlight(claim, generation)
        future.add_done_callback(self._on_done)

    def _on_done(self, future: Future[dict[str, Any]]) -> None:
        self._completions.put(future)
        self._wake.set()

    def _collect_completions(self) -> None:
        while True:
            try:
                future = self._completions.get_nowait()
            except queue.Empty:
                return
            entry = self._in_flight.pop(future, None)
            if entry is not None:
                self._handle_completion(future, entry)

    def _handle_completion(self, future: Future[dict[str, Any]], entry: _InFlight) -> None:
        claim = entry.claim
        job = self._store.get_job(claim.job_id)
        if job is None or job.is_finished:
            self._store.cancel_floor(claim.job_id, claim.index)
            return
        error = None if future.cancelled() else future.exception()
        if future.cancelled() or (error is not None and self._executor.is_worker_lost(error)):
            self._executor.recover(entry.generation)
            # Charged to this floor alone: its worker died under it (a server's crash is not).
            losses = self._store.record_worker_loss(claim.job_id, claim.index, attempt=claim.attempts)
            if losses is None:
                return  # the claim no longer holds the floor (taken over): nothing of ours to record
            if losses < self._max_floor_attempts:
                logger.warning("worker lost on floor %s of job %s (attempt %s); re-queued", claim.index, claim.job_id, claim.attempts)
            else:
                times = "attempt" if losses == 1 else "attempts"
                detail = f"{_floor_name(claim)} lost its worker on {losses} {times}"
                self._fail(claim.job_id, worker_lost_problem(f"{detail} ({error})" if error is not None else detail))
            return
        if error is not None:
            self._store.cancel_floor(claim.job_id, claim.index)  # the floor fails its job: it does not stay running
            if self._executor.is_time_limit(error):
                detail = f"{_floor_name(claim)}: {error}; its worker was ended (setting AGV_PLANNER_FLOOR_TIME_LIMIT_S)"
                self._fail(claim.job_id, problem(500, "floor-time-limit", "Floor over its time limit", detail))
            else:
                logger.error("floor %s of job %s raised %r", claim.index, claim.job_id, error)
                detail = f"{_floor_name(claim)}: {type(error).__name__}: {error}"
                self._fail(claim.job_id, problem(500, "solve-failed", "Floor solve failed", detail))
            return
        job = self._store.finish_floor(claim.job_id, claim.index, future.result(), attempt=claim.attempts)
        if job.floors_done >= job.floors_total:
            self._assemble_job(claim.job_id, job.plan)

    def _assemble_job(self, job_id: str, plan: dict[str, Any]) -> None:
        results = self._store.floor_results(job_id)
        try:
            result, failure = self._assemble(plan, [r for r in results if r is not None], self._executor.backend)
        except Exception as error:  # noqa: BLE001 - recorded as the job's problem
            logger.exception("assembling job %s failed", job_id)
            self._fail(job_id, problem(500, "assemble-failed", "Result assembly failed", f"{type(error).__name__}: {error}"))
            return
        if failure is not None:
            self._store.fail_job(job_id, failure, result=result)
            logger.info("job %s failed: %s", job_id, failure["detail"])
            return
        self._store.succeed_job(job_id, result)
        logger.info("job %s succeeded", job_id)

    def _fail(self, job_id: str, error: dict[str, Any]) -> None:
        self._store.fail_job(job_id, error)
        self._withdraw(job_id)

    def _withdraw(self, job_id: str) -> None:
        """Stop the job's floors in the executor, running ones too (their workers are ended and replaced)."""
        for future, entry in list(self._in_flight.items()):
            if entry.claim.job_id == job_id:
                self._executor.abort(future)

    def _withdraw_cancelled(self) -> None:
        job_ids = {entry.claim.job_id for entry in self._in_flight.values()}
        for job_id in job_ids:
            job = self._store.get_job(job_id)
            if job is not None and job.is_finished:
                self._withdraw(job_id)

    def _assemble_finished_floors(self) -> None:
        """Assemble jobs whose floors are all done but whose result is not stored (see ``jobs_to_assemble``)."""
        for job in self._store.jobs_to_assemble():
            self._assemble_job(job.id, job.plan)
