"""The rows both stores share: buildings, jobs, floors and idempotency keys, in SQL both SQLite and PostgreSQL run.

Written once with ``?`` placeholders; each back-end (:class:`~service.store.SqliteStore`,
:class:`~service.store.postgres.PostgresStore`) gives :meth:`_transaction` (the PostgreSQL one
translates the placeholders), and says how a floor's writes are fenced (:meth:`_fence`: by the
claim's attempt, and on PostgreSQL also by the server holding its lease) and what a floor that
leaves ``running`` gives up (:attr:`_RELEASE`). Claims, leases and start-up recovery differ and
stay with each back-end.

Job life cycle: ``queued -> running -> succeeded | failed | cancelled`` (a cancel is final at once;
floors already running are discarded when they return). Floor life cycle: ``pending -> running ->
done``, or ``cancelled``; a floor whose worker died goes back to ``pending``, charged one loss.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from typing import Any

from service.store.records import BuildingRecord, IdempotencyConflict, JobRecord, QueueFull, decode_json, encode_json, utc_now

# A key with its job in one read: a retention purge elsewhere cannot come between the two.
_KEYED_JOB = (
    "SELECT k.body_hash AS key_body_hash, k.created_at AS key_created_at, j.* FROM idempotency_keys k JOIN jobs j ON j.id = k.job_id "
    "WHERE k.key = ?"
)


class SharedRows:
    """The store's methods that read and write the same way on both back-ends."""

    # What a floor leaving ``running`` gives up besides its status (PostgreSQL: its lease).
    _RELEASE = ""
    # How building ids are ordered and compared (byte order on both, for the cursor pages).
    _ID = "id"

    # Each back-end gives ``_transaction()``: one transaction on a connection whose ``execute`` and
    # ``executemany`` take ``?`` placeholders (a stub here would shadow SQLite's own in the MRO).
    _transaction: Any

    def _reading(self) -> AbstractContextManager[Any]:
        """A connection to read from (by default a transaction)."""
        return self._transaction()

    def _before_create(self, db: Any) -> None:
        """Serialise job creation where several servers share the store (the queue limit and idempotency keys)."""

    def _fence(self, attempt: int | None) -> tuple[str, tuple[Any, ...]]:
        """The WHERE clause that lets only the claim of ``attempt`` write a floor (no clause for None)."""
        return ("", ()) if attempt is None else (" AND attempts = ?", (attempt,))

    def put_building(self, building_id: str, body: dict[str, Any], content_hash: str) -> tuple[BuildingRecord, bool]:
        """Store or replace a building; returns the record and whether it was new."""
        now = utc_now()
        with self._transaction() as db:
            existing = db.execute("SELECT created_at FROM buildings WHERE id = ?", (building_id,)).fetchone()
            created_at = existing["created_at"] if existing else now
            db.execute(
                "INSERT INTO buildings (id, body, content_hash, created_at, updated_at) VALUES (?, ?, ?, ?, ?) "
                "ON CONFLICT (id) DO UPDATE SET body = excluded.body, content_hash = excluded.content_hash, updated_at = excluded.updated_at",
                (building_id, encode_json(body), content_hash, created_at, now),
            )
        return BuildingRecord(building_id, body, content_hash, created_at, now), existing is None

    def get_building(self, building_id: str) -> BuildingRecord | None:
        """The stored building, or None."""
        with self._reading() as db:
            row = db.execute("SELECT * FROM buildings WHERE id = ?", (building_id,)).fetchone()
        return None if row is None else BuildingRecord.from_row(row)

    def list_buildings(self, *, limit: int, after_id: str | None = None) -> list[BuildingRecord]:
        """Buildings in id order, starting after ``after_id``."""
        with self._reading() as db:
            rows = db.execute(
                f"SELECT * FROM buildings WHERE {self._ID} > ? ORDER BY {self._ID} LIMIT ?", (after_id or "", limit)
            ).fetchall()
        return [BuildingRecord.from_row(row) for row in rows]

    def delete_building(self, building_id: str) -> bool:
        """Remove a building; whether it existed."""
        with self._transaction() as db:
            return db.execute("DELETE FROM buildings WHERE id = ?", (building_id,)).rowcount > 0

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
            self._before_create(db)
            if idempotency_key is not None:
                row = db.execute(_KEYED_JOB, (idempotency_key,)).fetchone()
                if row is not None and not (keys_created_after is not None and row["key_created_at"] < keys_created_after):
                    if row["key_body_hash"] != body_hash:
                        raise IdempotencyConflict(idempotency_key, row["id"])
                    return JobRecord.from_row(row), False
                db.execute("DELETE FROM idempotency_keys WHERE key = ?", (idempotency_key,))  # expired: bound anew
            if max_unfinished_jobs is not None:
                unfinished = db.execute("SELECT COUNT(*) AS n FROM jobs WHERE status IN ('queued', 'running')").fetchone()["n"]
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
        with self._reading() as db:
            row = db.execute(_KEYED_JOB, (key,)).fetchone()
        if row is None or (keys_created_after is not None and row["key_created_at"] < keys_created_after):
            return None
        if row["key_body_hash"] not in (body_hash, *legacy_hashes):
            raise IdempotencyConflict(key, row["id"])
        return JobRecord.from_row(row)

    def get_job(self, job_id: str) -> JobRecord | None:
        """The job, or None."""
        with self._reading() as db:
            row = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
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
        with self._reading() as db:
            rows = db.execute(f"SELECT * FROM jobs {where} ORDER BY seq DESC LIMIT ?", (*params, limit)).fetchall()
        return [JobRecord.from_row(row) for row in rows]

    def floor_results(self, job_id: str) -> list[dict[str, Any] | None]:
        """Each floor's result in task order (None where not done)."""
        with self._reading() as db:
            rows = db.execute("SELECT result FROM job_floors WHERE job_id = ? ORDER BY idx", (job_id,)).fetchall()
        return [decode_json(row["result"]) for row in rows]

    def floor_statuses(self, job_id: str) -> list[tuple[str, int]]:
        """Each floor's (status, attempts) in task order."""
        with self._reading() as db:
            rows = db.execute("SELECT status, attempts FROM job_floors WHERE job_id = ? ORDER BY idx", (job_id,)).fetchall()
        return [(row["status"], row["attempts"]) for row in rows]

    def finish_floor(self, job_id: str, index: int, result: dict[str, Any], *, attempt: int | None = None) -> JobRecord:
        """Record a floor's result and count it done (only from the claim of ``attempt``, when given); returns the updated job."""
        fence, fence_params = self._fence(attempt)
        with self._transaction() as db:
            changed = db.execute(
                f"UPDATE job_floors SET status = 'done', result = ?{self._RELEASE} WHERE job_id = ? AND idx = ? AND status = 'running'{fence}",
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
        with self._reading() as db:
            rows = db.execute(
                "SELECT * FROM jobs WHERE status IN ('queued', 'running') AND floors_done >= floors_total ORDER BY seq LIMIT ?", (limit,)
            ).fetchall()
        return [JobRecord.from_row(row) for row in rows]

    def requeue_floor(self, job_id: str, index: int, *, attempt: int | None = None) -> None:
        """Put a floor whose worker was lost back in line (only from the claim of ``attempt``, when given)."""
        fence, fence_params = self._fence(attempt)
        with self._transaction() as db:
            db.execute(
                f"UPDATE job_floors SET status = 'pending'{self._RELEASE} WHERE job_id = ? AND idx = ? AND status = 'running'{fence}",
                (job_id, index, *fence_params),
            )

    def record_worker_loss(self, job_id: str, index: int, *, attempt: int) -> int | None:
        """The floor's worker died under the claim of ``attempt``: charge the floor one loss and put it back in line.

        Returns its losses so far, or None when that claim no longer holds the floor.
        """
        fence, fence_params = self._fence(attempt)
        with self._transaction() as db:
            row = db.execute(
                f"UPDATE job_floors SET status = 'pending', worker_losses = worker_losses + 1{self._RELEASE} "
                f"WHERE job_id = ? AND idx = ? AND status = 'running'{fence} RETURNING worker_losses",
                (job_id, index, *fence_params),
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
                db.execute(
                    "UPDATE jobs SET cancel_requested = TRUE, status = 'cancelled', finished_at = ? WHERE id = ?", (utc_now(), job_id)
                )
                db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = ? AND status = 'pending'", (job_id,))
            return JobRecord.from_row(db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone())

    def cancel_floor(self, job_id: str, index: int) -> None:
        """A running floor of a cancelled job returned or was withdrawn: it will not count."""
        with self._transaction() as db:
            db.execute(
                f"UPDATE job_floors SET status = 'cancelled'{self._RELEASE} WHERE job_id = ? AND idx = ? AND status = 'running'",
                (job_id, index),
            )
