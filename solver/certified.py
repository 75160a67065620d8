r"""The certified polygon shared by both methods: a ring of boundary points with supporting lines.

Either method (support queries, or the paper's analytic curves) hands over the same value, a
:class:`BoundaryRing`: boundary points :math:`p_i` counter-clockwise, each with an outward unit
normal :math:`n_i` whose line :math:`n_i \cdot x = h_i` supports the region, the forces that
hold the body there and each contact's state, and a label for every edge :math:`p_i p_{i+1}`.

The region is convex (Proposition II.1), so between two consecutive points its boundary lies in
the triangle of :math:`p_i`, :math:`p_{i+1}` and the crossing of their supporting lines. The
height of that triangle is the edge's *gap*; the largest gap bounds the Hausdorff distance
between the inner polygon (the points) and the region, and the crossings form the outer polygon.
:func:`certify` computes both, vectorised over the ring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from solver.boundary_pieces import CLIP, BoundaryPiece, boundary_pieces
from solver.contact_state import LIFT_TOL as LIFT_TOL
from solver.contact_state import (
    LIFTED,
    SLIDING,
    STATE_NAMES,
    STICKING,
    Codes,
    point_type,
    point_types,
    state_codes,
)
from solver.contact_state import SLIDE_ABS as SLIDE_ABS
from solver.contact_state import SLIDE_TOL as SLIDE_TOL
from solver.polygon import area, halfplane_polygon, support_vertex
from solver.polygon_ring import ring_polygon
from solver.util import round12, round_fixed

__all__ = [
    "BoundaryPiece",
    "BoundaryRing",
    "CertifiedRegion",
    "CLIP",
    "LIFTED",
    "SLIDING",
    "STATE_NAMES",
    "STICKING",
    "certify",
    "gaps_of",
    "point_types",
    "state_codes",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class BoundaryRing:
    r"""Boundary points of a convex region, counter-clockwise, each with its supporting line.

    Attributes
    ----------
    points
        ``(n, 2)`` boundary points (m).
    normals
        ``(n, 2)`` outward unit normals: :math:`n_i \cdot x \le h_i` holds on the region.
    values
        ``(n,)`` support values :math:`h_i` (m); :math:`n_i \cdot p_i` up to the method's accuracy.
    forces
        ``(n, k, 3)`` contact forces (N) that hold the body at each point.
    states
        ``(n, k)`` contact-state codes (:data:`LIFTED`, :data:`SLIDING`, :data:`STICKING`).
    edge_type
        ``(n,)`` label of the edge ``p_i -> p_{i+1}``: 1, 2, 3, :data:`CLIP`, or 0 (unknown).
    edge_states
        ``(n, k)`` the contact states along that edge, ``-1`` where unknown.
    edge_exact
        ``(n,)`` the edge is a straight piece of the boundary (to the method's accuracy).
    edge_margin
        ``(n,)`` on a type-2 edge, the largest margin of its sticking contact's force in its cone
        along it, relative to the force (:func:`~solver.face_mechanics.face_margins`); NaN elsewhere.
        ``None`` when the method did not compute them.
    """

    points: FloatArray
    normals: FloatArray
    values: FloatArray
    forces: FloatArray
    states: Codes
    edge_type: NDArray[np.int8]
    edge_states: Codes
    edge_exact: NDArray[np.bool_]
    edge_margin: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.points.shape[0])


def certify(ring: BoundaryRing, noise: float) -> tuple[FloatArray, FloatArray]:
    r"""The gap of every edge and the outer polygon's vertices (crossings of consecutive lines).

    ``noise`` (m) is the accuracy of the points and support values; it is added to every gap.
    The gap is also capped by the height of the largest triangle the edge's span allows,
    :math:`|e| \tan(\text{span}/2)/2`, plus ``noise``, because for nearly parallel lines the
    crossing amplifies the values' noise by :math:`1/\sin(\text{span})`. A span of half a turn
    or more certifies nothing (``inf``).

    Examples
    --------
    >>> sq = np.array([[1.0, 0], [0, 1], [-1, 0], [0, -1]])
    >>> nrm = sq.copy()
    >>> r = BoundaryRing(sq, nrm, np.ones(4), np.zeros((4, 1, 3)), np.zeros((4, 1), np.int8),
    ...                  np.zeros(4, np.int8), np.zeros((4, 1), np.int8), np.zeros(4, bool))
    >>> gaps, outer = certify(r, 0.0)
    >>> np.round(gaps, 12).tolist(), np.round(outer, 12).tolist()[0]
    ([0.707106781187, 0.707106781187, 0.707106781187, 0.707106781187], [1.0, 1.0])
    """
    gap, outer, wide = gaps_of(ring.points, ring.normals, ring.values, noise)
    return gap, outer[~wide]


def gaps_of(p: FloatArray, nrm: FloatArray, h: FloatArray, noise: float) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`certify` on plain arrays: the gaps, the crossings and which edges span half a turn or more."""
    n = len(p)
    j = np.arange(1, n + 1) % n
    pa, pb, na, nb, ha, hb = p, p[j], nrm, nrm[j], h, h[j]
    cross = na[:, 0] * nb[:, 1] - na[:, 1] * nb[:, 0]
    dot = na[:, 0] * nb[:, 0] + na[:, 1] * nb[:, 1]
    span = np.arctan2(cross, dot) % (2 * math.pi)
    span = np.where(span > 2 * math.pi - 1e-12, 0.0, span)  # the same direction, up to rounding
    ex, ey = pb[:, 0] - pa[:, 0], pb[:, 1] - pa[:, 1]
    ee = ex * ex + ey * ey
    with np.errstate(invalid="ignore", divide="ignore"):
        qx = (ha * nb[:, 1] - hb * na[:, 1]) / cross
        qy = (na[:, 0] * hb - nb[:, 0] * ha) / cross
        t = np.clip(((qx - pa[:, 0]) * ex + (qy - pa[:, 1]) * ey) / ee, 0.0, 1.0)
    t = np.where(ee > 0, t, 0.0)
    gap = np.hypot(qx - pa[:, 0] - t * ex, qy - pa[:, 1] - t * ey)
    cap = np.sqrt(ee) * np.tan(np.minimum(span, math.pi - 1e-12) / 2) / 2 + noise
    gap = np.where(np.isfinite(gap), np.minimum(gap, cap), cap)
    parallel = span <= 1e-12  # one direction twice: both points lie on its line
    gap = np.where(parallel, np.minimum(np.sqrt(ee), noise), gap)
    wide = span >= math.pi - 1e-12
    gap = np.where(wide, math.inf, gap)
    point = ee <= 0.0  # one point twice (a corner between two pieces): nothing between them
    gap, wide = np.where(point, 0.0, gap) + noise, wide & ~point
    bad = parallel | point | ~np.isfinite(qx) | ~np.isfinite(qy)
    outer = np.where(bad[:, None], pb, np.stack((qx, qy), axis=1))
    return gap, outer, wide


@dataclass(eq=False)
class CertifiedRegion:
    """A region as one method computed it: status, ring, inner and outer polygon and the bound.

    Attributes
    ----------
    status
        ``bounded``, ``empty``, ``unbounded`` or ``degenerate`` (and ``not_applicable`` for a
        method that does not apply, with ``reason``).
    ring
        The boundary ring, or ``None`` when there is no boundary (empty, not applicable).
    polygon, outer_polygon
        The inner polygon (CCW from the lexicographically smallest vertex) and the outer one.
    hausdorff_bound
        Certified Hausdorff distance between :attr:`polygon` and the region the method computes.
    tolerance, converged
        The requested bound and whether it was reached.
    warnings
        Why the bound falls short of the tolerance, when it does.
    extras
        Method-specific fields of the JSON block (``solves``, ``inner_bound_only``, ...).
    outer_lines
        ``(m, 3)`` rows ``(a, b, c)``, meaning ``a x + b y <= c`` (m), when the half-planes are the outer
        polygon's own edges rather than the ring's lines (the *k* > 3 analytic region, whose ring's
        lines support only some triplets' regions); ``None`` otherwise.
    """

    status: str
    scale: float
    weight: float
    ring: BoundaryRing | None = None
    polygon: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    outer_polygon: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    hausdorff_bound: float = math.nan
    tolerance: float = math.nan
    converged: bool = True
    reason: str = ""
    warnings: list[str] = field(default_factory=list)
    clip_box: tuple[float, float, float, float] | None = None
    recession_directions: list[FloatArray] = field(default_factory=list)
    seconds: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)
    outer_lines: FloatArray | None = None
    _pieces: list[BoundaryPiece] | None = field(default=None, repr=False)

    @property
    def solves(self) -> int:
        """Conic solves used (0 for a method without a conic solver)."""
        return int(self.extras.get("solves", 0))

    @property
    def area(self) -> float:
        """Area of the inner polygon (m^2)."""
        return area(self.polygon)

    @property
    def boundary(self) -> list[BoundaryPiece]:
        """The labelled pieces along the ring, counter-clockwise (computed once)."""
        if self._pieces is None:
            self._pieces = [] if self.ring is None else boundary_pieces(self.ring, self.scale, self.tolerance)
        return self._pieces

    def halfplanes(self) -> list[list[float]]:
        """Supporting half-planes ``[a, b, c]`` meaning ``a x + b y <= c``: one per ring point, or :attr:`outer_lines`."""
        if self.outer_lines is not None:
            lines = self.outer_lines
            return [[a, b, c] for (a, b), c in zip(round_fixed(lines[:, :2]), round_fixed(lines[:, 2], self.scale),
                                                    strict=True)]
        if self.ring is None:
            return []
        ab: list[list[float]] = round_fixed(self.ring.normals)
        c: list[float] = round_fixed(self.ring.values, self.scale)
        return [[a, b, cc] for (a, b), cc in zip(ab, c, strict=True)]

    def to_dict(self, detail: str = "full") -> dict[str, Any]:
        """The JSON block of this method.

        ``"summary"`` leaves out the per-vertex forces and states, the outer polygon and the inner
        points of each boundary piece (its type and end points stay).
        """
        out: dict[str, Any] = {"status": self.status}
        if self.status == "not_applicable":
            out["reason"] = self.reason
            return out
        unit = self.scale
        if self.ring is not None and self.status in ("bounded", "unbounded", "degenerate"):
            full = detail == "full"
            out["polygon"] = round_fixed(self.polygon.reshape(-1, 2), unit)
            if full:
                out["outer_polygon"] = round_fixed(self.outer_polygon.reshape(-1, 2), unit)
            out.update(
                halfplanes=self.halfplanes(),
                hausdorff_bound=round12(self.hausdorff_bound),
                tolerance=round12(self.tolerance),
                converged=self.converged,
                area=round12(self.area),
                boundary=[  # a summary gives each piece's end points only
                    {"type": p.type, "contact_states": None if p.contact_states is None else list(p.contact_states),
                     "exact": p.exact, "points": round_fixed(p.points if full else p.points[[0, -1]], unit)}
                    for p in self.boundary
                ],
            )
            if full:
                out["vertices"] = _vertices(self.ring, unit, self.weight)
        elif self.status == "degenerate":
            out["polygon"] = round_fixed(self.polygon.reshape(-1, 2), unit)
        if self.warnings:
            out["warnings"] = list(self.warnings)
        if self.status == "unbounded":
            out["recession_directions"] = round_fixed(np.array(self.recession_directions).reshape(-1, 2))
            assert self.clip_box is not None
            out["clip_box"] = [round12(v) for v in self.clip_box]
        out.update(self.extras)
        out["seconds"] = round12(self.seconds)
        return out


