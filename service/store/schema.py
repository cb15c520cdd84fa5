"""The SQLite schema: its DDL and the version check every open runs.

The schema carries a version number; opening a database with a newer version than this code
knows is refused instead of guessed at. :data:`SCHEMA` is version 1; :data:`MIGRATIONS` take a
database from each version to the next, in order, when it is opened (a new one goes through all).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

# Version 2: each floor counts the worker deaths it was charged (``worker_losses``), apart from its
# claims (``attempts``): a server's crash re-queues its floors uncharged.
MIGRATIONS = {2: "ALTER TABLE job_floors ADD COLUMN worker_losses INTEGER NOT NULL DEFAULT 0"}
SCHEMA_VERSION = max(MIGRATIONS)

SCHEMA = """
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


class SchemaVersionError(RuntimeError):
    """The database was written by a newer version of the service."""


def check_schema_version(db: sqlite3.Connection, path: Path) -> None:
    """Inside a transaction after :data:`SCHEMA` ran: migrate an older database (a new one is version 1), refuse a newer one."""
    version = db.execute("SELECT MAX(version) AS version FROM schema_version").fetchone()["version"]
    if version is None:
        version = 1
        db.execute("INSERT INTO schema_version (version) VALUES (1)")
    if version > SCHEMA_VERSION:
        raise SchemaVersionError(f"database {path} has schema version {version}; this service knows up to {SCHEMA_VERSION}")
    for step in range(version + 1, SCHEMA_VERSION + 1):
        db.execute(MIGRATIONS[step])
        db.execute("INSERT INTO schema_version (version) VALUES (?)", (step,))
