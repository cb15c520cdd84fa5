"""Geometry work (GVDs, imports, exit selections, job preparation) in worker threads, a few at a time.

A building's GVDs take CPU seconds and hundreds of MB on real floors. Run in the route's own
thread (a plain ``def`` route), forty such requests at once took every thread of the server's
pool and ``/healthz`` stopped answering for 70 s. These routes are ``async`` and hand the work to
a thread through one capacity limiter (``AGV_PLANNER_MAX_CONCURRENT_GEOMETRY``): a request
waiting for its turn waits on the event loop, holding no thread, so reads and ``/healthz`` are
answered meanwhile, and memory is bounded by the limiter's few requests.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import anyio
from fastapi import Request

Result = TypeVar("Result")


def geometry_limiter(slots: int) -> anyio.CapacityLimiter:
    """The app's limiter (made in its lifespan, on the event loop)."""
    return anyio.CapacityLimiter(slots)


async def offload(request: Request, function: Callable[..., Result], /, *args: Any, **kwargs: Any) -> Result:
    """``function(*args, **kwargs)`` in a worker thread, once one of the app's geometry slots is free."""
    limiter = getattr(request.app.state, "geometry_limiter", None)
    if limiter is None:
        raise RuntimeError("the app's geometry limiter is not open: use the app inside its lifespan (`with TestClient(...)`)")
    return await anyio.to_thread.run_sync(functools.partial(function, *args, **kwargs), limiter=limiter)
