"""RFC 9457 problem details: the one error format of the service.

Every error response is ``application/problem+json`` with ``type``, ``title``, ``status``,
``detail``, ``instance`` and, for invalid input, ``errors``: a list of
``{"pointer": "/contacts/0/normal", "detail": "..."}`` where the pointer is a JSON pointer
(RFC 6901) into the request body.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from solver.errors import SolverFailure, StanceError

__all__ = [
    "PROBLEM_JSON",
    "ProblemError",
    "problem",
    "problem_response",
    "pointer",
    "validation_problem",
    "stance_problem",
    "solver_problem",
    "install_handlers",
]

log = logging.getLogger("stance_region")

PROBLEM_JSON = "application/problem+json"
#: Base of the problem type URIs (relative references, resolved against the service).
TYPE_BASE = "/problems/"

TITLES = {
    400: "Malformed request",
    404: "Not found",
    405: "Method not allowed",
    406: "Not acceptable",
    413: "Request body too large",
    415: "Unsupported media type",
    422: "Invalid stance",
    500: "Internal error",
    503: "Service saturated",
    504: "Compute deadline exceeded",
}
SLUGS = {
    400: "malformed-request",
    404: "not-found",
    405: "method-not-allowed",
    406: "not-acceptable",
    413: "body-too-large",
    415: "unsupported-media-type",
    422: "invalid-stance",
    500: "internal-error",
    503: "saturated",
    504: "deadline-exceeded",
}


def pointer(parts: Iterable[Any]) -> str:
    """A JSON pointer (RFC 6901) from path parts.

    Examples
    --------
    >>> pointer(["contacts", 2, "normal"])
    '/contacts/2/normal'
    >>> pointer(["a/b", "m~n"])
    '/a~1b/m~0n'
    >>> pointer([])
    ''
    """
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def problem(
    status: int,
    detail: str,
    *,
    slug: str | None = None,
    title: str | None = None,
    instance: str | None = None,
    errors: Sequence[Mapping[str, str]] | None = None,
) -> dict[str, Any]:
    """A problem details object (a plain dict, also used inside batch results)."""
    out: dict[str, Any] = {
        "type": TYPE_BASE + (slug or SLUGS.get(status, "error")),
        "title": title or TITLES.get(status, "Error"),
        "status": status,
        "detail": detail,
    }
    if instance is not None:
        out["instance"] = instance
    if errors:
        out["errors"] = [dict(e) for e in errors]
    return out


class ProblemError(Exception):
    """Raise to answer with a problem details response."""

    def __init__(
        self,
        status: int,
        detail: str,
        *,
        slug: str | None = None,
        title: str | None = None,
        errors: Sequence[Mapping[str, str]] | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.slug = slug
        self.title = title
        self.errors = errors
        self.headers = dict(headers or {})

    def body(self, instance: str | None = None) -> dict[str, Any]:
        """The problem object."""
        return problem(
            self.status, self.detail, slug=self.slug, title=self.title, instance=instance, errors=self.errors
        )


def problem_response(body: Mapping[str, Any], headers: Mapping[str, str] | None = None) -> Response:
    """An ``application/problem+json`` response of a problem object."""
    return Response(
        orjson.dumps(body),
        status_code=int(body["status"]),
        media_type=PROBLEM_JSON,
        headers=dict(headers or {}),
    )


def _pydantic_errors(errors: Sequence[Mapping[str, Any]], prefix: Sequence[Any] = ()) -> list[dict[str, str]]:
    out = []
    for e in errors:
        loc = list(e.get("loc", ()))
        if loc and loc[0] == "body":
            loc = loc[1:]
        out.append({"pointer": pointer([*prefix, *loc]), "detail": str(e.get("msg", "invalid value"))})
    return out


def validation_problem(
    errors: Sequence[Mapping[str, Any]], prefix: Sequence[Any] = (), instance: str | None = None
) -> dict[str, Any]:
    """The problem for pydantic validation errors: 400 for unparsable JSON, else 422 with pointers."""
    for e in errors:
        if e.get("type") == "json_invalid":
            ctx = e.get("ctx") or {}
            return problem(
                400,
                f"the request body is not valid JSON: {ctx.get('error', e.get('msg'))}",
                instance=instance,
                errors=[{"pointer": "", "detail": str(e.get("msg"))}],
            )
        if tuple(e.get("loc", ())) == ("body",) and e.get("type") == "missing":
            return problem(400, "the request needs a JSON body", instance=instance)
    items = _pydantic_errors(errors, prefix)
    first = items[0] if items else {"pointer": "", "detail": "invalid"}
    more = f" (and {len(items) - 1} more)" if len(items) > 1 else ""
    where = first["pointer"] or "the body"
    return problem(422, f"{where}: {first['detail']}{more}", instance=instance, errors=items)


def stance_problem(exc: StanceError, prefix: str = "", instance: str | None = None) -> dict[str, Any]:
    """The 422 problem of a :class:`~solver.errors.StanceError` from the core."""
    ptr = prefix + (exc.field or "")
    return problem(422, str(exc), instance=instance, errors=[{"pointer": ptr, "detail": str(exc)}])


def solver_problem(exc: SolverFailure, instance: str | None = None) -> dict[str, Any]:
    """The 422 problem of a :class:`~solver.errors.SolverFailure` (never a 500)."""
    return problem(422, str(exc), slug="solver-failure", title="Solver failure", instance=instance)


def install_handlers(app: FastAPI) -> None:
    """Route every error through problem details."""

    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError) -> Response:
        return problem_response(exc.body(request.url.path), exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> Response:
        return problem_response(validation_problem(exc.errors(), instance=request.url.path))

    @app.exception_handler(ValidationError)
    async def _validation2(request: Request, exc: ValidationError) -> Response:
        return problem_response(validation_problem(exc.errors(), instance=request.url.path))

    @app.exception_handler(StanceError)
    async def _stance(request: Request, exc: StanceError) -> Response:
        return problem_response(stance_problem(exc, instance=request.url.path))

    @app.exception_handler(SolverFailure)
    async def _solver(request: Request, exc: SolverFailure) -> Response:
        return problem_response(solver_problem(exc, instance=request.url.path))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
        return problem_response(problem(exc.status_code, detail, instance=request.url.path), exc.headers)

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception) -> Response:  # genuine bugs only
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem_response(
            problem(500, f"an internal error occurred ({type(exc).__name__}); this is a bug", instance=request.url.path)
        )
