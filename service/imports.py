"""Building imports: run an importer on uploaded source files, validate its document, store it when asked."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import ValidationError

from planner_core import ImportedBuilding, LiftStop, Scenario, import_open_rmf, import_ros_maps
from service.buildings import put_building
from service.models import BuildingImport
from service.problems import ProblemError, validation_detail, validation_errors
from service.store import Store

ImportFormat = Literal["open-rmf", "ros-maps"]


def open_rmf_document(body: bytes, *, lift_stop: LiftStop) -> ImportedBuilding:
    """An Open-RMF ``.building.yaml`` sent as the request body."""
    return import_open_rmf(body, file_name="body", lift_stop=lift_stop)


def ros_maps_document(manifest: bytes, manifest_name: str, files: dict[str, bytes]) -> ImportedBuilding:
    """A ``ros-maps/1`` manifest and its maps' files, by the names the manifest gives them."""

    def read_file(relative_path: str) -> bytes:
        name = relative_path.replace("\\", "/")
        for candidate in (name, name.rsplit("/", 1)[-1]):
            if candidate in files:
                return files[candidate]
        raise FileNotFoundError(relative_path)

    return import_ros_maps(manifest, read_file, manifest_name=manifest_name)


def finish_import(imported: ImportedBuilding, *, store: Store, building_id: str | None) -> tuple[BuildingImport, bool]:
    """Validate the imported document as a building and store it under ``building_id`` (as PUT would); whether it was new."""
    try:
        scenario = Scenario.model_validate(imported.document)
    except ValidationError as error:
        entries = validation_errors(error.errors(include_url=False), ("building",))
        raise ProblemError(
            422,
            "invalid-map",
            "Map cannot be imported",
            f"the imported building fails validation: {validation_detail(entries[:20])}",
            errors=entries[:100],
        ) from error
    created = False
    stored = None
    if building_id is not None:
        stored, created = put_building(store=store, building_id=building_id, scenario=scenario)
        stored = stored.model_copy(update={"building": None})
    body: dict[str, Any] = scenario.model_dump(mode="json", exclude_none=True)
    return BuildingImport(building=body, warnings=imported.warnings, stored=stored), created