def _vertices(ring: BoundaryRing, unit: float, weight: float) -> list[dict[str, Any]]:
    """Each distinct ring point with its normal, forces, contact states and type."""
    p = ring.points
    if len(p) == 0:  # an unbounded region that misses its clip box
        return []
    step = np.abs(p - p[np.arange(-1, len(p) - 1)]).sum(axis=1)
    step[:1] = np.inf  # the first point always stays; each later one when it is not the one before
    keep = np.flatnonzero(step > 1e-7 * unit)
    if len(keep) == 0:
        keep = np.array([0])
    points = round_fixed(p[keep], unit)
    dirs = round_fixed(ring.normals[keep])
    forces = round_fixed(ring.forces[keep], weight)
    # A boundary has a few distinct state rows: each is named and typed once.
    labels: dict[tuple[int, ...], tuple[list[str], int | None]] = {}
    out = []
    for pt, d, f, row in zip(points, dirs, forces, ring.states[keep].tolist(), strict=True):
        key = tuple(row)
        label = labels.get(key)
        if label is None:
            label = labels[key] = ([STATE_NAMES[c] for c in key], point_type(key) or None)
        out.append({"point": pt, "direction": d, "forces": f, "contact_states": list(label[0]), "type": label[1]})
    return out


def _intersect(region: CertifiedRegion, crossings: FloatArray, eps: float) -> None:
    """Make the outer polygon the intersection of the ring's half-planes where the crossings are not.

    ``crossings[i]`` is where line *i* meets line *i + 1* (or a point of both), so line *i + 1*
    carries the edge from ``crossings[i]`` to ``crossings[i + 1]``. Where every such edge runs
    forward along its line (counter-clockwise), the lines' normals turning by less than half a
    turn each, the crossings are the intersection's vertices. A reversed edge puts its ends
    outside some other line: by noise only (kept, when within ``eps`` of every half-plane), or,
    for two nearly parallel lines that cross far away (their values' noise over the angle between
    them, up to centimetres), by far more. Then the half-planes' own intersection (qhull), around
    the inner polygon's centroid; the gaps were capped there, the polygon was not.
    """
    assert region.ring is not None
    n, h = region.ring.normals, region.ring.values
    m = len(n)
    if len(crossings) == m >= 3:
        step = np.concatenate((crossings[1:], crossings[:1])) - crossings  # along line i + 1
        ahead = np.concatenate((n[1:], n[:1]))
        back = np.flatnonzero(step[:, 1] * ahead[:, 0] - step[:, 0] * ahead[:, 1] < 0.0)
        if len(back) == 0:
            return
        ends = crossings[np.concatenate((back, (back + 1) % m))]
        if float((ends @ n.T - h).max()) <= eps:
            return
    try:
        region.outer_polygon = halfplane_polygon(n, h, region.polygon.mean(axis=0))
    except (ValueError, RuntimeError):  # qhull: the centroid on a line within rounding; keep the crossings
        pass


