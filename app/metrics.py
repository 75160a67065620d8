"""HTTP metrics of every request: the default families of prometheus-fastapi-instrumentator, cheaper.

The instrumentator's middleware matched every request against the routes once more and built
a ``Request``, a ``Response`` and its ``Headers`` to read two numbers: 50-100 us a request, a
third of ``GET /healthz``. This one reads the route that FastAPI matched from the scope after
the answer, and the sizes from the raw headers. Families, labels and buckets are the
instrumentator's defaults, so dashboards and alerts keep their queries:

* ``http_requests_total`` (``method``, ``status``, ``handler``), status grouped as ``2xx``;
* ``http_request_size_bytes`` and ``http_response_size_bytes`` (``handler``), from
  ``Content-Length`` (0 without one);
* ``http_request_duration_highr_seconds`` (no labels, many buckets);
* ``http_request_duration_seconds`` (``method``, ``handler``, buckets 0.1, 0.5, 1 s).

``handler`` is the route's path template; the prefix of a mounted application (``/static``)
for its files; ``none`` for a path that matches nothing. Excluded handlers (``/metrics``) are
not counted.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram, Summary
from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["HttpMetrics", "MetricsMiddleware"]

HIGHR_BUCKETS = (0.01, 0.025, 0.05, 0.075, 0.1, 0.25, 0.5, 0.75, 1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5, 7.5, 10, 30, 60)
LOWR_BUCKETS = (0.1, 0.5, 1)
#: Label combinations whose metric children are kept; beyond (clients inventing methods), looked up each time.
MAX_KEPT = 1024


class HttpMetrics:
    """The metric families, registered once per application in ``registry``."""

    def __init__(self, registry: CollectorRegistry) -> None:
        self.total = Counter(
            "http_requests_total",
            "Total number of requests by method, status and handler.",
            ["method", "status", "handler"],
            registry=registry,
        )
        self.in_size = Summary(
            "http_request_size_bytes",
            "Content length of incoming requests by handler. Only value of header is respected. Otherwise ignored. "
            "No percentile calculated. ",
            ["handler"],
            registry=registry,
        )
        self.out_size = Summary(
            "http_response_size_bytes",
            "Content length of outgoing responses by handler. Only value of header is respected. Otherwise ignored. "
            "No percentile calculated. ",
            ["handler"],
            registry=registry,
        )
        self.highr = Histogram(
            "http_request_duration_highr_seconds",
            "Latency with many buckets but no API specific labels. Made for more accurate percentile calculations. ",
            buckets=HIGHR_BUCKETS,
            registry=registry,
        )
        self.lowr = Histogram(
            "http_request_duration_seconds",
            "Latency with only few buckets by handler. Made to be only used if aggregation by handler is important. ",
            ["method", "handler"],
            buckets=LOWR_BUCKETS,
            registry=registry,
        )
        self._children: dict[tuple[str, str, str], tuple[Any, Any, Any, Any]] = {}

    def observe(self, method: str, status: str, handler: str, in_size: int, out_size: int, seconds: float) -> None:
        """Record one request (``status`` already grouped, e.g. ``2xx``)."""
        key = (method, status, handler)
        children = self._children.get(key)
        if children is None:
            # labels() takes a lock and hashes its arguments each call; the children never change
            children = (
                self.total.labels(method, status, handler),
                self.in_size.labels(handler),
                self.out_size.labels(handler),
                self.lowr.labels(method, handler),
            )
            if len(self._children) < MAX_KEPT:
                self._children[key] = children
        total, in_size_m, out_size_m, lowr = children
        total.inc()
        in_size_m.observe(in_size)
        out_size_m.observe(out_size)
        self.highr.observe(seconds)
        lowr.observe(seconds)


def _content_length(headers: Iterable[tuple[bytes, bytes]]) -> int:
    for name, value in headers:
        if name.lower() == b"content-length":
            try:
                return int(value)
            except ValueError:
                return 0
    return 0


class MetricsMiddleware:
    """Pure ASGI middleware recording :class:`HttpMetrics` for every HTTP request."""

    def __init__(self, app: ASGIApp, metrics: HttpMetrics, excluded_handlers: Iterable[str] = ()) -> None:
        self.app = app
        self.metrics = metrics
        self.excluded = frozenset(excluded_handlers)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on; count it when it is answered (or fails: as a 500)."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        root = scope.get("root_path", "")
        status = 500
        out_size = 0

        async def send_wrapper(message: Message) -> None:
            nonlocal status, out_size
            if message["type"] == "http.response.start":
                status = int(message["status"])
                out_size = _content_length(message.get("headers", ()))
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = scope.get("route")
            handler = getattr(route, "path_format", None)
            if handler is None:
                mounted = scope.get("root_path", "")  # a Mount extends root_path by its prefix
                handler = mounted[len(root) :] if mounted != root and mounted.startswith(root) else "none"
            if handler not in self.excluded:
                self.metrics.observe(
                    scope.get("method", ""),
                    f"{str(status)[0]}xx",
                    handler,
                    _content_length(scope.get("headers", ())),
                    out_size,
                    max(time.perf_counter() - start, 0.0),
                )
