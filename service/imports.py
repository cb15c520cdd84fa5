"""Building imports: run an importer on uploaded source files, validate its document, store it when asked."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from planner_core import ImportedBuilding, LiftStop, Scenario, import_open_rmf, import_ros_maps
from service.buildings import put_building
from service.models import BuildingImport
from service.problems import ProblemError, validation_detail, validation_errors
from service.store import Store


def open_rmf_document(body: bytes, *, lift_stop: LiftStop) -> ImportedBuilding:
    """An Open-RMF ``.building.yaml`` sent as the request body."""
    return import_open_rmf(body, file_name="body", lift_stop=lift_stop)


class UploadedFiles:
    """Uploaded parts by file name, read by the paths a manifest and its map YAMLs give.

    A part is found by the full path, else by its last component (curl sends ``-F files=@maps/depot.pgm``
    as ``depot.pgm``); one part that two different paths would both take is refused, not guessed.
    """

    def __init__(self, files: dict[str, bytes]) -> None:
        self.files = files
        self.taken_by: dict[str, str] = {}  # part name -> the path that read it

    def read(self, relative_path: str) -> bytes:
        path = relative_path.replace("\\", "/")
        part = path if path in self.files else path.rsplit("/", 1)[-1]
        if part not in self.files:
            raise FileNotFoundError(relative_path)
        other = self.taken_by.setdefault(part, path)
        if other != path:
            raise FileNotFoundError(
                f"{relative_path}: the one part '{part}' would serve both it and {other}; name the parts by their full paths"
            )
        return self.files[part]


def ros_maps_document(manifest: bytes, manifest_name: str, files: dict[str, bytes]) -> ImportedBuilding:
    """A ``ros-maps/1`` manifest and its maps' files (see :class:`UploadedFiles`)."""
    return import_ros_maps(manifest, UploadedFiles(files).read, manifest_name=manifest_name)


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
