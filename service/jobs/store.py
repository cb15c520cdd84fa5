"""SQLite store for buildings, trajectory jobs, their floors and idempotency keys.

One real database file in WAL mode, so readers (GET requests) never wait for the runner's writes.
Every state a restart must see lives here: a job's request, its prepared plan, each floor's task
and result, attempts and cancellation. The schema carries a version number; opening a database
with a newer version than this code knows is refused instead of guessed at.

Job life cycle: ``queued -> running -> succeeded | failed | cancelled`` (a cancel is final at once;
floors already running are discarded when they return).
Floor life cycle: ``pending -> running -> done``, or ``cancelled``; a floor whose worker died goes
back to ``pending`` (bounded by its attempts).
"""

from __future__ import annotations

import fcntl
import json
import logging
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS buildings (
    id TEXT PRIMARY KEY,
    body TEXT NOT NULL,
    content_hash TEXT NOT NULL,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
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
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    error TEXT,
    result TEXT
);
CREATE INDEX IF NOT EXISTS jobs_by_status ON jobs (status, seq);
CREATE TABLE IF NOT EXISTS job_floors (
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    idx INTEGER NOT NULL,
    status TEXT NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    task TEXT NOT NULL,
    result TEXT,
    PRIMARY KEY (job_id, idx)
);
CREATE INDEX IF NOT EXISTS job_floors_by_status ON job_floors (status, job_id);
CREATE TABLE IF NOT EXISTS idempotency_keys (
    key TEXT PRIMARY KEY,
    body_hash TEXT NOT NULL,
    job_id TEXT NOT NULL,
    created_at TEXT NOT NULL
);
"""

FINISHED_STATUSES = frozenset({"succeeded", "failed", "cancelled"})


def utc_now() -> str:
    """The current time as an ISO 8601 UTC timestamp."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class SchemaVersionError(RuntimeError):
    """The database was written by a newer version of the service."""


class IdempotencyConflict(Exception):
    """An Idempotency-Key was reused with a different request body."""

    def __init__(self, key: str, job_id: str) -> None:
        super().__init__(f"Idempotency-Key '{key}' was already used for job {job_id} with a different body")
        self.key = key
        self.job_id = job_id


@dataclass(frozen=True)
class JobRecord:
    """One row of ``jobs``, JSON columns decoded."""

    seq: int
    id: str
    status: str
    created_at: str
    started_at: str | None
    finished_at: str | None
    request: dict[str, Any]
    plan: dict[str, Any]
    floors_total: int
    floors_done: int
    attempts: int
    is_cancel_requested: bool
    error: dict[str, Any] | None
    result_text: str | None

    @property
    def result(self) -> dict[str, Any] | None:
        """The result decoded (``result_text`` is the stored JSON, sent as is by GET)."""
        return _decode(self.result_text)

    @property
    def is_finished(self) -> bool:
        """Whether the job reached a final status."""
        return self.status in FINISHED_STATUSES


@dataclass(frozen=True)
class FloorClaim:
    """A floor task handed to the runner to submit."""

    job_id: str
    index: int
    attempts: int
    task: dict[str, Any]


@dataclass(frozen=True)
class BuildingRecord:
    """One stored building."""

    id: str
    body: dict[str, Any]
    content_hash: str
    created_at: str
    updated_at: str


