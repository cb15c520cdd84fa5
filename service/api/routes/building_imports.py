"""``/v1/building-imports``: Open-RMF building maps and ROS map_server grids in, ``agv-building/1`` out."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response, status
from starlette.datastructures import UploadFile

from planner_core import LiftStop
from service.api.deps import StoreDep
from service.api.offload import offload
from service.api.responses import problems
from service.imports import finish_import, open_rmf_document, ros_maps_document
from service.models import BUILDING_ID_PATTERN, BuildingImport
from service.problems import ProblemError, field_problem, unsupported_media_type

router = APIRouter(prefix="/v1/building-imports", tags=["buildings"])

_YAML_TYPES = ("application/yaml", "application/x-yaml", "text/yaml", "text/x-yaml", "text/plain")
_OPEN_RMF_EXAMPLE = """levels:
  L1:
    elevation: 0
    vertices:
      - [0, 0, 0, "dock"]
      - [200, 0, 0, ""]
      - [200, 200, 0, ""]
      - [0, 200, 0, ""]
      - [100, 100, 0, "centre"]
    measurements:
      - [0, 1, {distance: [3, 10.0]}]
    floors:
      - {vertices: [0, 1, 2, 3]}
    walls:
      - [1, 2, {}]
name: demo
"""
_REQUEST_BODY = {
    "required": True,
    "description": "`format=open-rmf`: the `.building.yaml` itself as the body (`Content-Type: application/yaml`). "
    "`format=ros-maps`: `multipart/form-data` with the `ros-maps/1` manifest as the part `manifest`, then each map's "
    "YAML and image as `files` parts, named as the manifest and the map YAMLs name them.",
    "content": {
        "application/yaml": {"schema": {"type": "string"}, "example": _OPEN_RMF_EXAMPLE},
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "required": ["manifest", "files"],
                "properties": {
                    "manifest": {"type": "string", "format": "binary", "description": "The ros-maps/1 manifest (YAML or JSON)."},
                    "files": {
                        "type": "array",
                        "items": {"type": "string", "format": "binary"},
                        "description": "Each map's YAML and its PGM or PNG image.",
                    },
                },
            }
        },
    },
}


@router.post(
    "",
    response_model=BuildingImport,
    summary="Import an Open-RMF building map or ROS occupancy-grid maps",
    responses={
        200: {"description": "The imported building (and, with `building_id`, replaced in the store)."},
        201: {"model": BuildingImport, "description": "Imported and stored under a new `building_id`."},
        **problems(400, 413, 415, 422),
    },
    openapi_extra={"requestBody": _REQUEST_BODY},
)
async def post_building_import(
    request: Request,
    store: StoreDep,
    response: Response,
    source_format: Annotated[Literal["open-rmf", "ros-maps"], Query(alias="format", description="The source format.")],
    building_id: Annotated[
        str | None,
        Query(pattern=BUILDING_ID_PATTERN, description="Also store the building under this id, as `PUT /v1/buildings/{id}` would."),
    ] = None,
    lift_stop: Annotated[
        LiftStop, Query(description="open-rmf: lift stops in front of each door facing the cabin (`door`), or inside the cabin (`cabin`).")
    ] = "door",
) -> BuildingImport:
    """Read the source, convert it to `agv-building/1` (coordinates as the source's own tools give them), validate it and,
    with `building_id`, store it. Nothing is stored when any part is refused."""
    media_type = (request.headers.get("content-type") or "").split(";")[0].strip().lower()
    # The import and the GVDs take CPU seconds on real maps: in a worker thread, a few at a time (service.api.offload).
    if source_format == "open-rmf":
        _require_media_type(media_type, _YAML_TYPES, "an Open-RMF map is sent as the body with Content-Type application/yaml")
        body = await request.body()
        imported = await offload(request, open_rmf_document, body, lift_stop=lift_stop)
    else:
        _require_media_type(
            media_type, ("multipart/form-data",), "ROS maps are sent as multipart/form-data (a manifest part and files parts)"
        )
        manifest_name, manifest, files = await _ros_parts(request)
        imported = await offload(request, ros_maps_document, manifest, manifest_name, files)
    result, created = await offload(request, finish_import, imported, store=store, building_id=building_id)
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return result


def _require_media_type(media_type: str, accepted: tuple[str, ...], message: str) -> None:
    if media_type not in accepted:
        raise unsupported_media_type(f"{message} (Content-Type was '{media_type or 'none'}')")


def _part_problem(part: str, message: str, error_type: str) -> ProblemError:
    return field_problem(422, "validation-error", "Request validation failed", ("body", part), message, error_type)


async def _ros_parts(request: Request) -> tuple[str, bytes, dict[str, bytes]]:
    """The manifest's name and bytes, and every file part's bytes by its file name."""
    async with request.form() as form:
        manifest = form.get("manifest")
        if manifest is None:
            raise _part_problem("manifest", "the ros-maps/1 manifest part is missing", "missing")
        if isinstance(manifest, UploadFile):
            manifest_name, manifest_bytes = manifest.filename or "manifest", await manifest.read()
        else:
            manifest_name, manifest_bytes = "manifest", manifest.encode()
        files: dict[str, bytes] = {}
        for part in form.getlist("files"):
            if not isinstance(part, UploadFile) or not part.filename:
                continue
            if part.filename in files:
                raise _part_problem("files", f"two parts are named '{part.filename}'", "value_error")
            files[part.filename] = await part.read()
    return manifest_name, manifest_bytes, files
