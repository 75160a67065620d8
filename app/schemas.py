"""Request and response models of the HTTP service (the OpenAPI schema is generated from them).

Requests are validated strictly: unknown fields are rejected, every float must be finite
(JSON ``NaN``/``Infinity`` are 422), strings are not coerced to numbers. Responses are
documented here but written directly from :meth:`solver.region.Region.to_dict` (a test checks
that real responses validate against these models).
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic.json_schema import SkipJsonSchema

from solver.options import MAX_DIRECTIONS, MIN_DIRECTIONS, MU_BAND_MAX, Detail, Method
from solver.rays import DEFAULT_STEP, MAX_RAYS
from solver.stance import MAX_CONTACTS, MAX_COORDINATE, MAX_MU, MAX_WEIGHT

__all__ = [
    "FiniteFloat",
    "Contact",
    "StanceRequest",
    "EquilibriumRequest",
    "BatchRequest",
    "RegionResponse",
    "BatchResponse",
    "EquilibriumResponse",
    "Problem",
    "Health",
    "PAPER_STANCE",
    "BandBlock",
    "RaysRequest",
    "RaysResponse",
]

#: A finite JSON number (``NaN`` and infinities are rejected); integers are accepted.
FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Coordinate = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
Mu = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=MAX_MU)]
Point2 = Annotated[list[FiniteFloat], Field(min_length=2, max_length=2, description="[x, y] in metres.")]
Force3 = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3, description="[fx, fy, fz] in newtons.")]
ContactStateName = Literal["lifted", "sliding", "sticking"]

PAPER_STANCE: dict[str, Any] = json.loads(
    resources.files("app").joinpath("examples/paper_stance.json").read_text(encoding="utf-8")
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Contact(_Strict):
    """One frictional point contact."""

    position: Annotated[
        list[Coordinate],
        Field(min_length=3, max_length=3, description="Contact point [x, y, z] in metres (z is up, gravity is -z)."),
    ]
    normal: Annotated[
        list[FiniteFloat],
        Field(
            min_length=3,
            max_length=3,
            description="Outward contact normal [nx, ny, nz] (dimensionless, any non-zero length; normalised).",
        ),
    ]
    mu: Mu | None = Field(
        None, description="Coulomb friction coefficient of this contact (dimensionless, >= 0); default: the stance's mu."
    )


class _StanceFields(_Strict):
    """The stance itself: contacts, default mu and weight (shared by every request that carries one)."""

    contacts: Annotated[
        list[Contact],
        Field(min_length=1, max_length=MAX_CONTACTS, description=f"The contacts (1 to {MAX_CONTACTS})."),
    ]
    mu: Mu = Field(0.5, description="Default friction coefficient for contacts without their own mu (dimensionless).")
    weight: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0, le=MAX_WEIGHT)] = Field(
        1.0, description="Body weight in newtons (default 1: forces come out as fractions of the weight)."
    )


class StanceRequest(_StanceFields):
    """A stance: frictional point contacts under gravity, and how to compute its region."""

    method: Method = Field(
        "both",
        description="socp: adaptive support queries with a certified Hausdorff bound; analytic: the paper's "
        "closed-form boundary where it applies; both: both and their cross-check.",
    )
    tolerance: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0)] | None = Field(
        None, description="Target certified Hausdorff bound in metres (default 1e-4 times the stance diameter)."
    )
    directions: Annotated[int, Field(strict=True, ge=MIN_DIRECTIONS, le=MAX_DIRECTIONS)] | None = Field(
        None, description="Query exactly this many uniform directions instead of refining adaptively (count)."
    )
    mu_band: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, lt=MU_BAND_MAX)] | None = Field(
        None,
        description="Relative friction band sigma (0 <= sigma < 1, dimensionless): also compute the SOCP regions for "
        "every contact's mu scaled by 1 - sigma and 1 + sigma (the answer's band; Fig. 3(c) of the paper).",
    )
    detail: Detail = Field(
        "full",
        description="full: every support point with its forces; summary: status, dimension, polygon, half-planes, "
        "bound, area and the boundary pieces, without per-vertex forces (a much smaller answer).",
    )


class EquilibriumRequest(StanceRequest):
    """A stance and a centre-of-mass position to test."""

    com: Point2 = Field(description="Horizontal centre-of-mass position [x, y] in metres.")
    mu_band: SkipJsonSchema[None] = None  # a band has no meaning for one equilibrium test


class BatchRequest(_Strict):
    """Many stances in one request; each is validated on its own."""

    stances: list[dict[str, Any]] = Field(
        min_length=1,
        description="The stances (each a StanceRequest). At most the configured maximum (default 1000); a bad "
        "stance yields a problem object in its place and does not fail the others.",
        json_schema_extra={"items": {"$ref": "#/components/schemas/StanceRequest"}},
    )


# ---------------------------------------------------------------------------- responses
class ProblemItem(_Strict):
    """One invalid field."""

    pointer: str = Field(description="JSON pointer (RFC 6901) into the request body, e.g. /contacts/0/normal.")
    detail: str = Field(description="What is wrong with it.")


class Problem(_Strict):
    """RFC 9457 problem details (media type application/problem+json)."""

    type: str = Field(description="URI reference identifying the problem type.")
    title: str = Field(description="Short summary of the problem type.")
    status: int = Field(description="HTTP status code.")
    detail: str = Field(description="Explanation of this occurrence.")
    instance: str | None = Field(None, description="The request path.")
    errors: list[ProblemItem] | None = Field(None, description="The invalid fields, for 400 and 422.")


class BasePlane(_Strict):
    """The plane through three contacts."""

    point: list[float] = Field(description="A point of the plane [x, y, z] in metres.")
    normal: list[float] = Field(description="Unit normal with non-negative z (dimensionless).")


class Classification(_Strict):
    """The stance's classification (section III of Or & Rimon)."""

    contacts: int = Field(description="Number of contacts.")
    weight: float = Field(description="Body weight in newtons.")
    quasi_flat: bool = Field(description="Every contact's friction cone contains the vertical.")
    quasi_flat_contacts: list[bool] = Field(description="Per contact: its cone contains the vertical.")
    tame: bool = Field(description="The stance is tame (section III; generalised for k > 3).")
    base_plane: BasePlane | None = Field(description="For three non-collinear contacts: their plane; else null.")
    support_polygon: list[list[float]] = Field(description="Hull of the contacts' horizontal projections, CCW, metres.")
    diameter: float = Field(description="Largest horizontal distance between contacts, metres.")


