"""The SQLite connection every table module shares, and the lock that makes one server own a database.

One real database file in WAL mode, so readers (GET requests) never wait for the runner's
writes. One connection behind one re-entrant lock; writes go through short ``BEGIN IMMEDIATE``
transactions. :class:`SqliteDatabase` is the base of the table mixins (buildings, jobs).
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from service.store.schema import SCHEMA, check_schema_version


class DatabaseInUse(RuntimeError):
    """Another server process owns this database."""


@contextmanager
def owned_database(path: str | Path) -> Iterator[None]:
    """Hold a lock on the database file for a server's lifetime; refuse when another process holds it.

    Start-up recovery re-queues every ``running`` job, and a clean stop releases them: a second
    server on the same file (even one that then failed to bind its port) did both to the jobs
    the first one was running. The lock is an ``flock`` on the database file itself, so every
    path to it (a symlink, another spelling, a hard link) meets the same lock; a lock file named
    after the path let a symlink start a second server. The kernel releases it however the
    process ends, so a killed server does not block its successor. (``flock`` locks are apart from
    the POSIX record locks SQLite takes on the same file, so the two do not interfere.)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)  # an empty file is a valid new database
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as error:
            raise DatabaseInUse(f"another server process is using {path} (one server per database)") from error
        try:
            yield
        finally:
            fcntl.flock(descriptor, fcntl.LOCK_UN)
    finally:
        os.close(descriptor)


class SqliteDatabase:
    """Thread-safe access to the service database (one connection, one lock, short transactions).

    Opening creates the file and its schema if missing and refuses a newer schema
    (:class:`~service.store.schema.SchemaVersionError`).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._connection = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30.0)
        self._connection.row_factory = sqlite3.Row
        self._connection.execute("PRAGMA journal_mode=WAL")
        self._connection.execute("PRAGMA synchronous=NORMAL")
        self._connection.execute("PRAGMA foreign_keys=ON")
        with self._lock:
            self._connection.executescript(SCHEMA)
        with self._transaction() as db:
            check_schema_version(db, self.path)

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._connection.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """The connection inside one ``BEGIN IMMEDIATE`` transaction, committed on exit, rolled back on any error."""
        with self._lock:
            self._connection.execute("BEGIN IMMEDIATE")
            try:
                yield self._connection
            except BaseException:
                self._connection.execute("ROLLBACK")
                raise
            self._connection.execute("COMMIT")

    def schema_version(self) -> int:
        """The schema version recorded in the database."""
        with self._lock:
            return int(self._connection.execute("SELECT MAX(version) FROM schema_version").fetchone()[0])

    def journal_mode(self) -> str:
        """SQLite's journal mode (``wal``)."""
        with self._lock:
            return str(self._connection.execute("PRAGMA journal_mode").fetchone()[0])
