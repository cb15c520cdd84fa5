"""Job rows of the SQLite store: jobs, their floors and idempotency keys; claims, finishing, cancel, recovery.

Job life cycle: ``queued -> running -> succeeded | failed | cancelled`` (a cancel is final at once;
floors already running are discarded when they return).
Floor life cycle: ``pending -> running -> done``, or ``cancelled``; a floor whose worker died goes
back to ``pending`` (bounded by its attempts). Every state a restart must see lives here: a job's
request, its prepared plan, each floor's task and result, attempts and cancellation.
"""

from __future__ import annotations

import logging
from typing import Any

from service.store.database import SqliteDatabase
from service.store.records import FloorClaim, IdempotencyConflict, JobRecord, QueueFull, decode_json, encode_json, utc_now

logger = logging.getLogger(__name__)


class SqliteJobs(SqliteDatabase):
    """The ``jobs``, ``job_floors`` and ``idempotency_keys`` tables, changed together in one transaction each."""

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
        """Insert a queued job with its floor tasks; with a known idempotency key, the existing job instead.

        Returns the job and whether it was created. Raises :class:`IdempotencyConflict` when the key
        was used with another body, and :class:`QueueFull` when ``max_unfinished_jobs`` jobs are
        already queued or running (counted in the insert's transaction, so concurrent requests
        cannot pass the limit together). A key created before ``keys_created_after`` has expired:
        it is bound anew.
        """
        with self._transaction() as db:
            if idempotency_key is not None:
                row = db.execute("SELECT body_hash, job_id, created_at FROM idempotency_keys WHERE key = ?", (idempotency_key,)).fetchone()
                if row is not None and keys_created_after is not None and row["created_at"] < keys_created_after:
                    db.execute("DELETE FROM idempotency_keys WHERE key = ?", (idempotency_key,))
                elif row is not None:
                    if row["body_hash"] != body_hash:
                        raise IdempotencyConflict(idempotency_key, row["job_id"])
                    job = db.execute("SELECT * FROM jobs WHERE id = ?", (row["job_id"],)).fetchone()
                    return JobRecord.from_row(job), False
            if max_unfinished_jobs is not None:
                unfinished = db.execute("SELECT COUNT(*) FROM jobs WHERE status IN ('queued', 'running')").fetchone()[0]
                if unfinished >= max_unfinished_jobs:
                    raise QueueFull(unfinished, max_unfinished_jobs)
            now = utc_now()
            db.execute(
                "INSERT INTO jobs (id, status, created_at, request, plan, floors_total) VALUES (?, 'queued', ?, ?, ?, ?)",
                (job_id, now, encode_json(request), encode_json(plan), len(tasks)),
            )
            db.executemany(
                "INSERT INTO job_floors (job_id, idx, status, task) VALUES (?, ?, 'pending', ?)",
                [(job_id, index, encode_json(task)) for index, task in enumerate(tasks)],
            )
            if idempotency_key is not None:
                db.execute(
                    "INSERT INTO idempotency_keys (key, body_hash, job_id, created_at) VALUES (?, ?, ?, ?)",
                    (idempotency_key, body_hash, job_id, now),
                )
            job = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return JobRecord.from_row(job), True

    def find_idempotent_job(
        self, key: str, body_hash: str, *, legacy_hashes: tuple[str, ...] = (), keys_created_after: str | None = None
    ) -> JobRecord | None:
        """The job an Idempotency-Key made for this body; None for a new (or expired) key; :class:`IdempotencyConflict` for another body.

        ``legacy_hashes``: the same body under an earlier hashing rule, for keys stored before it changed.
        ``keys_created_after``: keys created before it have expired.
        """
        with self._lock:
            row = self._connection.execute("SELECT body_hash, job_id, created_at FROM idempotency_keys WHERE key = ?", (key,)).fetchone()
            if row is None or (keys_created_after is not None and row["created_at"] < keys_created_after):
                return None
            if row["body_hash"] not in (body_hash, *legacy_hashes):
                raise IdempotencyConflict(key, row["job_id"])
            job = self._connection.execute("SELECT * FROM jobs WHERE id = ?", (row["job_id"],)).fetchone()
        return JobRecord.from_row(job)

    def get_job(self, job_id: str) -> JobRecord | None:
        """The job, or None."""
        with self._lock:
            row = self._connection.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else JobRecord.from_row(row)

    def list_jobs(self, *, status: str | None = None, limit: int = 50, before_seq: int | None = None) -> list[JobRecord]:
        """Jobs newest first, optionally of one status, starting below ``before_seq``."""
        clauses, params = [], []
        if status is not None:
            clauses.append("status = ?")
            params.append(status)
        if before_seq is not None:
            clauses.append("seq < ?")
            params.append(before_seq)
        where = ("WHERE " + " AND ".join(clauses)) if clauses else ""
        with self._lock:
            rows = self._connection.execute(f"SELECT * FROM jobs {where} ORDER BY seq DESC LIMIT ?", (*params, limit)).fetchall()
        return [JobRecord.from_row(row) for row in rows]

    def floor_results(self, job_id: str) -> list[dict[str, Any] | None]:
        """Each floor's result in task order (None where not done)."""
        with self._lock:
            rows = self._connection.execute("SELECT result FROM job_floors WHERE job_id = ? ORDER BY idx", (job_id,)).fetchall()
        return [decode_json(row["result"]) for row in rows]

    def floor_statuses(self, job_id: str) -> list[tuple[str, int]]:
        """Each floor's (status, attempts) in task order."""
        with self._lock:
            rows = self._connection.execute("SELECT status, attempts FROM job_floors WHERE job_id = ? ORDER BY idx", (job_id,)).fetchall()
        return [(row["status"], row["attempts"]) for row in rows]

    def claim_next_floor(self) -> FloorClaim | None:
        """Mark the oldest pending floor of an unfinished, uncancelled job running and return it."""
        with self._transaction() as db:
            row = db.execute(
                "SELECT f.job_id, f.idx, f.attempts, f.task, j.status AS job_status FROM job_floors f "
                "JOIN jobs j ON j.id = f.job_id "
                "WHERE f.status = 'pending' AND j.status IN ('queued', 'running') AND j.cancel_requested = 0 "
                "ORDER BY j.seq, f.idx LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            if row["job_status"] == "queued":
                db.execute(
                    "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, ?), attempts = attempts + 1 WHERE id = ?",
                    (utc_now(), row["job_id"]),
                )
            db.execute(
                "UPDATE job_floors SET status = 'running', attempts = attempts + 1 WHERE job_id = ? AND idx = ?",
                (row["job_id"], row["idx"]),
            )
        return FloorClaim(row["job_id"], row["idx"], row["attempts"] + 1, decode_json(row["task"]))

    def finish_floor(self, job_id: str, index: int, result: dict[str, Any], *, attempt: int | None = None) -> JobRecord:
        """Record a floor's result and count it done (only from the claim of ``attempt``, when given); returns the updated job."""
        fence, fence_params = ("", ()) if attempt is None else (" AND attempts = ?", (attempt,))
        with self._transaction() as db:
            changed = db.execute(
                f"UPDATE job_floors SET status = 'done', result = ? WHERE job_id = ? AND idx = ? AND status = 'running'{fence}",
                (encode_json(result), job_id, index, *fence_params),
            ).rowcount
            if changed:
                db.execute("UPDATE jobs SET floors_done = floors_done + 1 WHERE id = ?", (job_id,))
            return JobRecord.from_row(db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone())

    def jobs_to_assemble(self, limit: int = 20) -> list[JobRecord]:
        """Unfinished jobs with every floor done: no floors at all, or a result never assembled.

        The second arises when the server stopped (or a store call failed) between the last
        floor's commit and the job's; at start-up such a job is queued again with nothing to solve.
        """
        with self._lock:
            rows = self._connection.execute(
                "SELECT * FROM jobs WHERE status IN ('queued', 'running') AND floors_done >= floors_total ORDER BY seq LIMIT ?", (limit,)
            ).fetchall()
        return [JobRecord.from_row(row) for row in rows]

    def requeue_floor(self, job_id: str, index: int, *, attempt: int | None = None) -> None:
        """Put a floor whose worker was lost back in line (only from the claim of ``attempt``, when given)."""
        fence, fence_params = ("", ()) if attempt is None else (" AND attempts = ?", (attempt,))
        with self._transaction() as db:
            db.execute(
                f"UPDATE job_floors SET status = 'pending' WHERE job_id = ? AND idx = ? AND status = 'running'{fence}",
                (job_id, index, *fence_params),
            )

    def record_worker_loss(self, job_id: str, index: int, *, attempt: int) -> int | None:
        """The floor's worker died under the claim of ``attempt``: charge the floor one loss and put it back in line.

        Returns its losses so far, or None when that claim no longer holds the floor.
        """
        with self._transaction() as db:
            row = db.execute(
                "UPDATE job_floors SET status = 'pending', worker_losses = worker_losses + 1 "
                "WHERE job_id = ? AND idx = ? AND status = 'running' AND attempts = ? RETURNING worker_losses",
                (job_id, index, attempt),
            ).fetchone()
        return None if row is None else int(row["worker_losses"])

    def delete_finished_jobs(self, finished_before: str) -> int:
        """Delete the jobs finished before ``finished_before`` (ISO time) with their floors and idempotency keys; how many."""
        with self._transaction() as db:
            db.execute(
                "DELETE FROM idempotency_keys WHERE job_id IN "
                "(SELECT id FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled') AND finished_at < ?)",
                (finished_before,),
            )
            return db.execute(
                "DELETE FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled') AND finished_at < ?", (finished_before,)
            ).rowcount

    def renew_leases(self) -> int:
        """Nothing to renew: one server owns a SQLite database (its lock), so its claims need no lease."""
        return 0

    def succeed_job(self, job_id: str, result: dict[str, Any]) -> None:
        """Mark a job succeeded with its result."""
        self._finish(job_id, "succeeded", result=result)

    def fail_job(self, job_id: str, error: dict[str, Any], *, result: dict[str, Any] | None = None) -> None:
        """Mark a job failed with a problem object (and the result that failed, if any); its unstarted floors are not solved."""
        self._finish(job_id, "failed", result=result, error=error)

    def _finish(self, job_id: str, status: str, *, result: dict[str, Any] | None = None, error: dict[str, Any] | None = None) -> None:
        """Give an unfinished job its final status; its pending floors are withdrawn."""
        with self._transaction() as db:
            db.execute(
                "UPDATE jobs SET status = ?, finished_at = ?, result = ?, error = ? WHERE id = ? AND status IN ('queued', 'running')",
                (status, utc_now(), encode_json(result), encode_json(error), job_id),
            )
            db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = ? AND status = 'pending'", (job_id,))

    def request_cancel(self, job_id: str) -> JobRecord | None:
        """Cancel a queued or running job at once: pending floors are withdrawn, running ones are discarded when they return."""
        with self._transaction() as db:
            row = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                return None
            if row["status"] in ("queued", "running"):
                db.execute("UPDATE jobs SET cancel_requested = 1, status = 'cancelled', finished_at = ? WHERE id = ?", (utc_now(), job_id))
                db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = ? AND status = 'pending'", (job_id,))
            return JobRecord.from_row(db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone())

    def cancel_floor(self, job_id: str, index: int) -> None:
        """A running floor of a cancelled job returned or was withdrawn: it will not count."""
        with self._transaction() as db:
            db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = ? AND idx = ? AND status = 'running'", (job_id, index))

    def release_running(self) -> list[str]:
        """On a clean shutdown: put running jobs back in the queue without counting the interrupted start."""
        with self._transaction() as db:
            rows = db.execute("SELECT id FROM jobs WHERE status = 'running'").fetchall()
            for row in rows:
                db.execute(
                    "UPDATE job_floors SET status = 'pending', attempts = MAX(attempts - 1, 0) WHERE job_id = ? AND status = 'running'",
                    (row["id"],),
                )
                db.execute("UPDATE jobs SET status = 'queued', attempts = MAX(attempts - 1, 0) WHERE id = ?", (row["id"],))
        released = [row["id"] for row in rows]
        if released:
            logger.info("shutdown: re-queued running jobs %s", released)
        return released

    def recover(self) -> list[str]:
        """At start-up: put the jobs left ``running`` by a server that died back in the queue, uncharged.

        Their floors were interrupted by the server's death, not by anything they did: the start
        is not counted (a floor is charged only for a worker death the runner saw, see
        :meth:`record_worker_loss`), so a crash loop fails no job. Floors of jobs that finished
        meanwhile are withdrawn. Returns the re-queued ids.
        """
        with self._transaction() as db:
            rows = db.execute("SELECT id FROM jobs WHERE status = 'running' ORDER BY seq").fetchall()
            db.execute(
                "UPDATE job_floors SET status = 'pending', attempts = MAX(attempts - 1, 0) WHERE status = 'running' "
                "AND job_id IN (SELECT id FROM jobs WHERE status = 'running')"
            )
            db.execute("UPDATE jobs SET status = 'queued', attempts = MAX(attempts - 1, 0) WHERE status = 'running'")
            db.execute(
                "UPDATE job_floors SET status = 'cancelled' WHERE status = 'running' "
                "AND job_id IN (SELECT id FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled'))"
            )
        requeued = [row["id"] for row in rows]
        if requeued:
            logger.warning("start-up recovery: re-queued %s (uncharged: the server stopped, not their floors)", requeued)
        return requeued
