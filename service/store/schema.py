"""The SQLite schema: its DDL and the version check every open runs.

The schema carries a version number; opening a database with a newer version than this code
knows is refused instead of guessed at. A new database records :data:`SCHEMA_VERSION`; an older
one would be migrated here (version 1 is the only one so far).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

SCHEMA_VERSION = 1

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
    """Inside a transaction after :data:`SCHEMA` ran: record the version of a new database, refuse a newer one."""
    version = db.execute("SELECT MAX(version) AS version FROM schema_version").fetchone()["version"]
    if version is None:
        db.execute("INSERT INTO schema_version (version) VALUES (?)", (SCHEMA_VERSION,))
    elif version > SCHEMA_VERSION:
        raise SchemaVersionError(f"database {path} has schema version {version}; this service knows up to {SCHEMA_VERSION}")
