"""The service's durable state: stored buildings and trajectory jobs with their floors and idempotency keys.

:class:`Store` is the interface the rest of the service uses, with two back-ends chosen by the
database setting (:func:`open_store`): :class:`SqliteStore`, one server's file (the embedded
default), assembled from one mixin per table group over a shared connection (:mod:`.database`),
with the DDL and version check in :mod:`.schema`; and :class:`~.postgres.PostgresStore`, one
database shared by several servers, floors under leases. The records both hand out are in
:mod:`.records`.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from service.store.base import Store
from service.store.database import DatabaseInUse, owned_database
from service.store.jobs import SqliteJobs
from service.store.records import (
    FINISHED_STATUSES,
    BuildingRecord,
    FloorClaim,
    IdempotencyConflict,
    JobRecord,
    QueueFull,
    StoreUnavailable,
    utc_ago,
    utc_now,
)
from service.store.schema import SCHEMA_VERSION, SchemaVersionError

__all__ = [
    "FINISHED_STATUSES",
    "SCHEMA_VERSION",
    "BuildingRecord",
    "DatabaseInUse",
    "FloorClaim",
    "IdempotencyConflict",
    "QueueFull",
    "JobRecord",
    "SchemaVersionError",
    "SqliteStore",
    "Store",
    "StoreUnavailable",
    "is_postgres_url",
    "open_store",
    "owned_database",
    "utc_ago",
    "utc_now",
]


class SqliteStore(SqliteJobs):
    """The service database in one SQLite file (WAL): buildings and jobs, one connection, short transactions."""


def is_postgres_url(database: str | Path) -> bool:
    """Whether the database setting names a PostgreSQL server (``postgresql://...``) rather than a SQLite file."""
    return str(database).startswith(("postgresql://", "postgres://"))


@contextmanager
def open_store(database: str | Path, *, lease_s: float = 30.0) -> Iterator[Store]:
    """The store a server uses for its lifetime: PostgreSQL for a ``postgresql://`` URL (shared, floors under leases
    of this server's own id), else the SQLite file, owned by this one server (:func:`owned_database`)."""
    if is_postgres_url(database):
        from service.store.postgres import PostgresStore  # psycopg is needed only here

        store = PostgresStore(str(database), owner=f"server-{uuid.uuid4()}", lease_s=lease_s)
        try:
            yield store
        finally:
            store.close()
        return
    with owned_database(database):
        sqlite = SqliteStore(database)
        try:
            yield sqlite
        finally:
            sqlite.close()
