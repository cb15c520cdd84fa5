"""SVG pictures of stored buildings, finished jobs and exit selections, with ETags.

Each picture's ETag is known before it is drawn (a stored building's content hash and level, or a
finished job's id, finish time and level, with the drawing's version), so a revalidation that
matches answers ``304`` without rendering. The routes hand these functions to a worker thread
through the app's geometry limiter (:mod:`service.api.offload`): off the event loop, a few at a time.
"""

from __future__ import annotations

from collections.abc import Callable

from fastapi import Response

from planner_core import (
    PICTURE_VERSION,
    SVG_MEDIA_TYPE,
    ExitSelection,
    MissionPlan,
    MissionResult,
    building_floor_picture,
    floor_svg,
    job_floor_picture,
    pareto_svg,
    profiles_svg,
)
from service.buildings import stored_scenario
from service.jobs.service import get_job, stored_plan_and_result
from service.problems import ProblemError
from service.store import JobRecord, Store

# Pictures may be stored and shown again, but are checked with the server first (the ETag makes that a 304).
CACHE_CONTROL = "no-cache"


def svg_response(svg: bytes, etag: str | None = None) -> Response:
    """An ``image/svg+xml`` response, with its ETag when it has one."""
    headers = {"Cache-Control": CACHE_CONTROL, **({"ETag": etag} if etag else {})}
    return Response(content=svg, media_type=SVG_MEDIA_TYPE, headers=headers)


def _cached_or_drawn(etag: str, if_none_match: str | None, draw: Callable[[], bytes]) -> Response:
    """304 when the client holds this ETag (RFC 9110 weak comparison), else the picture ``draw`` makes."""
    if if_none_match is not None and _matches(if_none_match, etag):
        return Response(status_code=304, headers={"ETag": etag, "Cache-Control": CACHE_CONTROL})
    return svg_response(draw(), etag)


def _matches(if_none_match: str, etag: str) -> bool:
    tags = {tag.strip().removeprefix("W/") for tag in if_none_match.split(",")}
    return "*" in tags or etag in tags


def _level_not_found(level: int, what: str, levels: list[int]) -> ProblemError:
    return ProblemError(
        404,
        "level-not-found",
        "Level not found",
        f"{what} has no level {level}; its levels are {', '.join(str(value) for value in levels)}",
        subject=str(level),
    )


def building_floor(*, store: Store, building_id: str, level: int, if_none_match: str | None) -> Response:
    """A stored building's floor: obstacles raw and inflated for the building's vehicle, outline, GVD, stops and places."""
    record, scenario = stored_scenario(store=store, building_id=building_id)
    building = scenario.building()
    if level not in building.levels():
        raise _level_not_found(level, f"building '{building_id}'", building.levels())
    etag = f'"{PICTURE_VERSION}-{record.content_hash[:32]}-{level}"'
    return _cached_or_drawn(etag, if_none_match, lambda: floor_svg(building_floor_picture(building, level, scenario.vehicle)))


def _finished_job(store: Store, job_id: str) -> tuple[JobRecord, MissionPlan, MissionResult]:
    """The job with its plan and result; 409 while it has no result (queued, running, cancelled, or failed before one)."""
    job = get_job(store=store, job_id=job_id)
    if job.result_text is None:
        raise ProblemError(
            409,
            "job-not-finished",
            "Job has no result",
            f"job '{job_id}' is {job.status} and has no result to draw: pictures need a finished job's floors",
            subject=job_id,
        )
    plan, result = stored_plan_and_result(job)
    return job, plan, result


def _job_etag(job: JobRecord, picture: str) -> str:
    return f'"{PICTURE_VERSION}-{job.id}-{job.finished_at}-{picture}"'


def job_floor(*, store: Store, job_id: str, level: int, if_none_match: str | None) -> Response:
    """A finished job's floor as it was solved: obstacles, the chosen GVD path, the trajectory with the
    vehicle's rectangle along it, start and goal."""
    job, plan, result = _finished_job(store, job_id)
    task = next((task for task in plan.floor_tasks if task.level == level), None)
    if task is None:
        raise _level_not_found(level, f"job '{job_id}'", [task.level for task in plan.floor_tasks])
    floor = next((floor for floor in result.floors if floor.level == level), None)

    def draw() -> bytes:
        outcome = "" if floor is None else f": {floor.status}" + (f", J* = {floor.j_star:.2f} s" if floor.j_star is not None else "")
        return floor_svg(job_floor_picture(task, floor, title=f"job {job_id[:8]}, level {level}{outcome}"))

    return _cached_or_drawn(_job_etag(job, f"floor-{level}"), if_none_match, draw)


def job_profiles(*, store: Store, job_id: str, if_none_match: str | None) -> Response:
    """A finished job's speed, acceleration, steering angle and rate against time, with the vehicle's limits."""
    job, _, result = _finished_job(store, job_id)
    if not any(floor.trajectory is not None for floor in result.floors):
        raise ProblemError(409, "no-trajectory", "No trajectory", f"job '{job_id}': no floor has a trajectory to draw", subject=job_id)
    return _cached_or_drawn(_job_etag(job, "profiles"), if_none_match, lambda: profiles_svg(result, title=f"job {job_id[:8]}"))


def selection_plot(selection: ExitSelection) -> Response:
    """An exit selection's Pareto plot (its answer to ``Accept: image/svg+xml``)."""
    return svg_response(pareto_svg(selection))


def prefers_svg(accept: str | None) -> bool:
    """Whether an ``Accept`` header ranks ``image/svg+xml`` above JSON (q-values; ties and absence keep JSON)."""
    if not accept:
        return False
    quality: dict[str, float] = {}
    for entry in accept.split(","):
        media, *parameters = (part.strip() for part in entry.split(";"))
        q = 1.0
        for parameter in parameters:
            name, _, value = parameter.partition("=")
            if name.strip().lower() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        quality[media.lower()] = max(q, quality.get(media.lower(), 0.0))

    def rank(media: str) -> float:
        kind = media.split("/")[0]
        return quality.get(media, quality.get(f"{kind}/*", quality.get("*/*", 0.0)))

    return rank(SVG_MEDIA_TYPE) > rank("application/json")