#: Up to this many point-line pairs :func:`_inconsistency` compares them all; past it, through the hull.
_DENSE = 1 << 16


def _inconsistency(ring: BoundaryRing) -> float:
    r"""How far (m) the ring's points lie beyond its lines at most: :math:`\max_{i,j} n_j\cdot p_i - h_j` (0 at best).

    Each point is a boundary point and each line supports the region, to the method's accuracy,
    so no point lies beyond any line by more than twice that; the certificate reads only
    consecutive lines. A point past another line by more shows answers that far off: on a random
    tame stance at 3e-7 of the diameter, whose region is one contact's own point, the default
    solve along one direction returned a point 7.3e-6 m (15 times its accuracy) to the side,
    beyond the line of the query along that side, its forces in their cones to 4e-9.

    The largest :math:`n_j\cdot p_i` over the points is the support function of their convex
    hull: past :data:`_DENSE` pairs (a ring of 4000 points at the cap of solves: 50-120 ms over
    all pairs) each line's normal is placed among the hull's edge normals by a binary search
    (:func:`~solver.polygon.support_vertex`).
    """
    p, n, h = ring.points, ring.normals, ring.values
    ok = np.all(np.isfinite(n), axis=1) & np.isfinite(h)
    n, h = n[ok], h[ok]
    if len(p) == 0 or len(n) == 0:
        return 0.0
    if len(p) * len(n) > _DENSE and len(p) >= 3:
        try:
            v = p[ConvexHull(p).vertices]  # counter-clockwise
        except QhullError:  # the points on one line: few enough to compare them all
            v = None
        if v is not None:
            top = v[support_vertex(v, n, np.arctan2(n[:, 1], n[:, 0]))]
            return max(float(np.max(np.einsum("ij,ij->i", n, top) - h)), 0.0)
    return max(float(np.max(p @ n.T - h)), 0.0)


