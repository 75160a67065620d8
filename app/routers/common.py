"""Shared pieces of the routers: declared error responses, content negotiation, the JSON body route."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request
from fastapi.dependencies.models import Dependant
from fastapi.responses import Response
from fastapi.routing import APIRoute
from pydantic import BaseModel, ValidationError

from app.problems import TITLES
from app.schemas import Problem

__all__ = ["JsonBodyRoute", "problem_responses", "negotiate"]

Handler = Callable[[Request], Coroutine[Any, Any, Response]]

_DESCRIPTIONS = {
    400: "Malformed JSON or a missing body.",
    406: "The Accept header asks for a representation the service cannot produce.",
    413: "The body is larger than the configured limit (default 1 MiB).",
    415: "The body is not application/json.",
    422: "Invalid stance: errors[] holds a JSON pointer per invalid field; also solver failures.",
    503: "Too many computations in progress in this process; retry after Retry-After seconds.",
    504: "The computation exceeded its deadline (default 2 s).",
}


def problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries for error codes, as problem details (media type fixed in the spec)."""
    out: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        entry: dict[str, Any] = {"model": Problem, "description": _DESCRIPTIONS.get(code, TITLES.get(code, "Error"))}
        if code == 503:
            entry["headers"] = {
                "Retry-After": {"description": "Seconds to wait before retrying.", "schema": {"type": "integer"}}
            }
        out[code] = entry
    return out


def _ranges(accept: str) -> list[tuple[str, float]]:
    out = []
    for part in accept.split(","):
        fields = [f.strip() for f in part.split(";")]
        media = fields[0].lower()
        if not media:
            continue
        q = 1.0
        for f in fields[1:]:
            if f.lower().startswith("q="):
                try:
                    q = float(f[2:])
                except ValueError:
                    q = 0.0
        if not 0.0 <= q <= 1.0:
            q = 0.0
        out.append((media, q))
    return out


def _quality(ranges: list[tuple[str, float]], media: str) -> tuple[float, int]:
    """(q, specificity) of the most specific range matching ``media``; (0, -1) if none."""
    kind = media.split("/")[0]
    best: tuple[float, int] = (0.0, -1)
    for r, q in ranges:
        spec = 2 if r == media else 1 if r == f"{kind}/*" else 0 if r == "*/*" else -1
        if spec > best[1]:
            best = (q, spec)
    return best


def negotiate(accept: str | None) -> str | None:
    """``"json"``, ``"svg"`` or ``None`` (nothing acceptable) for an Accept header.

    Examples
    --------
    >>> negotiate(None), negotiate("*/*"), negotiate("image/svg+xml"), negotiate("text/html")
    ('json', 'json', 'svg', None)
    >>> negotiate("application/json;q=0.5, image/svg+xml"), negotiate("image/svg+xml, */*")
    ('svg', 'svg')
    >>> negotiate("image/svg+xml;q=0.2, application/json")
    'json'
    """
    if accept is None or not accept.strip():
        return "json"
    ranges = _ranges(accept)
    qj, sj = _quality(ranges, "application/json")
    qs, ss = _quality(ranges, "image/svg+xml")
    if qj <= 0 and qs <= 0:
        return None
    if qs > qj or (qs == qj and ss > sj):
        return "svg"
    return "json"


def _request_only(dep: Dependant) -> bool:
    """A dependency that needs nothing but the request (``get_service``): called directly by the fast path."""
    return (
        dep.request_param_name is not None
        and inspect.iscoroutinefunction(dep.call)
        and not (dep.path_params or dep.query_params or dep.header_params or dep.cookie_params)
        and not (dep.body_params or dep.dependencies)
        and dep.websocket_param_name is None
        and dep.http_connection_param_name is None
        and dep.response_param_name is None
        and dep.background_tasks_param_name is None
        and dep.security_scopes_param_name is None
    )


def _json_media(content_type: str | None) -> bool:
    """``application/json`` or ``application/...+json`` (what FastAPI parses as JSON)."""
    if not content_type:
        return False
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (media.startswith("application/") and media.endswith("+json"))


class JsonBodyRoute(APIRoute):
    """An :class:`~fastapi.routing.APIRoute` that validates its JSON body model straight from the bytes.

    FastAPI parses a body with :func:`json.loads`, validates the dict against the model, then
    solves the endpoint's dependencies: about 0.1 ms a request here, half of a trivial
    route's whole cost. For an endpoint of one body model, optionally the request, and
    dependencies that need only the request (:mod:`app.deps`), this route validates with
    ``model_validate_json`` (pydantic parses and validates in one pass, with the same errors
    and locations) and calls those dependencies itself. The endpoint, its signature and so the
    OpenAPI schema are unchanged.

    Everything else takes FastAPI's own path, so answers are the same: an invalid body (its
    problem is worded by FastAPI's errors, as before), an empty one, one that is not JSON by
    its content type, and any application with ``dependency_overrides``.
    """

    def get_route_handler(self) -> Handler:
        """FastAPI's handler, or the fast one in front of it when the endpoint allows it."""
        slow = super().get_route_handler()
        d = self.dependant
        bodies = d.body_params
        model = bodies[0].field_info.annotation if len(bodies) == 1 else None
        if not (isinstance(model, type) and issubclass(model, BaseModel) and inspect.iscoroutinefunction(d.call)):
            return slow
        if d.path_params or d.query_params or d.header_params or d.cookie_params:
            return slow
        if any(
            name is not None
            for name in (
                d.websocket_param_name,
                d.http_connection_param_name,
                d.response_param_name,
                d.background_tasks_param_name,
                d.security_scopes_param_name,
            )
        ):
            return slow
        if not all(_request_only(sub) and sub.name is not None for sub in d.dependencies):
            return slow
        return self._fast(slow, d, model, bodies[0].name)

    @staticmethod
    def _fast(slow: Handler, d: Dependant, model: type[BaseModel], body_name: str) -> Handler:
        endpoint: Callable[..., Coroutine[Any, Any, Response]] = d.call  # type: ignore[assignment]
        deps = [(str(sub.name), sub.call, str(sub.request_param_name)) for sub in d.dependencies]
        request_name = d.request_param_name
        validate = model.model_validate_json

        async def handler(request: Request) -> Response:
            if request.app.dependency_overrides or not _json_media(request.headers.get("content-type")):
                return await slow(request)
            body = await request.body()  # kept on the request: the slow path reads it again
            if not body:
                return await slow(request)
            try:
                value = validate(body)
            except ValidationError:
                # FastAPI words some errors otherwise (JSON syntax, a body that is not an object):
                # an invalid body is answered by its path, word for word
                return await slow(request)
            kwargs: dict[str, Any] = {body_name: value}
            if request_name is not None:
                kwargs[request_name] = request
            for name, call, param in deps:
                kwargs[name] = await call(**{param: request})  # type: ignore[misc]  # a coroutine function (checked)
            return await endpoint(**kwargs)

        return handler
