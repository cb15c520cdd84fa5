"""OpenAPI response documentation shared by the routers."""

from __future__ import annotations

from typing import Any

from service.models import ProblemDetails

_PROBLEM_CONTENT = {"application/problem+json": {"schema": {"$ref": "#/components/schemas/ProblemDetails"}}}


def problems(*statuses: int, **overrides: str) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries documenting problem+json answers; ``s409="..."`` replaces the description of 409."""
    descriptions = {
        400: "The body is not decodable JSON (a syntax error, not UTF-8, nested too deep, a number too long) (problem+json).",
        404: "Unknown id (problem+json).",
        409: "The job already succeeded or failed (problem+json).",
        413: "The body is larger than the server's limit, `AGV_PLANNER_MAX_BODY_BYTES` (16 MiB by default); not parsed (problem+json).",
        415: "The body is not declared JSON: send `Content-Type: application/json` (problem+json).",
        422: "Invalid input: each field with its location, or the planner's refusal naming the object (problem+json).",
        503: "The executor is unavailable (problem+json).",
    }
    descriptions.update({int(key[1:]): text for key, text in overrides.items()})
    return {
        status: {"model": ProblemDetails, "description": descriptions.get(status, "Problem (problem+json)."), "content": _PROBLEM_CONTENT}
        for status in statuses
    }


def svg_picture(description: str) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries of an SVG picture: 200 as ``image/svg+xml`` with its ETag, 304 on a matching ``If-None-Match``."""
    etag = {"ETag": {"description": "The picture's version; send it back as `If-None-Match` for a 304.", "schema": {"type": "string"}}}
    return {
        200: {"description": description, "content": {"image/svg+xml": {"schema": {"type": "string"}}}, "headers": etag},
        304: {"description": "Not modified: the `If-None-Match` ETag is current.", "headers": etag},
    }
