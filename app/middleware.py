"""Pure ASGI middleware: JSON bodies only (415), the body size limit (413) and the JSON nesting limit (400).

A refused body is read and discarded (up to ``max_drain_bytes``) before the answer is sent:
a server that answers and closes while the client is still uploading makes the kernel reset
the connection, and the client then sees a reset instead of the 413 (it did under load).
"""

from __future__ import annotations

import numpy as np
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.problems import problem, problem_response

__all__ = ["BodyLimitMiddleware", "json_depth"]


def json_depth(data: bytes) -> int:
    r"""Deepest nesting of arrays and objects in a JSON text, brackets inside strings ignored.

    Linear time (numpy), whatever the text: it runs before any parser sees the body.

    Examples
    --------
    >>> json_depth(b'{"a": [1, [2]], "b": "[[[["}'), json_depth(b'["a\\"]", [[]]]'), json_depth(b"3")
    (3, 3, 0)
    """
    a = np.frombuffer(data, dtype=np.uint8)
    if a.size == 0:
        return 0
    backslash = a == 92
    quote = a == 34
    if backslash.any():
        # length of the run of backslashes just before each byte: a quote after an odd run is escaped
        pos = np.arange(a.size, dtype=np.int32)
        last_other = np.maximum.accumulate(np.where(backslash, np.int32(-1), pos))
        run = np.zeros(a.size, dtype=np.int32)
        run[1:] = pos[:-1] - last_other[:-1]
        quote &= run % 2 == 0
    inside = (np.cumsum(quote, dtype=np.int32) - quote) % 2 == 1  # a quote byte itself counts as outside
    step = ((a == 91) | (a == 123)).astype(np.int8) - ((a == 93) | (a == 125)).astype(np.int8)
    step[inside] = 0
    return int(max(int(np.cumsum(step, dtype=np.int32).max()), 0))


class BodyLimitMiddleware:
    """Refuse bodies over ``max_bytes`` with 413 and deeper than ``max_depth`` with 400.

    A declared ``Content-Length`` over the limit is refused without buffering (the body is
    drained when it is at most ``max_drain_bytes``, else the connection is closed after the
    answer); a streamed body is refused as soon as it passes the limit. An accepted body is
    replayed to the application.
    """

    def __init__(self, app: ASGIApp, max_bytes: int, max_drain_bytes: int = 16 << 20, max_depth: int = 32) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.max_drain_bytes = max_drain_bytes
        self.max_depth = max_depth

    async def _reply(
        self, scope: Scope, receive: Receive, send: Send, status: int, detail: str, drain: int | None = 0
    ) -> None:
        """Answer a problem, after draining the rest of the body (``drain`` bytes read so far; None: do not drain)."""
        headers = {}
        if drain is None or not await self._drain(receive, drain):
            headers["Connection"] = "close"
        resp = problem_response(problem(status, detail, instance=scope.get("path")), headers)
        await resp(scope, receive, send)

    async def _drain(self, receive: Receive, seen: int) -> bool:
        """Read and discard the rest of the body; False when it outgrows ``max_drain_bytes`` or the client left."""
        while seen <= self.max_drain_bytes:
            message = await receive()
            if message["type"] == "http.disconnect":
                return False
            seen += len(message.get("body", b""))
            if not message.get("more_body", False):
                return seen <= self.max_drain_bytes
        return False

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on, refusing a body over the limits as it streams."""
        if scope["type"] != "http" or scope.get("method") not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        limit = self.max_bytes
        for name, value in scope.get("headers", ()):
            if name == b"content-type":
                media = value.split(b";")[0].strip().lower()
                if media != b"application/json" and not media.endswith(b"+json"):
                    detail = f"send the body as application/json, not {media.decode('latin-1')}"
                    await self._reply(scope, receive, send, 415, detail)
                    return
            elif name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await self._reply(scope, receive, send, 400, "invalid Content-Length header", drain=None)
                    return
                if declared > limit:
                    detail = f"the body has {declared} bytes; the limit is {limit} bytes"
                    await self._reply(scope, receive, send, 413, detail, 0 if declared <= self.max_drain_bytes else None)
                    return
        chunks: list[bytes] = []
        total = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body = message.get("body", b"")
            total += len(body)
            more = bool(message.get("more_body", False))
            if total > limit:
                detail = f"the body exceeds the limit of {limit} bytes"
                if more:
                    await self._reply(scope, receive, send, 413, detail, total)
                else:
                    resp = problem_response(problem(413, detail, instance=scope.get("path")))
                    await resp(scope, receive, send)
                return
            chunks.append(body)
            if not more:
                break
        data = b"".join(chunks)
        # counting brackets is C-fast; only a body with enough of them to be too deep is scanned
        depth = json_depth(data) if data.count(b"[") + data.count(b"{") > self.max_depth else 0
        if depth > self.max_depth:
            detail = f"the JSON body nests {depth} levels deep; the limit is {self.max_depth}"
            await problem_response(problem(400, detail, instance=scope.get("path")))(scope, receive, send)
            return
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": data, "more_body": False}
            message = await receive()
            return dict(message)

        await self.app(scope, replay, send)
