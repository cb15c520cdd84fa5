"""API keys: with ``AGV_PLANNER_API_KEYS`` set, every ``/v1`` route needs ``Authorization: Bearer KEY``.

Without keys the API is open (the embedded default, one machine). The pages (``/``, ``/docs``,
``/redoc``), ``/openapi.json`` and ``/healthz`` stay open either way: they hold no data, and the
docs page must load before a person can enter a key in it (the OpenAPI document declares the
scheme, so "Authorize" in ``/docs`` sends it). Keys are compared in constant time, every key
each time, so the answer's timing tells nothing about how much of a key matched.
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.problems import ProblemError

REALM = "agv-planner"
_bearer = HTTPBearer(
    auto_error=False,
    scheme_name="apiKey",
    description="An API key of the server (`AGV_PLANNER_API_KEYS`), sent as `Authorization: Bearer KEY`; needed only when the server has keys.",
)


@dataclass(frozen=True)
class Caller:
    """Who sent a request: ``scope`` is a digest of its API key ("" on a server without keys), which scopes its idempotency keys."""

    scope: str


def _unauthorized(detail: str) -> ProblemError:
    return ProblemError(401, "unauthorized", "Unauthorized", detail, headers={"WWW-Authenticate": f'Bearer realm="{REALM}"'})


def caller(request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> Caller:
    """The request's caller; 401 (problem+json, ``WWW-Authenticate: Bearer``) when the server has keys and it sent none of them."""
    keys: tuple[str, ...] = request.app.state.settings.api_key_list
    if not keys:
        return Caller(scope="")
    if credentials is None:
        raise _unauthorized("this server needs an API key: send the header Authorization: Bearer KEY")
    sent = hashlib.sha256(credentials.credentials.encode()).digest()  # digests: equal lengths, so no length is told either
    matched = None
    for key in keys:  # every key, whatever matched: constant time in the keys too
        if hmac.compare_digest(sent, hashlib.sha256(key.encode()).digest()):
            matched = key
    if matched is None:
        raise _unauthorized("the API key sent is not one of this server's keys")
    return Caller(scope=hashlib.sha256(matched.encode()).hexdigest()[:16])


CallerDep = Annotated[Caller, Depends(caller)]
