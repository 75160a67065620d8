"""Liveness, readiness and the viewer page."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, JSONResponse, Response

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


@router.get("/", include_in_schema=False)
async def index(request: Request) -> Response:
    """The viewer page (``app/static/index.html``), when installed."""
    page = STATIC / "index.html"
    if not page.is_file():
        raise ProblemError(404, "the viewer page is not installed; the API is under /v1 (see /docs)")
    return FileResponse(page, media_type="text/html")
