"""A Content-Security-Policy on the app's HTML pages (the viewer, /docs, /redoc): nothing from outside.

The pages' scripts and styles are the app's own, yet ReDoc's bundle still adds an image from its
makers' CDN; on a closed network that request hangs or fails, and on an open one it leaks who
reads the docs. The policy lets a page load only from the app (plus inline scripts and styles,
which FastAPI's docs pages use, and data:/blob: images, the viewer's Pareto plot), so the browser
never asks for anything else.
"""

from __future__ import annotations

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

PAGE_POLICY = (
    "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
    "font-src 'self' data:; worker-src 'self' blob:; connect-src 'self'; frame-ancestors 'self'; base-uri 'self'; form-action 'self'"
)


class PagePolicy:
    """Add ``Content-Security-Policy`` to every ``text/html`` response (API responses are JSON or SVG and keep their headers)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_policy(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                if headers.get("content-type", "").startswith("text/html"):
                    headers["Content-Security-Policy"] = PAGE_POLICY
            await send(message)

        await self.app(scope, receive, send_with_policy)
