"""What only the SQLite store does: claims without leases (one server owns the file), shutdown and start-up recovery.

The rows both stores write alike are :class:`~service.store.rows.SharedRows`. Every state a
restart must see lives in the file: a job's request, its prepared plan, each floor's task and
result, attempts, worker losses and cancellation.
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager

from service.store.database import SqliteDatabase
from service.store.records import FloorClaim, decode_json, utc_now
from service.store.rows import SharedRows

logger = logging.getLogger(__name__)


class SqliteJobs(SharedRows, SqliteDatabase):
    """The store on one SQLite file: the shared rows, and the claims and recovery of its one server."""

    @contextmanager
    def _reading(self) -> Iterator[sqlite3.Connection]:
        """The connection, under its lock, outside a transaction (reads never take the write lock)."""
        with self._lock:
            yield self._connection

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

    def renew_leases(self) -> int:
        """Nothing to renew: one server owns a SQLite database (its lock), so its claims need no lease."""
        return 0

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
