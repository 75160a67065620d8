"""Liveness, readiness and the viewer page."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST

from app.deps import ServiceDep
from app.problems import ProblemError
from app.schemas import Health

router = APIRouter(tags=["health"])

STATIC = Path(__file__).resolve().parent.parent / "static"


@router.get("/healthz", summary="Liveness", response_model=Health)
async def healthz() -> Response:
    """The process is up and its event loop answers (also while solves run)."""
    return JSONResponse({"status": "ok"})


@router.get(
    "/readyz",
    summary="Readiness",
    response_model=Health,
    responses={503: {"model": Health, "description": "Still warming up."}},
)
async def readyz(service: ServiceDep) -> Response:
    """Ready once the solver has been warmed by computing the paper example at start-up."""
    if service.ready:
        return JSONResponse({"status": "ready"})
    return JSONResponse({"status": "starting"}, status_code=503, headers={"Retry-After": "1"})


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=PlainTextResponse,
    responses={
        200: {
            "description": "Prometheus text exposition format, summed over every worker process of the server.",
            "content": {"text/plain": {"schema": {"type": "string"}}},
        }
    },
)
async def metrics(request: Request) -> Response:
    """Counters and histograms of the whole server (prometheus_client multiprocess mode under ``serve``)."""
    return Response(request.app.state.metrics(), media_type=CONTENT_TYPE_LATEST)


@router.get("/", include_in_schema=False)
async def index(request: Request) -> Response:
    """The viewer page (``app/static/index.html``), when installed."""
    page = STATIC / "index.html"
    if not page.is_file():
        raise ProblemError(404, "the viewer page is not installed; the API is under /v1 (see /docs)")
    return FileResponse(page, media_type="text/html")
