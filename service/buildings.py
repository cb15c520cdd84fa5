"""Stored buildings: validate, compute their GVDs, keep them in the store; resolve a request's building."""

from __future__ import annotations

import hashlib
import json
from typing import Any

from pydantic import ValidationError

from planner_core import InvalidMissionError, Scenario, check_mission_poses, prepare_building_gvds
from service.models import BUILDING_ID_PATTERN, BuildingSource, StoredBuilding
from service.pagination import decode_cursor, encode_cursor
from service.problems import ProblemError, validation_detail, validation_errors
from service.store import BuildingRecord, Store


def content_hash(scenario: Scenario) -> str:
    """A hash of the stored body, to tell replaced buildings apart."""
    payload = scenario.model_dump(mode="json", exclude_none=True)
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def prepare_gvds(scenario: Scenario) -> None:
    """Compute and cache every floor's GVD (raises the planner's errors for a building it refuses)."""
    prepare_building_gvds(scenario.building(), scenario.vehicle)


def check_default_mission(scenario: Scenario) -> None:
    """Refuse a default mission that no vehicle can start: a level the building lacks, a pose off
    its floor or inside an obstacle. Every request relying on it would fail, naming a field the
    client never sent. What depends on the vehicle (room from the walls by its half-diagonal, its
    steering limit) is left to the requests, which may send a vehicle of their own.
    """
    mission = scenario.mission
    if mission is None:
        return
    try:
        check_mission_poses(scenario.building(), mission)
    except InvalidMissionError as error:
        raise InvalidMissionError(f"the building's default mission: {error}", subject=f"mission.{error.subject}") from error


def put_building(*, store: Store, building_id: str, scenario: Scenario) -> tuple[StoredBuilding, bool]:
    """Validate and store a building; returns it and whether it was new."""
    prepare_gvds(scenario)
    check_default_mission(scenario)
    record, created = store.put_building(building_id, scenario.model_dump(mode="json", exclude_none=True), content_hash(scenario))
    return stored_view(record, with_body=True), created


def get_building(*, store: Store, building_id: str) -> StoredBuilding:
    """The stored building, or 404."""
    return stored_view(_record_or_404(store, building_id), with_body=True)


def list_buildings(*, store: Store, limit: int, cursor: str | None) -> tuple[list[StoredBuilding], str | None]:
    """A page of buildings and the cursor of the next one."""
    after_id = decode_cursor(cursor, BUILDING_ID_PATTERN) if cursor else None
    records = store.list_buildings(limit=limit + 1, after_id=after_id)
    page = records[:limit]
    next_cursor = encode_cursor(page[-1].id) if len(records) > limit else None
    return [stored_view(record, with_body=False) for record in page], next_cursor


def delete_building(*, store: Store, building_id: str) -> None:
    """Remove a building, or 404."""
    if not store.delete_building(building_id):
        raise _not_found(building_id)


def resolve_building(*, store: Store, source: BuildingSource) -> Scenario:
    """The request's inline building, or the stored one it names (404 when unknown)."""
    if source.building is not None:
        return source.building
    return stored_scenario(store=store, building_id=source.building_id or "")[1]


def stored_scenario(*, store: Store, building_id: str) -> tuple[BuildingRecord, Scenario]:
    """A stored building's record and its scenario (404 when unknown, 422 when it fails today's validation)."""
    record = _record_or_404(store, building_id)
    try:
        return record, Scenario.model_validate(record.body)
    except ValidationError as error:
        # Stored under older validation rules: say which building, and how to repair it.
        entries = validation_errors(error.errors(include_url=False), ("stored", record.id))
        raise ProblemError(
            422,
            "stored-building-invalid",
            "Stored building fails validation",
            f"building '{record.id}' was stored under older validation rules and fails the current ones: "
            f"{validation_detail(entries)}; store it again with PUT /v1/buildings/{record.id}",
            subject=record.id,
            errors=entries,
        ) from error


def stored_view(record: BuildingRecord, *, with_body: bool) -> StoredBuilding:
    """A stored building as the API shows it."""
    floors = record.body.get("floors", [])
    return StoredBuilding(
        id=record.id,
        name=record.body.get("name", "building"),
        levels=sorted(floor["level"] for floor in floors),
        content_hash=record.content_hash,
        created_at=record.created_at,
        updated_at=record.updated_at,
        building=record.body if with_body else None,
    )


def _record_or_404(store: Store, building_id: str) -> BuildingRecord:
    record = store.get_building(building_id)
    if record is None:
        raise _not_found(building_id)
    return record


def _not_found(building_id: str) -> ProblemError:
    return ProblemError(404, "building-not-found", "Building not found", f"no building with id '{building_id}'", subject=building_id)


def missing_mission() -> ProblemError:
    """422 when neither the request nor the building file carries a mission."""
    return ProblemError(
        422,
        "validation-error",
        "Request validation failed",
        "body.mission: field required (the building file has no default mission)",
        errors=[{"location": "body.mission", "loc": ["body", "mission"], "message": "Field required", "type": "missing"}],
    )


def request_defaults(*, store: Store, source: BuildingSource) -> dict[str, Any]:
    """The building, mission, vehicle and openness of a request, with the building file's defaults filled in."""
    scenario = resolve_building(store=store, source=source)
    mission = source.mission or scenario.mission
    if mission is None:
        raise missing_mission()
    return {
        "building": scenario.building(),
        "mission": mission,
        "vehicle": source.vehicle or scenario.vehicle,
        "openness": source.openness or scenario.openness,
    }
