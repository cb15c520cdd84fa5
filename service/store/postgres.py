"""The PostgreSQL store: one database shared by several API servers, floors claimed under leases.

Chosen by a ``postgresql://`` database URL. psycopg 3 with a connection pool; each method is one
transaction. What differs from SQLite, and why:

* **Leases.** A server claims a pending floor, or a running floor whose lease has expired (its
  server died), with ``FOR UPDATE SKIP LOCKED`` (two servers never take the same floor), and holds
  it under a lease it renews while the floor is solved (:meth:`renew_leases`, from the runner).
  Lease times are the database's clock (``now()``), so servers' clocks need not agree.
* **Fenced writes.** A floor's result or re-queue is written only by the claim that holds it (its
  owner and attempt number): a late answer from a server whose lease was taken over is dropped.
  Floors may be solved more than once; each result is recorded once, and a job is finished once
  (its final status is written only from ``queued``/``running``).
* **No start-up recovery.** Another server's running floors are not this server's to re-queue;
  expired leases hand them on. A clean stop hands this server's leases back uncharged.
* **One writer of new jobs at a time** (a transaction-scoped advisory lock): the queue limit and
  idempotency keys hold across servers.

Connection failures (PostgreSQL restarting) surface as :class:`StoreUnavailable` (a 503); the pool
reconnects once the server is back.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import psycopg
from psycopg.rows import dict_row
from psycopg_pool import ConnectionPool

from service.store.records import (
    BuildingRecord,
    FloorClaim,
    IdempotencyConflict,
    JobRecord,
    QueueFull,
    StoreUnavailable,
    decode_json,
    encode_json,
    utc_now,
)

logger = logging.getLogger(__name__)

# Schema versions and the statements that reach each from the one before (version 1 from nothing).
MIGRATIONS: dict[int, str] = {
    1: """
