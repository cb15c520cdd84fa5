"""A cap on request body size, applied before a byte of an oversized body is parsed.

Uvicorn reads and FastAPI parses whatever a client sends; a 20 MB building was decoded in full
before validation refused it. This ASGI middleware answers 413 ``too-large`` (problem+json)
when ``Content-Length`` announces more than the cap, and stops reading a streamed (chunked) body
the moment it passes the cap.
"""

from __future__ import annotations

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.problems import problem, problem_response


def too_large_detail(max_body_bytes: int) -> str:
    """The problem's detail: the cap and the setting that moves it."""
    return f"body: larger than the server's limit of {max_body_bytes} bytes (setting AGV_PLANNER_MAX_BODY_BYTES)"


class BodySizeLimit:
    """Refuse request bodies over ``max_body_bytes`` with a 413 problem."""

    def __init__(self, app: ASGIApp, max_body_bytes: int) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        announced = dict(scope["headers"]).get(b"content-length", b"").strip()
        digits = announced.lstrip(b"0") or b"0"  # leading zeros are allowed
        # Compared by length first: int() refuses more than 4300 digits.
        if announced.isdigit() and (len(digits) > len(str(self.max_body_bytes)) or int(digits) > self.max_body_bytes):
            body = problem(413, "too-large", "Too large", too_large_detail(self.max_body_bytes))
            await problem_response(body, {"Connection": "close"})(scope, receive, send)
            return
        received_bytes = 0

        async def limited_receive() -> Message:
            nonlocal received_bytes
            message = await receive()
            if message["type"] == "http.request":
                received_bytes += len(message.get("body", b""))
                if received_bytes > self.max_body_bytes:
                    # FastAPI passes an HTTPException raised while reading the body on to the
                    # app's handler, which renders the same 413 problem. Closing the connection
                    # stops the server reading (and discarding) the rest of the stream.
                    raise HTTPException(413, too_large_detail(self.max_body_bytes), headers={"Connection": "close"})
            return message

        await self.app(scope, limited_receive, send)
