"""The interface the service needs from its store, whatever database is behind it.

:class:`Store` lists what the routes, the job service and the runner call; SQLite
(:class:`~service.store.SqliteStore`) is the one back-end today. Another (PostgreSQL) is a class
with these methods returning the same records and raising the same errors
(:class:`~service.store.records.IdempotencyConflict`); code outside ``service.store`` annotates
with :class:`Store` and only the application factory names a back-end.
"""

from __future__ import annotations

from typing import Any, Protocol

from service.store.records import BuildingRecord, FloorClaim, JobRecord


class Store(Protocol):
    """Buildings and trajectory jobs, durable across restarts; every method is one transaction, safe from any thread."""

    def close(self) -> None:
        """Release the database connection."""

    # Buildings.

    def put_building(self, building_id: str, body: dict[str, Any], content_hash: str) -> tuple[BuildingRecord, bool]:
        """Store or replace a building; returns the record and whether it was new."""

    def get_building(self, building_id: str) -> BuildingRecord | None:
        """The stored building, or None."""

    def list_buildings(self, *, limit: int, after_id: str | None = None) -> list[BuildingRecord]:
        """Buildings in id order, starting after ``after_id``."""

    def delete_building(self, building_id: str) -> bool:
        """Remove a building; whether it existed."""

    # Jobs, as the API submits, reads and cancels them.

    def create_job(
        self,
        *,
        job_id: str,
        request: dict[str, Any],
        plan: dict[str, Any],
        tasks: list[dict[str, Any]],
        idempotency_key: str | None = None,
        body_hash: str | None = None,
        keys_created_after: str | None = None,
        max_unfinished_jobs: int | None = None,
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job with its floor tasks, or the job its idempotency key already made; whether it was created.

        :class:`QueueFull` when ``max_unfinished_jobs`` are queued or running; keys created before ``keys_created_after`` have expired.
        """

    def find_idempotent_job(
        self, key: str, body_hash: str, *, legacy_hashes: tuple[str, ...] = (), keys_created_after: str | None = None
    ) -> JobRecord | None:
        """The job an Idempotency-Key made for this body; None for a new or expired key; :class:`IdempotencyConflict` for another body."""

    def get_job(self, job_id: str) -> JobRecord | None:
        """The job, or None."""

    def list_jobs(self, *, status: str | None = None, limit: int = 50, before_seq: int | None = None) -> list[JobRecord]:
        """Jobs newest first, optionally of one status, starting below ``before_seq``."""

    def request_cancel(self, job_id: str) -> JobRecord | None:
        """Cancel a queued or running job at once; the job as it now is, or None when unknown."""

    # Floors, as the runner claims and finishes them.

    def claim_next_floor(self) -> FloorClaim | None:
        """Mark the oldest pending floor of an unfinished, uncancelled job running and return it."""

    def finish_floor(self, job_id: str, index: int, result: dict[str, Any], *, attempt: int | None = None) -> JobRecord:
        """Record a floor's result and count it done, only if the claim of ``attempt`` still holds it; returns the job."""

    def requeue_floor(self, job_id: str, index: int, *, attempt: int | None = None) -> None:
        """Put a floor whose worker was lost back in line, only if the claim of ``attempt`` still holds it."""

    def record_worker_loss(self, job_id: str, index: int, *, attempt: int) -> int | None:
        """Charge a floor whose worker died under the claim of ``attempt`` and re-queue it; its losses, or None if not held."""

    def delete_finished_jobs(self, finished_before: str) -> int:
        """Delete jobs finished before ``finished_before`` (ISO time), with their floors and idempotency keys; how many."""

    def renew_leases(self) -> int:
        """Extend the leases of the floors this server is solving (stores shared by several servers); how many."""

    def cancel_floor(self, job_id: str, index: int) -> None:
        """A running floor of a cancelled job returned or was withdrawn: it will not count."""

    def floor_results(self, job_id: str) -> list[dict[str, Any] | None]:
        """Each floor's result in task order (None where not done)."""

    def jobs_to_assemble(self, limit: int = 20) -> list[JobRecord]:
        """Unfinished jobs with every floor done, whose result is still to be assembled."""

    def succeed_job(self, job_id: str, result: dict[str, Any]) -> None:
        """Mark a job succeeded with its result."""

    def fail_job(self, job_id: str, error: dict[str, Any], *, result: dict[str, Any] | None = None) -> None:
        """Mark a job failed with a problem object (and the result that failed, if any)."""

    # Server start and stop.

    def recover(self) -> list[str]:
        """At start-up: re-queue, uncharged, what a dead server of this store left running (its own store only); the ids."""

    def release_running(self) -> list[str]:
        """On a clean shutdown: put running jobs back in the queue without counting the interrupted start."""
