"""``POST /v1/equilibrium``: does the body balance with its COM here, and how far from the edge."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body
from fastapi.responses import Response

from app.deps import ServiceDep
from app.routers.common import JsonBodyRoute, problem_responses
from app.schemas import PAPER_STANCE, EquilibriumRequest, EquilibriumResponse
from app.service import dumps

router = APIRouter(prefix="/v1", tags=["equilibrium"], route_class=JsonBodyRoute)

_EXAMPLES: dict[str, Any] = {
    "paper": {
        "summary": "The paper's stance with the COM above the centroid of the contacts",
        "value": {**PAPER_STANCE, "com": [0.08, 0.04]},
    }
}


@router.post(
    "/equilibrium",
    summary="Equilibrium test at a centre-of-mass position",
    response_model=EquilibriumResponse,
    responses=problem_responses(400, 413, 415, 422, 503, 504),
)
async def post_equilibrium(
    body: Annotated[EquilibriumRequest, Body(openapi_examples=_EXAMPLES)], service: ServiceDep
) -> Response:
    """Whether the contacts can hold the body with its COM at ``com``, and the COM's margin.

    The stance's certified region decides it where it can: inside its polygon the body holds,
    with forces blended from those at the polygon's corners (equilibrium is linear and the cones
    are convex); farther outside a bounded region than its bound it does not. Within the bound
    of the boundary, one conic solve decides. The forces are one balancing set inside the
    friction cones. The margin is the signed distance from ``com`` to the region's boundary.

    The margin comes from the stance's SOCP region (cached per process): it is the signed
    distance to the inner polygon, and the true boundary lies within ``margin_bound`` of it.
    So ``margin > 0`` implies ``holds`` and ``margin < -margin_bound`` implies not.
    """
    req = body.model_dump(exclude_none=True)
    out = service.equilibrium_cached(req)  # on the event loop (no solve, or one): cheaper than the thread hop
    if out is None:
        out = await service.run(service.equilibrium, req)
    return Response(dumps(out), media_type="application/json")