CREATE TABLE buildings (
    id TEXT PRIMARY KEY,
    body TEXT NOT NULL,
    content_hash TEXT NOT NULL,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL
);
CREATE TABLE jobs (
    seq BIGSERIAL PRIMARY KEY,
    id TEXT NOT NULL UNIQUE,
    status TEXT NOT NULL,
    created_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT,
    request TEXT NOT NULL,
    plan TEXT NOT NULL,
    floors_total INTEGER NOT NULL,
    floors_done INTEGER NOT NULL DEFAULT 0,
    attempts INTEGER NOT NULL DEFAULT 0,
    cancel_requested BOOLEAN NOT NULL DEFAULT FALSE,
    error TEXT,
    result TEXT
);
CREATE INDEX jobs_by_status ON jobs (status, seq);
CREATE TABLE job_floors (
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    idx INTEGER NOT NULL,
    status TEXT NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    task TEXT NOT NULL,
    result TEXT,
    lease_owner TEXT,
    lease_expires_at TIMESTAMPTZ,
    PRIMARY KEY (job_id, idx)
);
CREATE INDEX job_floors_by_status ON job_floors (status, job_id);
CREATE TABLE idempotency_keys (
    key TEXT PRIMARY KEY,
    body_hash TEXT NOT NULL,
    job_id TEXT NOT NULL,
    created_at TEXT NOT NULL
);
""",
}
MIGRATIONS[2] = "ALTER TABLE job_floors ADD COLUMN worker_losses INTEGER NOT NULL DEFAULT 0"
SCHEMA_VERSION = max(MIGRATIONS)
# Advisory lock keys: schema set-up, and job creation (queue limit and idempotency keys).
_SCHEMA_LOCK, _CREATE_LOCK = 7_240_001, 7_240_002


class PostgresSchemaError(RuntimeError):
    """The database was written by a newer version of the service."""


class PostgresStore:
    """The :class:`~service.store.base.Store` on PostgreSQL; ``owner`` names this server in its leases."""

    def __init__(
        self,
        url: str,
        *,
        owner: str,
        lease_s: float = 30.0,
        pool_size: int = 8,
    ) -> None:
        self.url, self.owner, self.lease_s = url, owner, lease_s
        self._pool = ConnectionPool(
            url,
            min_size=1,
            max_size=pool_size,
            kwargs={"row_factory": dict_row},
            check=ConnectionPool.check_connection,
            open=False,
            name="agv-planner",
        )
        try:
            self._pool.open(wait=True, timeout=30.0)
        except psycopg.errors.Error as error:
            self._pool.close()
            raise StoreUnavailable(f"cannot reach PostgreSQL: {error}") from error
        except Exception as error:  # psycopg_pool.PoolTimeout
            self._pool.close()
            raise StoreUnavailable(f"cannot reach PostgreSQL: {error}") from error
        self._migrate()

    def close(self) -> None:
        """Close the pool."""
        self._pool.close()

    @contextmanager
    def _transaction(self) -> Iterator[psycopg.Connection]:
        """One pooled connection inside one transaction, committed on exit; a lost server is :class:`StoreUnavailable`."""
        try:
            with self._pool.connection(timeout=10.0) as connection:
                yield connection
        except psycopg.OperationalError as error:
            raise StoreUnavailable(f"PostgreSQL is unavailable: {error}") from error
        except Exception as error:
            if type(error).__name__ == "PoolTimeout":
                raise StoreUnavailable(f"no PostgreSQL connection within 10 s: {error}") from error
            raise

    def _migrate(self) -> None:
        """Bring the schema to :data:`SCHEMA_VERSION` (one server at a time); refuse a newer one."""
        with self._transaction() as db:
            db.execute("SELECT pg_advisory_xact_lock(%s)", (_SCHEMA_LOCK,))
            db.execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)")
            version = db.execute("SELECT MAX(version) AS version FROM schema_version").fetchone()["version"] or 0
            if version > SCHEMA_VERSION:
                raise PostgresSchemaError(f"database has schema version {version}; this service knows up to {SCHEMA_VERSION}")
            for step in range(version + 1, SCHEMA_VERSION + 1):
                db.execute(MIGRATIONS[step])
                db.execute("INSERT INTO schema_version (version) VALUES (%s)", (step,))
                logger.info("PostgreSQL schema migrated to version %d", step)

    def schema_version(self) -> int:
        """The schema version recorded in the database."""
        with self._transaction() as db:
            return int(db.execute("SELECT MAX(version) AS version FROM schema_version").fetchone()["version"])

    # Buildings.

    def put_building(self, building_id: str, body: dict[str, Any], content_hash: str) -> tuple[BuildingRecord, bool]:
        """Store or replace a building (a replaced one keeps its ``created_at``); returns it and whether it was new."""
        now = utc_now()
        with self._transaction() as db:
            row = db.execute(
                "INSERT INTO buildings (id, body, content_hash, created_at, updated_at) VALUES (%s, %s, %s, %s, %s) "
                "ON CONFLICT (id) DO UPDATE SET body = EXCLUDED.body, content_hash = EXCLUDED.content_hash, updated_at = EXCLUDED.updated_at "
                "RETURNING created_at, (xmax = 0) AS inserted",
                (building_id, encode_json(body), content_hash, now, now),
            ).fetchone()
        return BuildingRecord(building_id, body, content_hash, row["created_at"], now), bool(row["inserted"])

    def get_building(self, building_id: str) -> BuildingRecord | None:
        """The stored building, or None."""
        with self._transaction() as db:
            row = db.execute("SELECT * FROM buildings WHERE id = %s", (building_id,)).fetchone()
        return None if row is None else BuildingRecord.from_row(row)

    def list_buildings(self, *, limit: int, after_id: str | None = None) -> list[BuildingRecord]:
        """Buildings in id order, starting after ``after_id``."""
        with self._transaction() as db:
            rows = db.execute('SELECT * FROM buildings WHERE id > %s ORDER BY id COLLATE "C" LIMIT %s', (after_id or "", limit)).fetchall()
        return [BuildingRecord.from_row(row) for row in rows]

    def delete_building(self, building_id: str) -> bool:
        """Remove a building; whether it existed."""
        with self._transaction() as db:
            return db.execute("DELETE FROM buildings WHERE id = %s", (building_id,)).rowcount > 0

    # Jobs.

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
        """Insert a queued job with its floor tasks, or the job its idempotency key already made (see the SQLite store)."""
        with self._transaction() as db:
            db.execute("SELECT pg_advisory_xact_lock(%s)", (_CREATE_LOCK,))
            if idempotency_key is not None:
                row = db.execute("SELECT body_hash, job_id, created_at FROM idempotency_keys WHERE key = %s", (idempotency_key,)).fetchone()
                if row is not None and keys_created_after is not None and row["created_at"] < keys_created_after:
                    db.execute("DELETE FROM idempotency_keys WHERE key = %s", (idempotency_key,))
                elif row is not None:
                    if row["body_hash"] != body_hash:
                        raise IdempotencyConflict(idempotency_key, row["job_id"])
                    return JobRecord.from_row(db.execute("SELECT * FROM jobs WHERE id = %s", (row["job_id"],)).fetchone()), False
            if max_unfinished_jobs is not None:
                unfinished = db.execute("SELECT COUNT(*) AS n FROM jobs WHERE status IN ('queued', 'running')").fetchone()["n"]
                if unfinished >= max_unfinished_jobs:
                    raise QueueFull(unfinished, max_unfinished_jobs)
            now = utc_now()
            db.execute(
                "INSERT INTO jobs (id, status, created_at, request, plan, floors_total) VALUES (%s, 'queued', %s, %s, %s, %s)",
                (job_id, now, encode_json(request), encode_json(plan), len(tasks)),
            )
            with db.cursor() as cursor:
                cursor.executemany(
                    "INSERT INTO job_floors (job_id, idx, status, task) VALUES (%s, %s, 'pending', %s)",
                    [(job_id, index, encode_json(task)) for index, task in enumerate(tasks)],
                )
            if idempotency_key is not None:
                db.execute(
                    "INSERT INTO idempotency_keys (key, body_hash, job_id, created_at) VALUES (%s, %s, %s, %s)",
                    (idempotency_key, body_hash, job_id, now),
                )
            job = db.execute("SELECT * FROM jobs WHERE id = %s", (job_id,)).fetchone()
        return JobRecord.from_row(job), True

    def find_idempotent_job(
        self, key: str, body_hash: str, *, legacy_hashes: tuple[str, ...] = (), keys_created_after: str | None = None
    ) -> JobRecord | None:
        """The job an Idempotency-Key made for this body; None for a new or expired key; :class:`IdempotencyConflict` for another body."""
        with self._transaction() as db:
            row = db.execute("SELECT body_hash, job_id, created_at FROM idempotency_keys WHERE key = %s", (key,)).fetchone()
            if row is None or (keys_created_after is not None and row["created_at"] < keys_created_after):
                return None
            if row["body_hash"] not in (body_hash, *legacy_hashes):
                raise IdempotencyConflict(key, row["job_id"])
            job = db.execute("SELECT * FROM jobs WHERE id = %s", (row["job_id"],)).fetchone()
        return JobRecord.from_row(job)

    def get_job(self, job_id: str) -> JobRecord | None:
        """The job, or None."""
        with self._transaction() as db:
            row = db.execute("SELECT * FROM jobs WHERE id = %s", (job_id,)).fetchone()
        return None if row is None else JobRecord.from_row(row)

    def list_jobs(self, *, status: str | None = None, limit: int = 50, before_seq: int | None = None) -> list[JobRecord]:
        """Jobs newest first, optionally of one status, starting below ``before_seq``."""
        clauses, params = [], []
        if status is not None:
            clauses.append("status = %s")
            params.append(status)
        if before_seq is not None:
            clauses.append("seq < %s")
            params.append(before_seq)
        where = ("WHERE " + " AND ".join(clauses)) if clauses else ""
        with self._transaction() as db:
            rows = db.execute(f"SELECT * FROM jobs {where} ORDER BY seq DESC LIMIT %s", (*params, limit)).fetchall()
        return [JobRecord.from_row(row) for row in rows]

    def request_cancel(self, job_id: str) -> JobRecord | None:
        """Cancel a queued or running job at once: pending floors are withdrawn, running ones are discarded when they return."""
        with self._transaction() as db:
            row = db.execute("SELECT status FROM jobs WHERE id = %s FOR UPDATE", (job_id,)).fetchone()
            if row is None:
                return None
            if row["status"] in ("queued", "running"):
                db.execute(
                    "UPDATE jobs SET cancel_requested = TRUE, status = 'cancelled', finished_at = %s WHERE id = %s", (utc_now(), job_id)
                )
                db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = %s AND status = 'pending'", (job_id,))
            return JobRecord.from_row(db.execute("SELECT * FROM jobs WHERE id = %s", (job_id,)).fetchone())

    # Floors, under leases.

    def claim_next_floor(self) -> FloorClaim | None:
        """Take the oldest pending floor, or a running one whose lease expired, under a new lease of this server.

        A takeover is not charged to the floor: its server died, not its worker (see :meth:`record_worker_loss`).
        """
        with self._transaction() as db:
            row = db.execute(
                "SELECT f.job_id, f.idx, f.status, f.attempts, f.task, j.status AS job_status FROM job_floors f "
                "JOIN jobs j ON j.id = f.job_id "
                "WHERE j.status IN ('queued', 'running') AND NOT j.cancel_requested "
                "AND (f.status = 'pending' OR (f.status = 'running' AND f.lease_expires_at < now())) "
                "ORDER BY j.seq, f.idx LIMIT 1 FOR UPDATE OF f SKIP LOCKED"
            ).fetchone()
            if row is None:
                return None
            if row["status"] == "running":
                logger.warning(
                    "floor %s of job %s: its lease expired; taken over (attempt %s)", row["idx"], row["job_id"], row["attempts"] + 1
                )
            if row["job_status"] == "queued":
                db.execute(
                    "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, %s), attempts = attempts + 1 WHERE id = %s",
                    (utc_now(), row["job_id"]),
                )
            db.execute(
                "UPDATE job_floors SET status = 'running', attempts = attempts + 1, lease_owner = %s, "
                "lease_expires_at = now() + make_interval(secs => %s) WHERE job_id = %s AND idx = %s",
                (self.owner, self.lease_s, row["job_id"], row["idx"]),
            )
            return FloorClaim(row["job_id"], row["idx"], row["attempts"] + 1, decode_json(row["task"]))

    def record_worker_loss(self, job_id: str, index: int, *, attempt: int) -> int | None:
        """This server saw the floor's worker die: charge it one loss and put it back in line; its losses, or None if not held."""
        with self._transaction() as db:
            row = db.execute(
                "UPDATE job_floors SET status = 'pending', worker_losses = worker_losses + 1, lease_owner = NULL, lease_expires_at = NULL "
                "WHERE job_id = %s AND idx = %s AND status = 'running' AND attempts = %s AND lease_owner = %s RETURNING worker_losses",
                (job_id, index, attempt, self.owner),
            ).fetchone()
        return None if row is None else int(row["worker_losses"])

    def delete_finished_jobs(self, finished_before: str) -> int:
        """Delete the jobs finished before ``finished_before`` (ISO time) with their floors and idempotency keys; how many."""
        with self._transaction() as db:
            db.execute(
                "DELETE FROM idempotency_keys WHERE job_id IN "
                "(SELECT id FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled') AND finished_at < %s)",
                (finished_before,),
            )
            return db.execute(
                "DELETE FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled') AND finished_at < %s", (finished_before,)
            ).rowcount

    def renew_leases(self) -> int:
        """Extend the leases of every floor this server is solving; how many."""
        with self._transaction() as db:
            return db.execute(
                "UPDATE job_floors SET lease_expires_at = now() + make_interval(secs => %s) WHERE lease_owner = %s AND status = 'running'",
                (self.lease_s, self.owner),
            ).rowcount

    def _fenced(self, attempt: int | None) -> tuple[str, tuple[Any, ...]]:
        """The WHERE clause that lets only this server's claim of this attempt write."""
        return (" AND lease_owner = %s" + (" AND attempts = %s" if attempt is not None else "")), (
            (self.owner,) if attempt is None else (self.owner, attempt)
        )

    def finish_floor(self, job_id: str, index: int, result: dict[str, Any], *, attempt: int | None = None) -> JobRecord:
        """Record a floor's result and count it done, if this server's claim still holds it; returns the job."""
        fence, fence_params = self._fenced(attempt)
        with self._transaction() as db:
            changed = db.execute(
                "UPDATE job_floors SET status = 'done', result = %s, lease_owner = NULL, lease_expires_at = NULL "
                f"WHERE job_id = %s AND idx = %s AND status = 'running'{fence}",
                (encode_json(result), job_id, index, *fence_params),
            ).rowcount
            if changed:
                db.execute("UPDATE jobs SET floors_done = floors_done + 1 WHERE id = %s", (job_id,))
            else:
                logger.warning("floor %s of job %s: a result from a lease no longer held (attempt %s) was dropped", index, job_id, attempt)
            return JobRecord.from_row(db.execute("SELECT * FROM jobs WHERE id = %s", (job_id,)).fetchone())

    def requeue_floor(self, job_id: str, index: int, *, attempt: int | None = None) -> None:
        """Put a floor whose worker was lost back in line (if this server's claim still holds it)."""
        fence, fence_params = self._fenced(attempt)
        with self._transaction() as db:
            db.execute(
                "UPDATE job_floors SET status = 'pending', lease_owner = NULL, lease_expires_at = NULL "
                f"WHERE job_id = %s AND idx = %s AND status = 'running'{fence}",
                (job_id, index, *fence_params),
            )

    def cancel_floor(self, job_id: str, index: int) -> None:
        """A running floor of a cancelled job returned or was withdrawn: it will not count."""
        with self._transaction() as db:
            db.execute(
                "UPDATE job_floors SET status = 'cancelled', lease_owner = NULL, lease_expires_at = NULL "
                "WHERE job_id = %s AND idx = %s AND status = 'running'",
                (job_id, index),
            )

    def floor_results(self, job_id: str) -> list[dict[str, Any] | None]:
        """Each floor's result in task order (None where not done)."""
        with self._transaction() as db:
            rows = db.execute("SELECT result FROM job_floors WHERE job_id = %s ORDER BY idx", (job_id,)).fetchall()
        return [decode_json(row["result"]) for row in rows]

    def floor_statuses(self, job_id: str) -> list[tuple[str, int]]:
        """Each floor's (status, attempts) in task order."""
        with self._transaction() as db:
            rows = db.execute("SELECT status, attempts FROM job_floors WHERE job_id = %s ORDER BY idx", (job_id,)).fetchall()
        return [(row["status"], row["attempts"]) for row in rows]

    def jobs_to_assemble(self, limit: int = 20) -> list[JobRecord]:
        """Unfinished jobs with every floor done, whose result is still to be assembled (by whichever server comes first)."""
        with self._transaction() as db:
            rows = db.execute(
                "SELECT * FROM jobs WHERE status IN ('queued', 'running') AND floors_done >= floors_total ORDER BY seq LIMIT %s", (limit,)
            ).fetchall()
        return [JobRecord.from_row(row) for row in rows]

    def succeed_job(self, job_id: str, result: dict[str, Any]) -> None:
        """Mark a job succeeded with its result (once: a second server's assembly finds it finished)."""
        with self._transaction() as db:
            self._finish_in(db, job_id, "succeeded", result=result)

    def fail_job(self, job_id: str, error: dict[str, Any], *, result: dict[str, Any] | None = None) -> None:
        """Mark a job failed with a problem object (and the result that failed, if any); its unstarted floors are not solved."""
        with self._transaction() as db:
            self._finish_in(db, job_id, "failed", result=result, error=error)

    @staticmethod
    def _finish_in(
        db: psycopg.Connection, job_id: str, status: str, *, result: dict[str, Any] | None = None, error: dict[str, Any] | None = None
    ) -> None:
        db.execute(
            "UPDATE jobs SET status = %s, finished_at = %s, result = %s, error = %s WHERE id = %s AND status IN ('queued', 'running')",
            (status, utc_now(), encode_json(result), encode_json(error), job_id),
        )
        db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = %s AND status = 'pending'", (job_id,))

    # Server start and stop.

    def recover(self) -> list[str]:
        """Nothing at start-up: running floors belong to their servers' leases, which hand them on when they expire."""
        return []

    def release_running(self) -> list[str]:
        """On a clean shutdown: hand this server's floors back to the queue, their interrupted attempt not counted."""
        with self._transaction() as db:
            rows = db.execute(
                "UPDATE job_floors SET status = 'pending', attempts = GREATEST(attempts - 1, 0), lease_owner = NULL, lease_expires_at = NULL "
                "WHERE lease_owner = %s AND status = 'running' RETURNING job_id",
                (self.owner,),
            ).fetchall()
        released = sorted({row["job_id"] for row in rows})
        if released:
            logger.info("shutdown: handed back the floors of jobs %s", released)
        return released
