"""Pictures of floors, plans and profiles (SVG for the service, primitives shared with the benchmark's PNGs)."""

from planner_core.pictures.svg import (
    PICTURE_VERSION,
    SVG_MEDIA_TYPE,
    FloorPicture,
    Marker,
    building_floor_picture,
    floor_svg,
    job_floor_picture,
    pareto_svg,
    profiles_svg,
)

__all__ = [
    "PICTURE_VERSION",
    "SVG_MEDIA_TYPE",
    "FloorPicture",
    "Marker",
    "building_floor_picture",
    "floor_svg",
    "job_floor_picture",
    "pareto_svg",
    "profiles_svg",
]
