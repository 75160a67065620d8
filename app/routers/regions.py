"""``POST /v1/regions`` and ``POST /v1/regions/batch``."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Request
from fastapi.responses import Response

from app.deps import ServiceDep, SettingsDep
from app.problems import ProblemError
from app.routers.common import JsonBodyRoute, negotiate, problem_responses
from app.schemas import PAPER_STANCE, BatchRequest, BatchResponse, RegionResponse, StanceRequest
from app.service import PlotMissing, RegionEntry

router = APIRouter(prefix="/v1", tags=["regions"], route_class=JsonBodyRoute)

_EXAMPLES = {
    "paper": {
        "summary": "The experiment of Or & Rimon: two flat contacts and one on a slope, mu = 0.26",
        "value": PAPER_STANCE,
    },
    "triangle": {
        "summary": "Three flat contacts (the region is the support triangle)",
        "value": {
            "contacts": [
                {"position": [0, 0, 0], "normal": [0, 0, 1]},
                {"position": [1, 0, 0], "normal": [0, 0, 1]},
                {"position": [0, 1, 0], "normal": [0, 0, 1]},
            ],
            "mu": 0.5,
            "method": "socp",
        },
    },
}


@router.post(
    "/regions",
    summary="The feasible centre-of-mass region of a stance",
    response_model=RegionResponse,
    responses={
        200: {
            "description": "The region as JSON, or as an SVG drawing when Accept prefers image/svg+xml.",
            "content": {"image/svg+xml": {"schema": {"type": "string", "description": "An SVG document."}}},
        },
        **problem_responses(400, 406, 413, 415, 422, 503, 504),
    },
)
async def post_region(
    body: Annotated[StanceRequest, Body(openapi_examples=_EXAMPLES)], request: Request, service: ServiceDep
) -> Response:
    """Compute R~, the set of horizontal COM positions at which some contact forces in the friction cones balance gravity.

    Send ``Accept: image/svg+xml`` for a drawing instead of JSON (needs the ``plot`` extra).
    Results are cached per process, keyed on the normalised stance and options
    (``X-Cache: hit|miss``).
    """
    want = negotiate(request.headers.get("accept"))
    if want is None:
        raise ProblemError(406, "this resource is available as application/json or image/svg+xml")
    req = body.model_dump(exclude_none=True)
    if want == "svg":
        try:
            svg = await service.run(service.svg, req)
        except PlotMissing as exc:
            raise ProblemError(
                406,
                f"SVG output needs the plot extra (pip install 'stance-region[plot]'): {exc}",
                slug="plot-extra-missing",
            ) from None
        return Response(svg, media_type="image/svg+xml", headers={"Vary": "Accept"})
    entry: RegionEntry | None = service.cached(req)  # a hit needs no thread
    if entry is None:
        entry = await service.run(service.region, req)
    return Response(
        entry.body,
        media_type="application/json",
        headers={"X-Cache": "hit" if entry.hit else "miss", "Vary": "Accept"},
    )


@router.post(
    "/regions/batch",
    summary="Regions of many stances",
    response_model=BatchResponse,
    responses=problem_responses(400, 413, 415, 422, 503, 504),
)
async def post_batch(body: BatchRequest, service: ServiceDep, settings: SettingsDep) -> Response:
    """One result per stance, in order; an invalid stance gets a problem object (status 422) in its place."""
    n = len(body.stances)
    if n > settings.max_batch:
        raise ProblemError(
            422,
            f"a batch holds at most {settings.max_batch} stances, got {n}; split it",
            errors=[{"pointer": "/stances", "detail": f"at most {settings.max_batch} items"}],
        )
    data: bytes = await service.run(service.batch, body.stances, deadline=settings.batch_deadline_seconds, units=n)
    return Response(data, media_type="application/json")
