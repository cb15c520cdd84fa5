"""``/v1/trajectory-jobs``: submit, poll, list and cancel trajectory jobs."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, Path, Query, Request, Response, status

from service import pictures
from service.api.auth import CallerDep
from service.api.deps import IfNoneMatch, JsonBody, RunnerDep, SettingsDep, StoreDep
from service.api.offload import offload
from service.api.responses import problems, svg_picture
from service.examples import trajectory_job_examples
from service.jobs import exports
from service.jobs import service as jobs
from service.models import Job, JobList, JobStatus, Timeline, TrajectoryJobRequest
from service.store import JobRecord

router = APIRouter(prefix="/v1/trajectory-jobs", tags=["trajectory jobs"])

JobId = Annotated[str, Path(description="The job id returned on submission.")]
_NOT_SUCCEEDED = "The job has not succeeded (still running, failed or cancelled), or was planned before rides were recorded, or its stored result no longer reads (problem+json)."
_NO_RESULT = (
    "The job has no result yet (queued or running), was cancelled, failed before one, or its stored result no longer reads (problem+json)."
)
_UNFINISHED_HEADERS = {
    "Retry-After": {"description": "Seconds to wait before polling again (while the job is unfinished).", "schema": {"type": "integer"}},
}


def _location(job: JobRecord) -> str:
    return f"/v1/trajectory-jobs/{job.id}"


def _job_response(
    job: JobRecord, retry_after_s: int, status_code: int = status.HTTP_200_OK, headers: dict[str, str] | None = None
) -> Response:
    """The job as JSON with its stored result spliced in unparsed (``response_model`` documents it)."""
    response = Response(content=jobs.job_json(job), status_code=status_code, media_type="application/json", headers=headers)
    if not job.is_finished:
        response.headers["Retry-After"] = str(retry_after_s)
    return response


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=Job,
    summary="Submit a trajectory job",
    responses={
        202: {
            "description": "Queued (or the job an Idempotency-Key already made).",
            "headers": {"Location": {"description": "The job's URL.", "schema": {"type": "string"}}, **_UNFINISHED_HEADERS},
        },
        **problems(400, 404, 413, 415, 422, 429),
    },
    dependencies=[JsonBody],
)
async def post_trajectory_job(
    request: Annotated[TrajectoryJobRequest, Body(openapi_examples=trajectory_job_examples())],
    http_request: Request,
    store: StoreDep,
    runner: RunnerDep,
    settings: SettingsDep,
    caller: CallerDep,
    idempotency_key: Annotated[
        str | None,
        Header(
            min_length=1,
            max_length=200,
            pattern=r"^\S(.*\S)?$",
            description="Retrying with the same key and body returns the same job; another body is 422. 1-200 characters, no leading or trailing space.",
        ),
    ] = None,
) -> Response:
    """Validate the request, choose the exits and queue one solve per driven floor."""
    job, _created = await offload(
        http_request,
        jobs.submit_job,
        store=store,
        runner=runner,
        request=request,
        idempotency_key=idempotency_key,
        settings=settings,
        caller_scope=caller.scope,
    )
    return _job_response(job, settings.retry_after_s, status.HTTP_202_ACCEPTED, headers={"Location": _location(job)})


@router.head("", include_in_schema=False)  # HEAD wherever GET (RFC 9110): curl -I, link checkers
@router.get("", response_model=JobList, summary="List trajectory jobs", responses=problems(422))
def list_trajectory_jobs(
    store: StoreDep,
    status_filter: Annotated[JobStatus | None, Query(alias="status", description="Only jobs with this status.")] = None,
    limit: Annotated[int, Query(ge=1, le=500, description="Page size.")] = 50,
    cursor: Annotated[str | None, Query(description="`next_cursor` of the previous page.")] = None,
) -> JobList:
    """Jobs newest first, without their results (GET a job for its result)."""
    return jobs.list_jobs(store=store, status=status_filter, limit=limit, cursor=cursor)


@router.head("/{job_id}", include_in_schema=False)
@router.get(
    "/{job_id}",
    response_model=Job,
    summary="Read a trajectory job",
    responses={
        200: {"description": "The job; `result` once it succeeded, or failed with no-trajectory.", "headers": _UNFINISHED_HEADERS},
        **problems(404, 422),
    },
)
def get_trajectory_job(job_id: JobId, store: StoreDep, settings: SettingsDep) -> Response:
    """The job's status, progress and, when finished, its result or error."""
    return _job_response(jobs.get_job(store=store, job_id=job_id), settings.retry_after_s)


