"""OpenAPI response documentation shared by the routers."""

from __future__ import annotations

from typing import Any

from service.models import ProblemDetails
from service.problems import problem

_PROBLEM_SCHEMA = {"$ref": "#/components/schemas/ProblemDetails"}
# One realistic problem per status, shown in /docs beside each response (one shared example showed
# the 422's type under the 400).
_EXAMPLES = {
    400: problem(
        400,
        "malformed-body",
        "Malformed request body",
        "body: Expecting ',' delimiter: line 1 column 15 (char 14); send JSON text in UTF-8",
    ),
    404: problem(404, "building-not-found", "Building not found", "no building with id 'scenario-9'", subject="scenario-9"),
    409: problem(
        409,
        "job-finished",
        "Job already finished",
        "job 3f6c2a4e-5b1d-4c8e-9a27-0d5e8b1f4c21 already succeeded",
        subject="3f6c2a4e-5b1d-4c8e-9a27-0d5e8b1f4c21",
    ),
    413: problem(
        413, "too-large", "Too large", "body: larger than the server's limit of 16777216 bytes (setting AGV_PLANNER_MAX_BODY_BYTES)"
    ),
    415: problem(
        415, "unsupported-media-type", "Unsupported media type", "the body must be sent as application/json (Content-Type was 'text/plain')"
    ),
    422: problem(
        422,
        "validation-error",
        "Request validation failed",
        "body.mission.goal.x: Input should be less than or equal to 10000000000",
        errors=[
            {
                "location": "body.mission.goal.x",
                "loc": ["body", "mission", "goal", "x"],
                "message": "Input should be less than or equal to 10000000000",
                "type": "less_than_equal",
            }
        ],
    ),
    429: problem(
        429,
        "queue-full",
        "Too many jobs queued",
        "100 jobs are queued or running, this server's limit is 100: retry later (setting AGV_PLANNER_MAX_QUEUED_JOBS)",
    ),
    503: problem(503, "executor-unavailable", "Executor unavailable", "the Dask scheduler at tcp://scheduler:8786 does not answer"),
}


def problems(*statuses: int, **overrides: str) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries documenting problem+json answers; ``s409="..."`` replaces the description of 409."""
    descriptions = {
        400: "The body is not decodable JSON (a syntax error, not UTF-8, nested too deep, a number too long) (problem+json).",
        404: "Unknown id (problem+json).",
        409: "The job already succeeded or failed (problem+json).",
        413: "The body is larger than the server's limit, `AGV_PLANNER_MAX_BODY_BYTES` (16 MiB by default); not parsed (problem+json).",
        401: "The server has API keys and the request sent none of them: send `Authorization: Bearer KEY` (problem+json).",
        415: "The body is not declared JSON: send `Content-Type: application/json` (problem+json).",
        422: "Invalid input: each field with its location, the planner's refusal naming the object, or a `solver` limit beyond the "
        "server's caps (`limit-exceeded`) (problem+json).",
        429: "The server holds its limit of unfinished jobs (`AGV_PLANNER_MAX_QUEUED_JOBS`): retry after `Retry-After` seconds "
        "(problem+json).",
        503: "The executor is unavailable (problem+json).",
    }
    descriptions.update({int(key[1:]): text for key, text in overrides.items()})
    return {
        status: {
            "model": ProblemDetails,
            "description": descriptions.get(status, "Problem (problem+json)."),
            "content": {
                "application/problem+json": {"schema": _PROBLEM_SCHEMA, **({"example": _EXAMPLES[status]} if status in _EXAMPLES else {})}
            },
        }
        for status in statuses
    }


def svg_picture(description: str) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries of an SVG picture: 200 as ``image/svg+xml`` with its ETag, 304 on a matching ``If-None-Match``."""
    etag = {"ETag": {"description": "The picture's version; send it back as `If-None-Match` for a 304.", "schema": {"type": "string"}}}
    return {
        200: {"description": description, "content": {"image/svg+xml": {"schema": {"type": "string"}}}, "headers": etag},
        304: {"description": "Not modified: the `If-None-Match` ETag is current.", "headers": etag},
    }
