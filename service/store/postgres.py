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

from service.store.records import FloorClaim, StoreUnavailable, decode_json, utc_now
from service.store.rows import SharedRows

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


class _Qmark:
    """A psycopg connection taking the shared rows' ``?`` placeholders (psycopg's are ``%s``)."""

    def __init__(self, connection: psycopg.Connection) -> None:
        self._connection = connection

    def execute(self, sql: str, params: Any = None) -> psycopg.Cursor:
        return self._connection.execute(sql.replace("?", "%s"), params)

    def executemany(self, sql: str, params_seq: Any) -> None:
        with self._connection.cursor() as cursor:
            cursor.executemany(sql.replace("?", "%s"), params_seq)


class PostgresStore(SharedRows):
    """The :class:`~service.store.base.Store` on PostgreSQL; ``owner`` names this server in its leases."""

    # A floor leaving ``running`` gives up its lease; ids compare byte-wise, as SQLite's do (cursor pages).
    _RELEASE = ", lease_owner = NULL, lease_expires_at = NULL"
    _ID = 'id COLLATE "C"'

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
    def _transaction(self) -> Iterator[_Qmark]:
        """One pooled connection inside one transaction, committed on exit; a lost server is :class:`StoreUnavailable`."""
        try:
            with self._pool.connection(timeout=10.0) as connection:
                yield _Qmark(connection)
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

    def _before_create(self, db: _Qmark) -> None:
        """One creator of jobs at a time across servers: the queue limit and the idempotency keys hold for all of them."""
        db.execute("SELECT pg_advisory_xact_lock(%s)", (_CREATE_LOCK,))

    def _fence(self, attempt: int | None) -> tuple[str, tuple[Any, ...]]:
        """Only this server's claim (of ``attempt``, when given) writes a floor: a lost lease's late answer is dropped."""
        clause, params = super()._fence(attempt)
        return " AND lease_owner = ?" + clause, (self.owner, *params)

    def schema_version(self) -> int:
        """The schema version recorded in the database."""
        with self._transaction() as db:
            return int(db.execute("SELECT MAX(version) AS version FROM schema_version").fetchone()["version"])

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

    def renew_leases(self) -> int:
        """Extend the leases of every floor this server is solving; how many."""
        with self._transaction() as db:
            return db.execute(
                "UPDATE job_floors SET lease_expires_at = now() + make_interval(secs => %s) WHERE lease_owner = %s AND status = 'running'",
                (self.lease_s, self.owner),
            ).rowcount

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