@router.post(
    "/{job_id}/cancel",
    response_model=Job,
    summary="Cancel a trajectory job",
    responses={
        200: {
            "description": "Cancelled (also when it was cancelled before); floors already running finish and are discarded.",
            "headers": _UNFINISHED_HEADERS,
        },
        **problems(404, 409, 422),
    },
)
def cancel_trajectory_job(job_id: JobId, store: StoreDep, runner: RunnerDep, settings: SettingsDep) -> Response:
    """Floors not yet started are not solved; floors already running finish and are discarded."""
    return _job_response(jobs.cancel_job(store=store, runner=runner, job_id=job_id), settings.retry_after_s)


@router.get(
    "/{job_id}/timeline",
    response_model=Timeline,
    summary="A succeeded job's drives and lift rides with their times",
    responses=problems(404, 409, s409=_NOT_SUCCEEDED),
)
def get_trajectory_job_timeline(job_id: JobId, store: StoreDep) -> Timeline:
    """Every drive (lasting its floor's J*) and ride (lasting its connector's `wait_s + 2 door_s + per_level_s * levels`) in
    travel order, with start and end times from the mission's start; 409 until the job has succeeded."""
    return exports.job_timeline(store=store, job_id=job_id)


@router.get(
    "/{job_id}/vda5050-order",
    summary="A succeeded job as a VDA 5050 2.1.0 order",
    responses={
        200: {"description": "The order (VDA 5050 2.1.0 `order` message): nodes, edges with NURBS trajectories, one mapId per floor."},
        **problems(404, 409, 422, s409=_NOT_SUCCEEDED),
    },
)
def get_trajectory_job_vda5050_order(
    job_id: JobId,
    store: StoreDep,
    settings: SettingsDep,
    manufacturer: Annotated[str | None, Query(min_length=1, max_length=200, description="Header `manufacturer`; default: setting.")] = None,
    serial_number: Annotated[
        str | None, Query(min_length=1, max_length=200, description="Header `serialNumber`; default: setting.")
    ] = None,
    header_id: Annotated[int, Query(ge=0, le=2**32 - 1, description="Header `headerId`.")] = 0,
) -> dict[str, Any]:
    """The mission as one order: each floor's start, direction changes and end as nodes on the floor's map, drive edges with
    `maxSpeed` and a NURBS within 5 cm of the planned path, and each lift ride as a `liftRide` node action and an edge across maps
    (`docs/exports.md`)."""
    return exports.job_vda5050_order(
        store=store,
        job_id=job_id,
        manufacturer=manufacturer or settings.vda5050_manufacturer,
        serial_number=serial_number or settings.vda5050_serial_number,
        header_id=header_id,
    )


@router.head("/{job_id}/floors/{level}.svg", include_in_schema=False)
@router.get(
    "/{job_id}/floors/{level}.svg",
    response_class=Response,
    summary="A finished job's floor as SVG",
    responses={
        **svg_picture(
            "The floor as solved: obstacles raw and inflated, the chosen GVD path, the trajectory with the vehicle's rectangle "
            "along it, start and goal."
        ),
        **problems(404, 409, 422, s404="Unknown job, or a level it does not drive (problem+json).", s409=_NO_RESULT),
    },
)
async def get_trajectory_job_floor_svg(
    job_id: JobId,
    level: Annotated[int, Path(description="A level the job drives.", examples=[3])],
    store: StoreDep,
    request: Request,
    if_none_match: IfNoneMatch = None,
) -> Response:
    """One driven floor of a job with a result (succeeded, or failed with floors that say why), drawn as SVG."""
    return await offload(request, pictures.job_floor, store=store, job_id=job_id, level=level, if_none_match=if_none_match)


@router.head("/{job_id}/profiles.svg", include_in_schema=False)
@router.get(
    "/{job_id}/profiles.svg",
    response_class=Response,
    summary="A finished job's speed and steering profiles as SVG",
    responses={
        **svg_picture("Speed, acceleration, steering angle and steering rate against time for every driven floor, the limits dashed."),
        **problems(404, 409, 422, s409=_NO_RESULT),
    },
)
async def get_trajectory_job_profiles_svg(job_id: JobId, store: StoreDep, request: Request, if_none_match: IfNoneMatch = None) -> Response:
    """The states and controls a person checks against the vehicle's limits, drawn as SVG."""
    return await offload(request, pictures.job_profiles, store=store, job_id=job_id, if_none_match=if_none_match)
