"""Pure ASGI middleware: JSON bodies only (415) and the body size limit (413), by Content-Length and as streamed."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.problems import problem, problem_response

__all__ = ["BodyLimitMiddleware"]


class BodyLimitMiddleware:
    """Refuse bodies over ``max_bytes`` with 413 before the application sees them.

    A declared ``Content-Length`` over the limit is refused without reading; otherwise the
    body is read (chunked uploads included) and refused as soon as it passes the limit, then
    replayed to the application.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def _reply(self, scope: Scope, receive: Receive, send: Send, status: int, detail: str) -> None:
        resp = problem_response(problem(status, detail, instance=scope.get("path")))
        await resp(scope, receive, send)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on, refusing a body over the limit with 413 as it streams."""
        if scope["type"] != "http" or scope.get("method") not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        limit = self.max_bytes
        for name, value in scope.get("headers", ()):
            if name == b"content-type":
                media = value.split(b";")[0].strip().lower()
                if media != b"application/json" and not media.endswith(b"+json"):
                    await self._reply(
                        scope, receive, send, 415, f"send the body as application/json, not {media.decode('latin-1')}"
                    )
                    return
            elif name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await self._reply(scope, receive, send, 400, "invalid Content-Length header")
                    return
                if declared > limit:
                    await self._reply(
                        scope, receive, send, 413, f"the body has {declared} bytes; the limit is {limit} bytes"
                    )
                    return
        chunks: list[bytes] = []
        total = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body = message.get("body", b"")
            total += len(body)
            if total > limit:
                await self._reply(scope, receive, send, 413, f"the body exceeds the limit of {limit} bytes")
                return
            chunks.append(body)
            if not message.get("more_body", False):
                break
        data = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": data, "more_body": False}
            message = await receive()
            return dict(message)

        await self.app(scope, replay, send)
