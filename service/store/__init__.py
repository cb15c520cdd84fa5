"""The service's durable state: stored buildings and trajectory jobs with their floors and idempotency keys.

:class:`Store` is the interface the rest of the service uses; :class:`SqliteStore` is its
SQLite back-end, assembled from one mixin per table group over a shared connection
(:mod:`.database`), with the DDL and version check in :mod:`.schema` and the records it hands
out in :mod:`.records`.
"""

from __future__ import annotations

from service.store.base import Store
from service.store.buildings import SqliteBuildings
from service.store.database import DatabaseInUse, owned_database
from service.store.jobs import SqliteJobs
from service.store.records import FINISHED_STATUSES, BuildingRecord, FloorClaim, IdempotencyConflict, JobRecord, QueueFull, utc_ago, utc_now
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
    "owned_database",
    "utc_ago",
    "utc_now",
]


class SqliteStore(SqliteBuildings, SqliteJobs):
    """The service database in one SQLite file (WAL): buildings and jobs, one connection, short transactions."""