class BoundaryPiece(_Strict):
    """A run of the region's boundary."""

    type: Literal[1, 2, 3, "clip"] | None = Field(
        description="Boundary type by contact states (1, 2, 3 as in the paper), 'clip' on the clip box, null unknown."
    )
    contact_states: list[ContactStateName] | None = Field(description="Each contact's state along the piece.")
    exact: bool = Field(description="The piece is confirmed to lie on the true boundary (to solver accuracy).")
    points: list[list[float]] = Field(description="Polyline [[x, y], ...] in metres.")


class Vertex(_Strict):
    """One support point and the forces that hold the body there."""

    point: list[float] = Field(description="Support point [x, y] in metres.")
    direction: list[float] = Field(description="Unit query direction [dx, dy] (dimensionless).")
    forces: list[list[float]] = Field(description="Contact forces [[fx, fy, fz], ...] in newtons.")
    contact_states: list[ContactStateName] = Field(description="Each contact's state.")
    type: Literal[1, 2, 3] | None = Field(description="Boundary type of the point, by contact states.")


class SocpBlock(_Strict):
    """The region from adaptive second-order-cone support queries."""

    status: Literal["bounded", "empty", "unbounded", "degenerate"] = Field(description="Outcome.")
    polygon: list[list[float]] | None = Field(None, description="Inner polygon (hull of support points), CCW, metres.")
    outer_polygon: list[list[float]] | None = Field(None, description="Outer polygon (supporting lines), metres.")
    halfplanes: list[list[float]] | None = Field(None, description="Supporting half-planes [a, b, c]: a x + b y <= c (m).")
    hausdorff_bound: float | None = Field(None, description="Certified Hausdorff distance inner-to-true, metres.")
    tolerance: float | None = Field(None, description="Requested bound, metres.")
    converged: bool | None = Field(None, description="The bound reached the tolerance.")
    area: float | None = Field(None, description="Area of the inner polygon, square metres.")
    boundary: list[BoundaryPiece] | None = Field(None, description="The boundary, labelled by type.")
    vertices: list[Vertex] | None = Field(None, description="Support points with their forces.")
    recession_directions: list[list[float]] | None = Field(None, description="Unbounded only: unit directions.")
    clip_box: list[float] | None = Field(None, description="Unbounded only: [xmin, ymin, xmax, ymax] in metres.")
    warnings: list[str] | None = Field(
        None, description="Why the bound did not reach the tolerance (below what can be certified, a budget)."
    )
    solves: int = Field(description="Conic solves used.")
    seconds: float = Field(description="Compute time, seconds.")


