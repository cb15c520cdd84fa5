"""What the store hands out: job, floor and building records, and the store's back-end-neutral errors.

Plain frozen dataclasses with their JSON columns decoded, so callers never see a database row;
any back-end (SQLite today) builds them with the same JSON encoding, kept here with them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any, Protocol

FINISHED_STATUSES = frozenset({"succeeded", "failed", "cancelled"})


class Row(Protocol):
    """A result row indexed by column name (``sqlite3.Row``, or another driver's equivalent)."""

    def __getitem__(self, key: str, /) -> Any: ...


def utc_now() -> str:
    """The current time as an ISO 8601 UTC timestamp."""
    return utc_ago(0.0)


def utc_ago(seconds: float) -> str:
    """The time ``seconds`` ago as an ISO 8601 UTC timestamp (ordered as strings like the times it is compared with)."""
    return (datetime.now(UTC) - timedelta(seconds=seconds)).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def encode_json(value: Any) -> str | None:
    """A JSON column's text (compact), or None for None."""
    return None if value is None else json.dumps(value, separators=(",", ":"))


def decode_json(text: str | None) -> Any:
    """A JSON column's value, or None for NULL."""
    return None if text is None else json.loads(text)


class IdempotencyConflict(Exception):
    """An Idempotency-Key was reused with a different request body."""

    def __init__(self, key: str, job_id: str) -> None:
        super().__init__(f"Idempotency-Key '{key}' was already used for job {job_id} with a different body")
        self.key = key
        self.job_id = job_id


class StoreUnavailable(RuntimeError):
    """The database cannot be reached (a PostgreSQL server restarting, say); the request may be retried."""


class QueueFull(Exception):
    """The server already holds its limit of unfinished jobs."""

    def __init__(self, unfinished: int, limit: int) -> None:
        super().__init__(f"{unfinished} jobs are queued or running, this server's limit is {limit}")
        self.unfinished = unfinished
        self.limit = limit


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
        return decode_json(self.result_text)

    @property
    def is_finished(self) -> bool:
        """Whether the job reached a final status."""
        return self.status in FINISHED_STATUSES

    @classmethod
    def from_row(cls, row: Row) -> JobRecord:
        """The record of a ``jobs`` row."""
        return cls(
            seq=row["seq"],
            id=row["id"],
            status=row["status"],
            created_at=row["created_at"],
            started_at=row["started_at"],
            finished_at=row["finished_at"],
            request=decode_json(row["request"]),
            plan=decode_json(row["plan"]),
            floors_total=row["floors_total"],
            floors_done=row["floors_done"],
            attempts=row["attempts"],
            is_cancel_requested=bool(row["cancel_requested"]),
            error=decode_json(row["error"]),
            result_text=row["result"],
        )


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

    @classmethod
    def from_row(cls, row: Row) -> BuildingRecord:
        """The record of a ``buildings`` row."""
        return cls(row["id"], decode_json(row["body"]), row["content_hash"], row["created_at"], row["updated_at"])
