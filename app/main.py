"""The FastAPI application: ``uvicorn app.main:create_app --factory``."""

from __future__ import annotations

import gc
import logging
import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import anyio.to_thread
from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.staticfiles import StaticFiles
from prometheus_client import CollectorRegistry, generate_latest, multiprocess

from app.metrics import HttpMetrics, MetricsMiddleware
from app.middleware import BodyLimitMiddleware
from app.problems import PROBLEM_JSON, install_handlers
from app.routers import equilibrium, health, rays, regions
from app.service import RegionService
from app.settings import Settings, get_settings

__all__ = ["create_app"]

log = logging.getLogger("stance_region")

DESCRIPTION = """\
The feasible centre-of-mass region R~ of a frictional multi-contact stance (after Or & Rimon):
the horizontal positions of the centre of mass at which contact forces inside the Coulomb
friction cones balance gravity. Computed by adaptive second-order-cone support queries with a
certified Hausdorff bound, and by the paper's analytic method where it applies.

Units: metres, newtons. Errors are RFC 9457 `application/problem+json`.
"""

TAGS = [
    {"name": "regions", "description": "Feasible COM regions."},
    {"name": "equilibrium", "description": "Equilibrium tests at one COM position."},
    {"name": "health", "description": "Liveness, readiness and metrics."},
]


def _version() -> str:
    try:
        return version("stance-region")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "0.0.0"


def _problem_media_types(schema: dict[str, Any]) -> dict[str, Any]:
    """Error responses that carry a Problem are ``application/problem+json``, not ``application/json``."""
    ref = "#/components/schemas/Problem"
    for item in schema.get("paths", {}).values():
        for op in item.values():
            for resp in op.get("responses", {}).values():
                content = resp.get("content", {})
                js = content.get("application/json")
                if js is not None and js.get("schema", {}).get("$ref") == ref:
                    content[PROBLEM_JSON] = content.pop("application/json")
    return schema


def _live_pid(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def exposition(registry: CollectorRegistry) -> bytes:
    """The Prometheus text of the whole server.

    Under ``PROMETHEUS_MULTIPROC_DIR`` (set by ``stance-region serve`` for every worker) the
    counters of all workers, live and dead, are summed, and the live gauges of workers that
    have died are dropped first; otherwise this process's ``registry``.
    """
    path = os.environ.get("PROMETHEUS_MULTIPROC_DIR")
    if not path:
        return generate_latest(registry)
    for name in os.listdir(path):
        stem, _, pid = name.removesuffix(".db").rpartition("_")
        if stem.startswith("gauge_live") and pid.isdigit() and not _live_pid(int(pid)):
            multiprocess.mark_process_dead(int(pid), path)  # type: ignore[no-untyped-call]
    merged = CollectorRegistry()
    multiprocess.MultiProcessCollector(merged, path)  # type: ignore[no-untyped-call]
    return generate_latest(merged)


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application.

    Parameters
    ----------
    settings
        Defaults to :func:`app.settings.get_settings` (the environment).
    """
    settings = settings or get_settings()
    registry = CollectorRegistry()
    service = RegionService(settings, registry)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if settings.warm:
            seconds = await anyio.to_thread.run_sync(service.warm)
            log.info("solver warmed on the paper example in %.3f s", seconds)
        # The objects built at start-up (modules, FastAPI, pydantic, the warm-up's caches) live as
        # long as the process: out of the collector's sight, a full collection scans only what
        # requests made (~35 ms less each, about one per hundred computed regions).
        gc.collect()
        gc.freeze()
        service.ready = True
        yield
        gc.unfreeze()  # an embedding process (the tests) outlives the application

    app = FastAPI(
        title="stance-region",
        version=_version(),
        description=DESCRIPTION,
        openapi_tags=TAGS,
        lifespan=lifespan,
        license_info={"name": "MIT"},
    )
    app.state.settings = settings
    app.state.service = service
    app.state.metrics = lambda: exposition(registry)
    install_handlers(app)
    app.include_router(regions.router)
    app.include_router(equilibrium.router)
    app.include_router(rays.router)
    app.include_router(health.router)
    app.add_middleware(
        BodyLimitMiddleware,
        max_bytes=settings.max_body_bytes,
        max_drain_bytes=settings.max_drain_bytes,
        max_depth=settings.max_json_depth,
    )
    app.add_middleware(MetricsMiddleware, metrics=HttpMetrics(registry), excluded_handlers=["/metrics"])
    if health.STATIC.is_dir():
        app.mount("/static", StaticFiles(directory=health.STATIC), name="static")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title,
                version=app.version,
                description=app.description,
                routes=app.routes,
                tags=app.openapi_tags,
                license_info=app.license_info,
            )
            app.openapi_schema = _problem_media_types(schema)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