class BandBlock(_Strict):
    """The regions for every contact's mu scaled by 1 - sigma and 1 + sigma (request option mu_band)."""

    mu_scale: list[float] = Field(description="The two factors [1 - sigma, 1 + sigma] (dimensionless).")
    lower: SocpBlock = Field(description="The SOCP region for mu (1 - sigma).")
    upper: SocpBlock = Field(description="The SOCP region for mu (1 + sigma).")


class RegionResponse(_Strict):
    """The feasible centre-of-mass region of a stance."""

    status: Literal["bounded", "empty", "unbounded", "degenerate"] = Field(description="Outcome.")
    dimension: Literal[0, 1, 2] | None = Field(description="Dimension of the region (null when empty).")
    stance: Classification = Field(description="The stance's classification.")
    socp: SocpBlock | None = Field(None, description="The SOCP region (methods both and socp).")
    analytic: dict[str, Any] | None = Field(
        None, description="The analytic method's result (methods both and analytic); free-form, see the README."
    )
    crosscheck: dict[str, Any] | None = Field(
        None, description="Comparison of the analytic and SOCP regions (method both); free-form."
    )
    band: BandBlock | None = Field(None, description="With mu_band: the regions for mu (1 - sigma) and mu (1 + sigma).")
    seconds: float = Field(description="Compute time, seconds (of the computation that produced this answer).")


class BatchResponse(_Strict):
    """One result per stance, in request order."""

    results: list[RegionResponse | Problem] = Field(description="A region, or a problem object (status 422) in place.")


class EquilibriumResponse(_Strict):
    """Whether the body balances with its centre of mass at ``com``, and how far from the edge."""

    holds: bool = Field(description="Some contact forces in the cones balance gravity at com.")
    forces: list[Force3] | None = Field(description="One balancing set of contact forces in newtons, or null.")
    contact_states: list[ContactStateName] | None = Field(description="Each contact's state under those forces.")
    margin: float | None = Field(
        description="Signed distance in metres from com to the boundary of the computed region (positive inside); "
        "null when the region is empty."
    )
    margin_bound: float | None = Field(
        description="Error bound of margin in metres (the certified Hausdorff bound of the region)."
    )
    margin_note: str | None = Field(None, description="Why margin is null, or what it is relative to.")
    region_status: Literal["bounded", "empty", "unbounded", "degenerate"] = Field(description="The region's status.")


class Health(_Strict):
    """Liveness or readiness."""

    status: Literal["ok", "ready", "starting"] = Field(description="ok: alive; ready: warmed; starting: not yet.")


# ---------------------------------------------------------------------------- rays (section V of the paper)
class RayStance(_StanceFields):
    """The stance of a ray query: contacts, default mu and weight."""


