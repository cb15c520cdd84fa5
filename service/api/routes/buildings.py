"""``/v1/buildings``: store, read, list and delete buildings."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path, Query, Request, Response, status

from planner_core import Scenario
from service import buildings, pictures
from service.api.deps import IfNoneMatch, JsonBody, StoreDep
from service.api.offload import offload
from service.api.responses import problems, svg_picture
from service.examples import building_examples
from service.models import BUILDING_ID_PATTERN, BuildingList, StoredBuilding

router = APIRouter(prefix="/v1/buildings", tags=["buildings"])

BuildingId = Annotated[str, Path(pattern=BUILDING_ID_PATTERN, description="Your id for the building.", examples=["scenario-1"])]


@router.put(
    "/{building_id}",
    response_model=StoredBuilding,
    summary="Store a building (validated, GVDs computed)",
    responses={
        200: {"description": "Replaced."},
        201: {"model": StoredBuilding, "description": "Created."},
        **problems(400, 413, 415, 422),
    },
    dependencies=[JsonBody],
)
async def put_building(
    building_id: BuildingId,
    scenario: Annotated[Scenario, Body(openapi_examples=building_examples())],
    store: StoreDep,
    request: Request,
    response: Response,
) -> StoredBuilding:
    """Validate the building (a scenario file's mission and vehicle are kept as defaults), compute every floor's GVD and store it."""
    stored, created = await offload(request, buildings.put_building, store=store, building_id=building_id, scenario=scenario)
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return stored


@router.head("/{building_id}", include_in_schema=False)  # HEAD wherever GET (RFC 9110): curl -I, link checkers
@router.get("/{building_id}", response_model=StoredBuilding, summary="Read a stored building", responses=problems(404, 422))
def get_building(building_id: BuildingId, store: StoreDep) -> StoredBuilding:
    """The building as stored."""
    return buildings.get_building(store=store, building_id=building_id)


@router.head("", include_in_schema=False)  # HEAD wherever GET (RFC 9110): curl -I, link checkers
@router.get("", response_model=BuildingList, summary="List stored buildings", responses=problems(422))
def list_buildings(
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=500, description="Page size.")] = 50,
    cursor: Annotated[str | None, Query(description="`next_cursor` of the previous page.")] = None,
) -> BuildingList:
    """Buildings in id order, without their bodies."""
    items, next_cursor = buildings.list_buildings(store=store, limit=limit, cursor=cursor)
    return BuildingList(items=items, next_cursor=next_cursor)


@router.delete("/{building_id}", status_code=status.HTTP_204_NO_CONTENT, summary="Delete a building", responses=problems(404, 422))
def delete_building(building_id: BuildingId, store: StoreDep) -> Response:
    """Remove the building; jobs already submitted keep their copy."""
    buildings.delete_building(store=store, building_id=building_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.head("/{building_id}/floors/{level}.svg", include_in_schema=False)
@router.get(
    "/{building_id}/floors/{level}.svg",
    response_class=Response,
    summary="A stored building's floor as SVG",
    responses={
        **svg_picture(
            "The floor: obstacles (raw, and inflated for the building's vehicle), outline, GVD coloured by clearance, "
            "connectors' stops and places."
        ),
        **problems(404, 422, s404="Unknown building, or a level it does not have (problem+json)."),
    },
)
async def get_building_floor_svg(
    building_id: BuildingId,
    level: Annotated[int, Path(description="The floor's level.", examples=[3])],
    store: StoreDep,
    request: Request,
    if_none_match: IfNoneMatch = None,
) -> Response:
    """The floor as the planner sees it, drawn as SVG (its GVD from the cache the building's PUT filled, or computed again
    after a restart, a few at a time like every geometry request)."""
    return await offload(request, pictures.building_floor, store=store, building_id=building_id, level=level, if_none_match=if_none_match)
