"""A deadline on reading a request's body: a client that stops sending mid-body gets a 408 and the connection closes.

Uvicorn waits for a body as long as its client keeps the socket open; 300 sockets each holding a
partial body stayed open, each with a request parked on the server. This ASGI middleware gives
every body message ``timeout_s`` to arrive (``AGV_PLANNER_BODY_TIMEOUT_S``), and the whole body
``BODY_DEADLINE_FACTOR`` times that (a byte every 29 s would pass the first); when either runs
out, the request is answered ``408 ...:body-timeout`` (problem+json, ``Connection: close``) and dropped.
"""

from __future__ import annotations

import asyncio

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.problems import problem, problem_response

# The whole body's deadline, in multiples of the per-message timeout (300 s by default: 16 MiB at 56 kB/s).
BODY_DEADLINE_FACTOR = 10


class BodyTimeout:
    """Answer 408 when a request's body stalls for more than ``timeout_s``.

    On a stall the 408 is sent from here and the app is told the client disconnected, so it stops
    reading; whatever it answers then is dropped (FastAPI turns a failed body read into a 400).
    """

    def __init__(self, app: ASGIApp, timeout_s: float) -> None:
        self.app = app
        self.timeout_s = timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        body_done = False
        timed_out = False
        deadline = asyncio.get_running_loop().time() + BODY_DEADLINE_FACTOR * self.timeout_s

        async def timed_receive() -> Message:
            nonlocal body_done, timed_out
            if body_done:
                return await receive()  # after the body: a disconnect, waited for as long as it takes
            left_s = deadline - asyncio.get_running_loop().time()
            try:
                message = await asyncio.wait_for(receive(), max(min(self.timeout_s, left_s), 0.0))
            except TimeoutError:
                timed_out = True
                detail = (
                    f"body: no data for {self.timeout_s:g} s, or not complete within {BODY_DEADLINE_FACTOR * self.timeout_s:g} s "
                    "(setting AGV_PLANNER_BODY_TIMEOUT_S)"
                )
                await problem_response(problem(408, "body-timeout", "Request body timeout", detail), {"Connection": "close"})(
                    scope, receive, send
                )
                return {"type": "http.disconnect"}
            if message["type"] != "http.request" or not message.get("more_body", False):
                body_done = True
            return message

        async def guarded_send(message: Message) -> None:
            if not timed_out:
                await send(message)

        await self.app(scope, timed_receive, guarded_send)
