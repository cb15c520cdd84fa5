"""What a finished job hands on: its timeline and its VDA 5050 order."""

from __future__ import annotations

from typing import Any

from planner_core import MissionPlan, MissionResult, NoTimelineError, mission_timeline, vda5050_order
from service.jobs.service import get_job, stored_plan_and_result
from service.models import Timeline
from service.problems import ProblemError
from service.store import Store


def _finished_result(store: Store, job_id: str) -> tuple[MissionResult, MissionPlan]:
    """The job's result and its stored plan; 409 unless it succeeded (a failed job's floors are not all driveable)."""
    job = get_job(store=store, job_id=job_id)
    if job.status != "succeeded" or job.result_text is None:
        raise ProblemError(
            409,
            "job-not-succeeded",
            "Job has not succeeded",
            f"job '{job_id}' is {job.status}: a timeline or an order needs every floor's trajectory",
            subject=job_id,
        )
    plan, result = stored_plan_and_result(job)
    return result, plan


def job_timeline(*, store: Store, job_id: str) -> Timeline:
    """Every drive and ride of a succeeded job with start and end times."""
    result, _ = _finished_result(store, job_id)
    try:
        events = mission_timeline(result)
    except NoTimelineError as error:
        raise ProblemError(409, "no-timeline", "No timeline", str(error), subject=job_id) from error
    return Timeline(job_id=job_id, mission_time_s=events[-1].end_s if events else 0.0, events=events)


def job_vda5050_order(*, store: Store, job_id: str, manufacturer: str, serial_number: str, header_id: int) -> dict[str, Any]:
    """A succeeded job as a VDA 5050 2.1.0 order, one map per floor (its name, else ``level-N``)."""
    result, plan = _finished_result(store, job_id)
    names = plan.floor_names
    map_ids = names if len(names) == len(result.floors) else None
    try:
        return vda5050_order(
            result, order_id=job_id, manufacturer=manufacturer, serial_number=serial_number, map_ids=map_ids, header_id=header_id
        )
    except ValueError as error:
        raise ProblemError(409, "no-order", "No order", f"job '{job_id}': {error}", subject=job_id) from error