def _decode(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def _encode(value: Any) -> str | None:
    return None if value is None else json.dumps(value, separators=(",", ":"))


def _job(row: sqlite3.Row) -> JobRecord:
    return JobRecord(
        seq=row["seq"],
        id=row["id"],
        status=row["status"],
        created_at=row["created_at"],
        started_at=row["started_at"],
        finished_at=row["finished_at"],
        request=_decode(row["request"]),
        plan=_decode(row["plan"]),
        floors_total=row["floors_total"],
        floors_done=row["floors_done"],
        attempts=row["attempts"],
        is_cancel_requested=bool(row["cancel_requested"]),
        error=_decode(row["error"]),
        result_text=row["result"],
    )


class DatabaseInUse(RuntimeError):
    """Another server process owns this database."""


@contextmanager
def owned_database(path: str | Path) -> Iterator[None]:
    """Hold the database's lock file for a server's lifetime; refuse when another process holds it.

    Start-up recovery re-queues every ``running`` job, and a clean stop releases them: a second
    server on the same file (even one that then failed to bind its port) did both to the jobs
    the first one was running. The lock is an ``flock`` on ``<db>.lock``, released by the
    kernel however the process ends, so a killed server does not block its successor.
    """
    lock_path = Path(f"{path}.lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a") as lock_file:
        try:
            fcntl.flock(lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as error:
            raise DatabaseInUse(f"another server process is using {path} (one server per database)") from error
        try:
            yield
        finally:
            fcntl.flock(lock_file, fcntl.LOCK_UN)


class JobStore:
    """Thread-safe access to the service database (one connection, one lock, short transactions)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._connection = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30.0)
        self._connection.row_factory = sqlite3.Row
        self._connection.execute("PRAGMA journal_mode=WAL")
        self._connection.execute("PRAGMA synchronous=NORMAL")
        self._connection.execute("PRAGMA foreign_keys=ON")
        self._create_schema()

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._connection.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._connection.execute("BEGIN IMMEDIATE")
            try:
                yield self._connection
            except BaseException:
                self._connection.execute("ROLLBACK")
                raise
            self._connection.execute("COMMIT")

    def _create_schema(self) -> None:
        with self._lock:
            self._connection.executescript(_SCHEMA)
        with self._transaction() as db:
            row = db.execute("SELECT MAX(version) AS version FROM schema_version").fetchone()
            version = row["version"]
            if version is None:
                db.execute("INSERT INTO schema_version (version) VALUES (?)", (SCHEMA_VERSION,))
            elif version > SCHEMA_VERSION:
                raise SchemaVersionError(f"database {self.path} has schema version {version}; this service knows up to {SCHEMA_VERSION}")

    def schema_version(self) -> int:
        """The schema version recorded in the database."""
        with self._lock:
            return int(self._connection.execute("SELECT MAX(version) FROM schema_version").fetchone()[0])

    def journal_mode(self) -> str:
        """SQLite's journal mode (``wal``)."""
        with self._lock:
            return str(self._connection.execute("PRAGMA journal_mode").fetchone()[0])

    # Buildings ---------------------------------------------------------------------------------

    def put_building(self, building_id: str, body: dict[str, Any], content_hash: str) -> tuple[BuildingRecord, bool]:
        """Store or replace a building; returns the record and whether it was new."""
        now = utc_now()
        with self._transaction() as db:
            existing = db.execute("SELECT created_at FROM buildings WHERE id = ?", (building_id,)).fetchone()
            created_at = existing["created_at"] if existing else now
            db.execute(
                "INSERT INTO buildings (id, body, content_hash, created_at, updated_at) VALUES (?, ?, ?, ?, ?) "
                "ON CONFLICT (id) DO UPDATE SET body = excluded.body, content_hash = excluded.content_hash, updated_at = excluded.updated_at",
                (building_id, _encode(body), content_hash, created_at, now),
            )
        return BuildingRecord(building_id, body, content_hash, created_at, now), existing is None

    def get_building(self, building_id: str) -> BuildingRecord | None:
        """The stored building, or None."""
        with self._lock:
            row = self._connection.execute("SELECT * FROM buildings WHERE id = ?", (building_id,)).fetchone()
        if row is None:
            return None
        return BuildingRecord(row["id"], _decode(row["body"]), row["content_hash"], row["created_at"], row["updated_at"])

    def list_buildings(self, *, limit: int, after_id: str | None = None) -> list[BuildingRecord]:
        """Buildings in id order, starting after ``after_id``."""
        with self._lock:
            rows = self._connection.execute(
                "SELECT * FROM buildings WHERE id > ? ORDER BY id LIMIT ?", (after_id or "", limit)
            ).fetchall()
        return [BuildingRecord(r["id"], _decode(r["body"]), r["content_hash"], r["created_at"], r["updated_at"]) for r in rows]

    def delete_building(self, building_id: str) -> bool:
        """Remove a building; whether it existed."""
        with self._transaction() as db:
            return db.execute("DELETE FROM buildings WHERE id = ?", (building_id,)).rowcount > 0

    # Jobs --------------------------------------------------------------------------------------

    def create_job(
        self,
        *,
        job_id: str,
        request: dict[str, Any],
        plan: dict[str, Any],
        tasks: list[dict[str, Any]],
        idempotency_key: str | None = None,
        body_hash: str | None = None,
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job with its floor tasks; with a known idempotency key, the existing job instead.

        Returns the job and whether it was created. Raises :class:`IdempotencyConflict` when the key
        was used with another body.
        """
        with self._transaction() as db:
            if idempotency_key is not None:
                row = db.execute("SELECT body_hash, job_id FROM idempotency_keys WHERE key = ?", (idempotency_key,)).fetchone()
                if row is not None:
                    if row["body_hash"] != body_hash:
                        raise IdempotencyConflict(idempotency_key, row["job_id"])
                    job = db.execute("SELECT * FROM jobs WHERE id = ?", (row["job_id"],)).fetchone()
                    return _job(job), False
            now = utc_now()
            db.execute(
                "INSERT INTO jobs (id, status, created_at, request, plan, floors_total) VALUES (?, 'queued', ?, ?, ?, ?)",
                (job_id, now, _encode(request), _encode(plan), len(tasks)),
            )
            db.executemany(
                "INSERT INTO job_floors (job_id, idx, status, task) VALUES (?, ?, 'pending', ?)",
                [(job_id, index, _encode(task)) for index, task in enumerate(tasks)],
            )
            if idempotency_key is not None:
                db.execute(
                    "INSERT INTO idempotency_keys (key, body_hash, job_id, created_at) VALUES (?, ?, ?, ?)",
                    (idempotency_key, body_hash, job_id, now),
                )
            job = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _job(job), True

    def find_idempotent_job(self, key: str, body_hash: str, *, legacy_hashes: tuple[str, ...] = ()) -> JobRecord | None:
        """The job an Idempotency-Key made for this body; None for a new key; :class:`IdempotencyConflict` for another body.

        ``legacy_hashes``: the same body under an earlier hashing rule, for keys stored before it changed.
        """
        with self._lock:
            row = self._connection.execute("SELECT body_hash, job_id FROM idempotency_keys WHERE key = ?", (key,)).fetchone()
            if row is None:
                return None
            if row["body_hash"] not in (body_hash, *legacy_hashes):
                raise IdempotencyConflict(key, row["job_id"])
            job = self._connection.execute("SELECT * FROM jobs WHERE id = ?", (row["job_id"],)).fetchone()
        return _job(job)

    def get_job(self, job_id: str) -> JobRecord | None:
        """The job, or None."""
        with self._lock:
            row = self._connection.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else _job(row)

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
        return [_job(row) for row in rows]

    def floor_results(self, job_id: str) -> list[dict[str, Any] | None]:
        """Each floor's result in task order (None where not done)."""
        with self._lock:
            rows = self._connection.execute("SELECT result FROM job_floors WHERE job_id = ? ORDER BY idx", (job_id,)).fetchall()
        return [_decode(row["result"]) for row in rows]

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
            db.execute("UPDATE job_floors SET status = 'running', attempts = attempts + 1 WHERE job_id = ? AND idx = ?", (row["job_id"], row["idx"]))
        return FloorClaim(row["job_id"], row["idx"], row["attempts"] + 1, _decode(row["task"]))

    def finish_floor(self, job_id: str, index: int, result: dict[str, Any]) -> JobRecord:
        """Record a floor's result and count it done; returns the updated job."""
        with self._transaction() as db:
            changed = db.execute(
                "UPDATE job_floors SET status = 'done', result = ? WHERE job_id = ? AND idx = ? AND status = 'running'",
                (_encode(result), job_id, index),
            ).rowcount
            if changed:
                db.execute("UPDATE jobs SET floors_done = floors_done + 1 WHERE id = ?", (job_id,))
            return _job(db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone())

    def jobs_to_assemble(self, limit: int = 20) -> list[JobRecord]:
        """Unfinished jobs with every floor done: no floors at all, or a result never assembled.

        The second arises when the server stopped (or a store call failed) between the last
        floor's commit and the job's; at start-up such a job is queued again with nothing to solve.
        """
        with self._lock:
            rows = self._connection.execute(
                "SELECT * FROM jobs WHERE status IN ('queued', 'running') AND floors_done >= floors_total ORDER BY seq LIMIT ?", (limit,)
            ).fetchall()
        return [_job(row) for row in rows]

    def requeue_floor(self, job_id: str, index: int) -> None:
        """Put a floor whose worker was lost back in line."""
        with self._transaction() as db:
            db.execute("UPDATE job_floors SET status = 'pending' WHERE job_id = ? AND idx = ? AND status = 'running'", (job_id, index))

    def count_floors(self, job_id: str, status: str) -> int:
        """How many of the job's floors have ``status``."""
        with self._lock:
            return int(
                self._connection.execute("SELECT COUNT(*) FROM job_floors WHERE job_id = ? AND status = ?", (job_id, status)).fetchone()[0]
            )

    def succeed_job(self, job_id: str, result: dict[str, Any]) -> None:
        """Mark a job succeeded with its result."""
        self._finish(job_id, "succeeded", result=result)

    def fail_job(self, job_id: str, error: dict[str, Any], *, result: dict[str, Any] | None = None) -> None:
        """Mark a job failed with a problem object (and the result that failed, if any); its unstarted floors are not solved."""
        self._finish(job_id, "failed", result=result, error=error)

    def _finish(self, job_id: str, status: str, *, result: dict[str, Any] | None = None, error: dict[str, Any] | None = None) -> None:
        with self._transaction() as db:
            db.execute(
                "UPDATE jobs SET status = ?, finished_at = ?, result = ?, error = ? WHERE id = ? AND status IN ('queued', 'running')",
                (status, utc_now(), _encode(result), _encode(error), job_id),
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
                    "UPDATE jobs SET cancel_requested = 1, status = 'cancelled', finished_at = ? WHERE id = ?", (utc_now(), job_id)
                )
                db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = ? AND status = 'pending'", (job_id,))
            return _job(db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone())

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

    def recover(self, *, max_attempts: int, worker_lost_problem: dict[str, Any]) -> tuple[list[str], list[str]]:
        """At start-up: re-queue jobs left ``running`` (bounded by attempts, unless every floor is done) or fail them.

        Returns the re-queued and the failed job ids.
        """
        requeued, failed = [], []
        with self._transaction() as db:
            rows = db.execute("SELECT id, attempts, floors_done, floors_total FROM jobs WHERE status = 'running' ORDER BY seq").fetchall()
            now = utc_now()
            for row in rows:
                db.execute("UPDATE job_floors SET status = 'pending' WHERE job_id = ? AND status = 'running'", (row["id"],))
                # A job with every floor done needs no worker, only its result assembled: never failed here.
                if row["attempts"] >= max_attempts and row["floors_done"] < row["floors_total"]:
                    problem = dict(worker_lost_problem)
                    problem["detail"] = f"{problem['detail']} (the job was started {row['attempts']} times)"
                    db.execute("UPDATE jobs SET status = 'failed', finished_at = ?, error = ? WHERE id = ?", (now, _encode(problem), row["id"]))
                    db.execute("UPDATE job_floors SET status = 'cancelled' WHERE job_id = ? AND status = 'pending'", (row["id"],))
                    failed.append(row["id"])
                else:
                    db.execute("UPDATE jobs SET status = 'queued' WHERE id = ?", (row["id"],))
                    requeued.append(row["id"])
            # Floors that were running for jobs finished meanwhile (cancelled, failed) will never return.
            db.execute(
                "UPDATE job_floors SET status = 'cancelled' WHERE status = 'running' "
                "AND job_id IN (SELECT id FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled'))"
            )
        if requeued or failed:
            logger.warning("start-up recovery: re-queued %s, failed %s", requeued, failed)
        return requeued, failed