class RaysRequest(_Strict):
    """Rays from one point: how far the centre of mass can move in each direction before the stance breaks."""

    stance: RayStance = Field(description="The stance.")
    origin: Annotated[list[Coordinate], Field(min_length=2, max_length=2)] | None = Field(
        None, description="The rays' origin [x, y] in metres; default the mean of the contacts' horizontal positions."
    )
    angles: Annotated[list[FiniteFloat], Field(min_length=1, max_length=MAX_RAYS)] | None = Field(
        None, description=f"Ray directions in degrees, counter-clockwise from +x (1 to {MAX_RAYS}); or give step."
    )
    step: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=360.0 / MAX_RAYS, le=360.0)] | None = Field(
        None,
        description=f"Angle step in degrees (0, step, 2 step, ... below 360; default {DEFAULT_STEP:g}, the paper's); "
        f"at least {360.0 / MAX_RAYS:g} so that there are at most {MAX_RAYS} rays.",
    )
    mu_band: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, lt=MU_BAND_MAX)] | None = Field(
        None,
        description="Relative friction band sigma (0 <= sigma < 1): every ray is also solved for every contact's mu "
        "scaled by 1 - sigma and 1 + sigma (distance_lower, distance_upper).",
    )

    @model_validator(mode="after")
    def _angles_or_step(self) -> RaysRequest:
        if self.angles is not None and self.step is not None:
            raise ValueError("give either angles or step, not both")
        return self


RayStatus = Literal["bounded", "unbounded"]


class RayResult(_Strict):
    """One ray: its critical centre-of-mass position and what the contacts do there."""

    angle: float = Field(description="Direction in degrees, as asked.")
    direction: list[float] = Field(description="Unit direction [ux, uy] (dimensionless).")
    status: RayStatus = Field(description="bounded: the ray meets the boundary; unbounded: it never does.")
    distance: float | None = Field(description="Distance in metres from the origin to the critical point; null if unbounded.")
    point: list[float] | None = Field(description="The critical centre-of-mass position [x, y] in metres, or null.")
    type: Literal[1, 2, 3] | None = Field(
        description="Boundary type of the critical point by its contact states (1 tip, 2 slide at two, 3 slide at "
        "three), null at a corner or when unbounded."
    )
    contact_states: list[ContactStateName] | None = Field(description="Each contact's state at the critical point.")
    forces: list[list[float]] | None = Field(description="Contact forces at the critical point [[fx, fy, fz], ...], N.")
    status_lower: RayStatus | None = Field(None, description="With mu_band: the status for mu (1 - sigma); null if the "
                                           "origin does not hold there.")
    distance_lower: float | None = Field(None, description="With mu_band: the distance for mu (1 - sigma), metres.")
    type_lower: Literal[1, 2, 3] | None = Field(None, description="With mu_band: the boundary type for mu (1 - sigma).")
    status_upper: RayStatus | None = Field(None, description="With mu_band: the status for mu (1 + sigma); null if the "
                                           "origin does not hold there.")
    distance_upper: float | None = Field(None, description="With mu_band: the distance for mu (1 + sigma), metres.")
    type_upper: Literal[1, 2, 3] | None = Field(None, description="With mu_band: the boundary type for mu (1 + sigma).")


class RaysBand(_Strict):
    """The friction band of a ray query."""

    mu_scale: list[float] = Field(description="The two factors [1 - sigma, 1 + sigma] (dimensionless).")
    origin_holds: list[bool] = Field(description="Whether the origin balances for mu (1 - sigma) and mu (1 + sigma).")


class RaysResponse(_Strict):
    """Critical centre-of-mass positions along rays from one point (each an exact conic solve)."""

    origin: list[float] = Field(description="The rays' origin [x, y] in metres.")
    origin_holds: bool = Field(description="The body balances with its centre of mass at the origin; if not, rays is empty.")
    rays: list[RayResult] = Field(description="One entry per angle, in the order asked.")
    band: RaysBand | None = Field(None, description="With mu_band: the factors and whether the origin holds at each.")
    note: str | None = Field(description="Why there are no distances, when there are none.")
    solves: int = Field(description="Conic solves used.")
    seconds: float = Field(description="Compute time, seconds.")
