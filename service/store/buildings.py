"""Building rows of the SQLite store: put (insert or replace), get, list by id, delete."""

from __future__ import annotations

from typing import Any

from service.store.database import SqliteDatabase
from service.store.records import BuildingRecord, encode_json, utc_now


class SqliteBuildings(SqliteDatabase):
    """The ``buildings`` table; a replaced building keeps its ``created_at``."""

    def put_building(self, building_id: str, body: dict[str, Any], content_hash: str) -> tuple[BuildingRecord, bool]:
        """Store or replace a building; returns the record and whether it was new."""
        now = utc_now()
        with self._transaction() as db:
            existing = db.execute("SELECT created_at FROM buildings WHERE id = ?", (building_id,)).fetchone()
            created_at = existing["created_at"] if existing else now
            db.execute(
                "INSERT INTO buildings (id, body, content_hash, created_at, updated_at) VALUES (?, ?, ?, ?, ?) "
                "ON CONFLICT (id) DO UPDATE SET body = excluded.body, content_hash = excluded.content_hash, updated_at = excluded.updated_at",
                (building_id, encode_json(body), content_hash, created_at, now),
            )
        return BuildingRecord(building_id, body, content_hash, created_at, now), existing is None

    def get_building(self, building_id: str) -> BuildingRecord | None:
        """The stored building, or None."""
        with self._lock:
            row = self._connection.execute("SELECT * FROM buildings WHERE id = ?", (building_id,)).fetchone()
        return None if row is None else BuildingRecord.from_row(row)

    def list_buildings(self, *, limit: int, after_id: str | None = None) -> list[BuildingRecord]:
        """Buildings in id order, starting after ``after_id``."""
        with self._lock:
            rows = self._connection.execute("SELECT * FROM buildings WHERE id > ? ORDER BY id LIMIT ?", (after_id or "", limit)).fetchall()
        return [BuildingRecord.from_row(row) for row in rows]

    def delete_building(self, building_id: str) -> bool:
        """Remove a building; whether it existed."""
        with self._transaction() as db:
            return db.execute("DELETE FROM buildings WHERE id = ?", (building_id,)).rowcount > 0