def finish(region: CertifiedRegion, gaps: FloatArray, outer: FloatArray, floor: float, eps: float,
           limit: str = "") -> None:
    """Set the polygons, the bound, ``converged`` and the warnings of a region from its ring's gaps.

    ``floor`` (m) is what the method can certify at best; a tolerance below it is answered with
    the bound reached, ``converged`` false and a warning, never an error. Ring points within
    ``eps`` (m) of the segment between their neighbours are dropped from the polygon, so ``eps``
    is added to the bound. ``limit`` says which budget stopped the method, if one did.
    """
    assert region.ring is not None
    region.polygon = ring_polygon(region.ring.points, eps)
    region.outer_polygon = ring_polygon(outer, eps) if len(outer) else outer.reshape(-1, 2)
    if len(region.polygon) >= 3 and np.all(np.isfinite(gaps)):
        _intersect(region, outer, eps)
    region.hausdorff_bound = float(np.max(gaps, initial=0.0)) + eps
    off = _inconsistency(region.ring)
    if off > 2 * eps:
        region.hausdorff_bound += off
        region.warnings.append(
            f"the method's boundary points lie up to {off:.3g} m beyond one another's supporting lines (answers "
            f"less accurate than {eps:.3g} m on this stance); the bound includes that")
    region.converged = region.hausdorff_bound <= region.tolerance
    if region.converged:
        return
    reached = f"the bound reached is {region.hausdorff_bound:.3g} m"
    if region.tolerance < floor:
        region.warnings.append(
            f"the tolerance {region.tolerance:.3g} m is below what this method can certify for this stance "
            f"(about {floor:.3g} m, its numerical accuracy at the stance's scale); {reached}")
    elif limit:
        region.warnings.append(f"stopped at {limit} before the tolerance {region.tolerance:.3g} m; {reached}")
    else:
        region.warnings.append(f"could not refine further towards the tolerance {region.tolerance:.3g} m; {reached}")
