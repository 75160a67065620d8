"""``POST /v1/rays``: how far the centre of mass can move along rays from a point (section V of the paper)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body
from fastapi.responses import Response

from app.deps import ServiceDep
from app.routers.common import JsonBodyRoute, problem_responses
from app.schemas import PAPER_STANCE, RaysRequest, RaysResponse
from app.service import dumps

router = APIRouter(prefix="/v1", tags=["regions"], route_class=JsonBodyRoute)

_EXAMPLES: dict[str, Any] = {
    "paper": {
        "summary": "The experiment of Or & Rimon (Fig. 3(c)): 24 rays from the centre of the contact triangle, "
        "mu = 0.26 +/- 13.2 %",
        "value": {"stance": PAPER_STANCE, "step": 15, "mu_band": 0.132},
    },
    "angles": {
        "summary": "Three chosen directions from a given origin",
        "value": {"stance": PAPER_STANCE, "origin": [0.08, 0.04], "angles": [0, 90, 225]},
    },
}


@router.post(
    "/rays",
    summary="Critical centre-of-mass positions along rays from a point",
    response_model=RaysResponse,
    responses=problem_responses(400, 413, 415, 422, 503, 504),
)
async def post_rays(body: Annotated[RaysRequest, Body(openapi_examples=_EXAMPLES)], service: ServiceDep) -> Response:
    """How far the centre of mass can move from ``origin`` in each direction before a contact tips or slides.

    Each ray is one exact conic solve (maximise *t* with the centre of mass pinned to
    ``origin + t u``), not a lookup in a sampled polygon; its critical point comes with the
    contact forces there, each contact's state and the paper's boundary type. The default
    origin is the mean of the contacts' horizontal positions (the centre of the contact
    triangle in the paper's experiment). If the origin itself does not balance, the answer says
    so (``origin_holds: false``) and has no rays. With ``mu_band`` every ray is also solved for
    every contact's mu scaled by 1 - sigma and 1 + sigma.
    """
    out = await service.run(service.rays, body.model_dump(exclude_none=True))
    return Response(dumps(out), media_type="application/json")
