"""Trajectory jobs: submit (validated and prepared before queueing), read, list, cancel."""

from __future__ import annotations

import hashlib
import json
import uuid

from pydantic import ValidationError

from planner_core import MissionPlan, MissionResult, SolverOptions, prepare_mission
from service.buildings import request_defaults
from service.jobs.planning import stored_plan
from service.jobs.runner import JobRunner
from service.limits import check_solver_limits
from service.models import Job, JobList, JobStatus, Progress, TrajectoryJobRequest
from service.pagination import decode_seq_cursor, encode_seq_cursor
from service.problems import ProblemError
from service.settings import Settings
from service.store import IdempotencyConflict, JobRecord, QueueFull, Store, utc_ago


def request_hash(request: TrajectoryJobRequest) -> str:
    """A hash of the parsed body with its defaults filled in: key order, whitespace and a default
    given explicitly or left out do not matter (``"method": "hierarchical"``, ``"solver": {}`` are
    the same request). ``vehicle`` and ``openness`` stay as sent: left out, they are the building
    file's, which need not be the defaults."""
    return _hash(request.model_copy(update={"solver": request.solver or SolverOptions()}).model_dump(mode="json"))


def legacy_request_hash(request: TrajectoryJobRequest) -> str:
    """The hash keys were stored with before defaults were filled in: the body as sent."""
    return _hash(request.model_dump(mode="json", exclude_unset=True))


def _hash(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def submit_job(
    *,
    store: Store,
    runner: JobRunner,
    request: TrajectoryJobRequest,
    idempotency_key: str | None,
    settings: Settings,
    caller_scope: str = "",
) -> tuple[JobRecord, bool]:
    """Queue a job, or return the one an Idempotency-Key already made; returns it and whether it is new.

    Refused before any work: solver limits beyond the server's caps (422); refused at the insert: a
    full queue (429). Idempotency keys are the caller's own (``caller_scope``, from its API key)
    and expire after ``settings.idempotency_ttl_s``.
    """
    check_solver_limits(request.solver, settings)
    body_hash = request_hash(request)
    stored_key = None if idempotency_key is None else (f"{caller_scope}:{idempotency_key}" if caller_scope else idempotency_key)
    keys_created_after = utc_ago(settings.idempotency_ttl_s)
    try:
        if stored_key is not None:
            existing = store.find_idempotent_job(
                stored_key, body_hash, legacy_hashes=(legacy_request_hash(request),), keys_created_after=keys_created_after
            )
            if existing is not None:
                return existing, False
        inputs = request_defaults(store=store, source=request)
        plan, tasks = stored_plan(
            prepare_mission(
                **inputs, method=request.method, exits=request.exits, rule=request.rule, weights=request.weights, solver=request.solver
            )
        )
        job, created = store.create_job(
            job_id=str(uuid.uuid4()),
            request=request.model_dump(mode="json", exclude_unset=True),
            plan=plan,
            tasks=tasks,
            idempotency_key=stored_key,
            body_hash=body_hash,
            keys_created_after=keys_created_after,
            max_unfinished_jobs=settings.max_queued_jobs,
        )
    except IdempotencyConflict as conflict:
        detail = f"Idempotency-Key '{idempotency_key}' was already used for job {conflict.job_id} with a different body"
        raise ProblemError(
            422, "idempotency-key-reused", "Idempotency-Key reused", detail, subject=idempotency_key, job_id=conflict.job_id
        ) from conflict
    except QueueFull as full:
        raise ProblemError(
            429,
            "queue-full",
            "Too many jobs queued",
            f"{full}: retry later (setting AGV_PLANNER_MAX_QUEUED_JOBS)",
            headers={"Retry-After": str(settings.queue_full_retry_after_s)},
        ) from full
    if created:
        runner.notify()
    return job, created


def stored_plan_and_result(job: JobRecord) -> tuple[MissionPlan, MissionResult]:
    """A job's stored plan and result, read again; 409 ``stored-result-invalid`` when they no longer validate."""
    try:
        return MissionPlan.model_validate(job.plan), MissionResult.model_validate_json(job.result_text or "")
    except ValidationError as error:
        raise ProblemError(
            409,
            "stored-result-invalid",
            "Stored result unreadable",
            f"job '{job.id}': its stored plan or result no longer reads: {error.error_count()} problem(s); submit it again",
            subject=job.id,
        ) from error


def get_job(*, store: Store, job_id: str) -> JobRecord:
    """The job, or 404."""
    job = store.get_job(job_id)
    if job is None:
        raise _not_found(job_id)
    return job


def list_jobs(*, store: Store, status: JobStatus | None, limit: int, cursor: str | None) -> JobList:
    """A page of jobs newest first (without their results)."""
    before_seq = decode_seq_cursor(cursor) if cursor else None
    records = store.list_jobs(status=status, limit=limit + 1, before_seq=before_seq)
    page = records[:limit]
    next_cursor = encode_seq_cursor(page[-1].seq) if len(records) > limit else None
    return JobList(items=[job_view(record) for record in page], next_cursor=next_cursor)


def cancel_job(*, store: Store, runner: JobRunner, job_id: str) -> JobRecord:
    """Cancel a queued or running job; 409 when it already succeeded or failed."""
    job = store.request_cancel(job_id)
    if job is None:
        raise _not_found(job_id)
    if job.status in ("succeeded", "failed"):
        raise ProblemError(409, "job-finished", "Job already finished", f"job {job_id} already {job.status}", subject=job_id)
    runner.notify()
    return job


def job_view(job: JobRecord) -> Job:
    """A job as the API shows it, without its result (lists leave it out; :func:`job_json` splices it in)."""
    return Job(
        id=job.id,
        status=job.status,  # type: ignore[arg-type]
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        progress=Progress(floors_done=job.floors_done, floors_total=job.floors_total),
        error=job.error,
    )


def job_json(job: JobRecord) -> bytes:
    """The job as JSON bytes, its stored result spliced in unparsed (a result is tens of kB: GET stays cheap)."""
    head = job_view(job).model_dump_json(exclude={"result"})
    return (head[:-1] + ',"result":' + (job.result_text or "null") + "}").encode()


def _not_found(job_id: str) -> ProblemError:
    return ProblemError(404, "job-not-found", "Job not found", f"no trajectory job with id '{job_id}'", subject=job_id)
