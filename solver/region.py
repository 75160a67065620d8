r"""The feasible COM region :math:`\tilde{\mathcal R}` from adaptive support queries.

:math:`\tilde{\mathcal R}` is convex (Proposition II.1), so it is pinned between the inner
polygon (hull of support points) and the outer polygon (intersection of the supporting
half-planes :math:`d \cdot \tilde x \le h(d)`). Between two queried directions the true
boundary lies in the triangle of the two support points and the intersection of their
supporting lines; its height is the *gap*. The adaptive loop queries the outward normal of the
edge with the largest gap until every gap is at most the tolerance, so the reported
``hausdorff_bound`` is a certificate: the Hausdorff distance between the inner and outer
polygons, hence between the inner polygon and :math:`\tilde{\mathcal R}`.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.boundary import boundary_pieces, boundary_type
from solver.errors import SolverFailure, StanceError
from solver.socp import SupportResult, SupportSolver, SupportStatus, classify
from solver.stance import Stance
from solver.util import _r, round_fixed

__all__ = ["Region", "SocpRegion", "compute_region", "support_region", "canonical_polygon"]

FloatArray = NDArray[np.float64]

#: Directions of the first pass (radians); fixed so results are reproducible.
INITIAL_DIRECTIONS = 8
#: Clip box half-width for unbounded regions, in stance diameters around the contacts.
CLIP_DIAMETERS = 10.0
#: Upper bound on support queries for one region.
MAX_SOLVES = 4000
#: A query whose support point lies within this many stance scales of the edge it was aimed at
#: confirms that edge as an exact boundary piece (well above Clarabel's ~1e-9 accuracy).
EXACT_TOL = 1e-7
#: Rounds of label settling, and the chord length (in tolerances) worth a query.
SETTLE_ROUNDS = 3
SETTLE_LENGTH = 10.0
#: Accuracy of a support value, in stance scales (Clarabel's tolerances are 1e-8).
NOISE = 1e-8
METHODS = ("both", "socp", "analytic")
#: Above this many contacts the analytic triplet hull (C(k, 3) regions, ~10 ms each) is skipped.
ANALYTIC_MAX_CONTACTS = 8


def _pt(p: Any) -> list[float]:
    return [_r(float(p[0])), _r(float(p[1]))]


def canonical_polygon(points: FloatArray) -> FloatArray:
    """Convex hull of points, counter-clockwise from the lexicographically smallest vertex.

    Degenerate inputs give the extreme points: one point, or a segment's two end points.

    Examples
    --------
    >>> canonical_polygon(np.array([[1.0, 1], [0, 0], [1, 0], [0, 1], [0.5, 0.5]])).tolist()
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64)
    pts = np.unique(pts, axis=0)
    if len(pts) >= 3:
        span = float(np.max(np.ptp(pts, axis=0)))
        try:
            hull = ConvexHull(pts)
            if hull.volume > 1e-14 * span**2:
                return _start_lexicographic(pts[hull.vertices], 1e-12 * max(span, 1e-300))
        except QhullError:
            pass
    if len(pts) == 1:
        return pts
    d = pts - pts.mean(axis=0)
    u = np.linalg.svd(d, full_matrices=False)[2][0]
    proj = d @ u
    ends = pts[[int(np.argmin(proj)), int(np.argmax(proj))]]
    return np.asarray(ends[np.lexsort((ends[:, 1], ends[:, 0]))])


def _ring_polygon(points: FloatArray, eps: float) -> FloatArray:
    """The inner polygon of support points: repeats and collinear points dropped, one pass.

    Support points in direction order already form a convex CCW ring, so a stack walk that
    pops any point lying on the segment from its predecessor to its successor keeps exactly
    the corners. Fewer than three corners: :func:`canonical_polygon` (a point or a segment).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) < 3:
        return canonical_polygon(p) if len(p) else p
    pts = p.tolist()

    def between(a: list[float], m: list[float], c: list[float]) -> bool:
        ex, ey = c[0] - a[0], c[1] - a[1]
        rx, ry = m[0] - a[0], m[1] - a[1]
        ee = ex * ex + ey * ey
        if rx * rx + ry * ry <= eps * eps:  # a repeat of a
            return True
        along = rx * ex + ry * ey
        return abs(ex * ry - ey * rx) <= eps * math.sqrt(ee) and 0 <= along <= ee

    stack: list[list[float]] = []
    for q in pts + pts[:2]:  # wrap round so the first points are judged against the last
        while len(stack) >= 2 and between(stack[-2], stack[-1], q):
            stack.pop()
        if stack and (stack[-1][0] - q[0]) ** 2 + (stack[-1][1] - q[1]) ** 2 <= eps * eps:
            continue
        stack.append(q)
    ring = stack
    # The wrap-around appended copies of the first corners: keep one lap.
    first = ring[0]
    for i in range(1, len(ring)):
        if (ring[i][0] - first[0]) ** 2 + (ring[i][1] - first[1]) ** 2 <= eps * eps:
            ring = ring[:i]
            break
    while len(ring) >= 3 and between(ring[-1], ring[0], ring[1]):  # the walk's start is judged last
        ring = ring[1:]
    out = np.array(ring, dtype=np.float64)
    if len(out) < 3:
        return canonical_polygon(p)
    return _start_lexicographic(out, eps)


def _polygons(ring: list[SupportResult], outer: FloatArray, scale: float) -> tuple[FloatArray, FloatArray]:
    """The inner polygon (of the ring's support points) and the outer one (of its line crossings)."""
    eps = EXACT_TOL * scale
    return _ring_polygon(np.array([r.point for r in ring]), eps), _ring_polygon(outer, eps)


def _start_lexicographic(p: FloatArray, eps: float) -> FloatArray:
    """Rotate a ring to start at its lexicographically smallest vertex, ties within eps."""
    key_x = np.round(p[:, 0] / eps) if eps > 0 else p[:, 0]
    start = int(np.lexsort((p[:, 1], key_x))[0])
    return np.asarray(np.roll(p, -start, axis=0))


def _width(poly: FloatArray) -> float:
    """Minimum width of a convex polygon over its edge directions (0 for a point or segment)."""
    if len(poly) < 3:
        return 0.0
    e = np.roll(poly, -1, axis=0) - poly
    length = np.hypot(e[:, 0], e[:, 1])
    keep = length > 0
    e, length, base = e[keep], length[keep], poly[keep]
    rel = poly[None, :, :] - base[:, None, :]
    dist = np.abs(rel[:, :, 0] * e[:, None, 1] - rel[:, :, 1] * e[:, None, 0]) / length[:, None]
    return float(dist.max(axis=1).min())


@dataclass
class SocpRegion:
    """The region as computed by support queries (the ``socp`` block of :meth:`Region.to_dict`)."""

    status: str
    results: list[SupportResult] = field(default_factory=list)
    exact: dict[int, SupportResult | None] = field(default_factory=dict)
    polygon: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    outer_polygon: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    hausdorff_bound: float = math.nan
    tolerance: float = math.nan
    converged: bool = True
    recession_directions: list[FloatArray] = field(default_factory=list)
    clip_box: tuple[float, float, float, float] | None = None
    solves: int = 0
    seconds: float = 0.0
    _json: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    _solver: SupportSolver | None = field(default=None, repr=False, compare=False)

    def add_directions(self, directions: list[FloatArray]) -> None:
        """Query more directions and fold them into the region (the bound can only shrink).

        Used to settle the label of a boundary piece that a sampled chord may hide: the query
        along the piece's normal answers with that face and its contact states.
        """
        if self._solver is None or self.status not in ("bounded", "unbounded") or not directions:
            return
        before = self._solver.solves
        new = [_query_checked(self._solver, np.asarray(d, dtype=np.float64)) for d in directions]
        ring = sorted(self.results + [r for r in new if r.status is SupportStatus.OPTIMAL],
                      key=lambda r: _angle(r.direction))
        self.results = ring
        self.exact, self.hausdorff_bound, outer = _certify(ring, self._solver.scale)
        self.polygon, self.outer_polygon = _polygons(ring, outer, self._solver.scale)
        self.converged = self.hausdorff_bound <= self.tolerance
        self.solves += self._solver.solves - before
        self._json = None

    @property
    def area(self) -> float:
        """Area of the inner polygon (m^2)."""
        p = self.polygon
        if len(p) < 3:
            return 0.0
        x, y = p[:, 0], p[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def halfplanes(self, unit: float = 1.0) -> list[list[float]]:
        """Supporting half-planes ``[a, b, c]`` meaning ``a x + b y <= c``, by direction angle."""
        rows = np.array([(r.direction[0], r.direction[1], r.value) for r in self.results]).reshape(-1, 3)
        ab: list[list[float]] = round_fixed(rows[:, :2])
        c: list[float] = round_fixed(rows[:, 2], unit)
        return [[a, b, cc] for (a, b), cc in zip(ab, c, strict=True)]

    def to_dict(self, stance: Stance) -> dict[str, Any]:
        """JSON of the SOCP region (computed once: the region is not changed after it is built)."""
        if self._json is None:
            self._json = self._to_dict(stance)
        return self._json

    def _to_dict(self, stance: Stance) -> dict[str, Any]:
        out: dict[str, Any] = {"status": self.status}
        if self.status in ("bounded", "unbounded", "degenerate"):
            keep: list[SupportResult] = []
            eps = EXACT_TOL * stance.scale
            for r in self.results:
                assert r.point is not None
                if keep and abs(keep[-1].point[0] - r.point[0]) + abs(keep[-1].point[1] - r.point[1]) <= eps:  # type: ignore[index]
                    continue
                keep.append(r)
            unit = stance.scale
            points = round_fixed([r.point for r in keep], unit)
            dirs = round_fixed([r.direction for r in keep])
            forces = round_fixed([r.forces for r in keep], stance.weight)
            vertices = [
                {
                    "point": p,
                    "direction": d,
                    "forces": f,
                    "contact_states": [s.value for s in r.states],
                    "type": boundary_type(r.states),
                }
                for p, d, f, r in zip(points, dirs, forces, keep, strict=True)
            ]
            out.update(
                polygon=round_fixed(self.polygon.reshape(-1, 2), unit),
                outer_polygon=round_fixed(self.outer_polygon.reshape(-1, 2), unit),
                halfplanes=self.halfplanes(unit),
                hausdorff_bound=_r(self.hausdorff_bound),
                tolerance=_r(self.tolerance),
                converged=self.converged,
                area=_r(self.area),
                boundary=boundary_pieces(self.results, self.exact, self.clip_box, stance.scale, self.tolerance),
                vertices=vertices,
            )
        if self.status == "unbounded":
            out["recession_directions"] = [_pt(r) for r in self.recession_directions]
            assert self.clip_box is not None
            out["clip_box"] = [_r(v) for v in self.clip_box]
        out["solves"] = self.solves
        out["seconds"] = _r(self.seconds)
        return out


@dataclass
class Region:
    r"""The answer for one stance: status, dimension, classification and the computed regions.

    Attributes
    ----------
    status
        ``bounded``, ``empty``, ``unbounded`` or ``degenerate`` (no interior; see ``dimension``).
    dimension
        0, 1 or 2 (``None`` when empty).
    stance
        The stance.
    socp
        The support-query region, or ``None`` for ``method="analytic"``.
    analytic, crosscheck
        JSON blocks of the analytic method and the comparison, when computed.
    """

    status: str
    dimension: int | None
    stance: Stance
    socp: SocpRegion | None
    analytic: dict[str, Any] | None = None
    crosscheck: dict[str, Any] | None = None
    seconds: float = 0.0

    @property
    def polygon(self) -> FloatArray:
        """The region's polygon (CCW, m): the SOCP inner polygon, else the analytic one."""
        if self.socp is not None:
            return self.socp.polygon
        if self.analytic is not None and "polygon" in self.analytic:
            return np.asarray(self.analytic["polygon"], dtype=np.float64).reshape(-1, 2)
        return np.zeros((0, 2))

    def to_dict(self) -> dict[str, Any]:
        """The JSON that the CLI prints and the HTTP service returns."""
        out: dict[str, Any] = {
            "status": self.status,
            "dimension": self.dimension,
            "stance": self.stance.classification(),
        }
        if self.socp is not None:
            out["socp"] = self.socp.to_dict(self.stance)
        if self.analytic is not None:
            out["analytic"] = self.analytic
        if self.crosscheck is not None:
            out["crosscheck"] = self.crosscheck
        out["seconds"] = _r(self.seconds)
        return out


# ---------------------------------------------------------------------- adaptive loop
def _angle(d: FloatArray) -> float:
    return math.atan2(float(d[1]), float(d[0])) % (2 * math.pi)


def _gap(a: tuple[float, ...], b: tuple[float, ...], noise: float = 0.0) -> tuple[float, float, float]:
    """Gap of the interval between nodes ``(angle, dx, dy, h, px, py)``, and the outer vertex.

    The gap is the distance from the supporting lines' intersection to the segment between
    the two support points: an upper bound on how far the true boundary can be from it.
    ``noise`` is the accuracy of the support values (m).
    """
    ta, dax, day, ha, pax, pay = a
    tb, dbx, dby, hb, pbx, pby = b
    span = (tb - ta) % _TWO_PI
    if span >= math.pi - 1e-12:
        return math.inf, math.nan, math.nan
    ex, ey = pbx - pax, pby - pay
    if span <= 1e-12:  # one direction twice: both points lie on its line
        return 0.0, pbx, pby
    det = dax * dby - day * dbx
    qx = (ha * dby - hb * day) / det
    qy = (dax * hb - dbx * ha) / det
    ee = ex * ex + ey * ey
    t = 0.0 if ee == 0.0 else min(1.0, max(0.0, ((qx - pax) * ex + (qy - pay) * ey) / ee))
    gap = math.hypot(qx - pax - t * ex, qy - pay - t * ey)
    # The triangle over the edge has base |e| and base angles summing to the span, so its height
    # is at most |e| tan(span / 2) / 2; for nearly parallel lines this caps the solver's noise
    # divided by sin(span), which the intersection above would otherwise amplify.
    cap = math.sqrt(ee) * math.tan(span / 2) / 2 + noise
    return min(gap, cap), qx, qy


_TWO_PI = 2 * math.pi


def _node(r: SupportResult) -> tuple[float, ...]:
    assert r.point is not None
    d = r.direction
    return (_angle(d), float(d[0]), float(d[1]), r.value, float(r.point[0]), float(r.point[1]))


def _query_checked(solver: SupportSolver, direction: FloatArray) -> SupportResult:
    """A query, retried at two slightly rotated directions if Clarabel fails."""
    r = solver.query(direction)
    for nudge in (1e-7, -1e-7):
        if r.status is not SupportStatus.FAILED:
            return r
        c, s = math.cos(nudge), math.sin(nudge)
        r = solver.query(np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]]))
    if r.status is SupportStatus.FAILED:
        raise SolverFailure(
            f"Clarabel failed on the support query in direction {direction.tolist()} after retries; "
            "the stance may be badly conditioned (check for near-duplicate contacts or extreme mu)"
        )
    return r


def _refine(
    solver: SupportSolver, first: list[SupportResult], tol: float, max_solves: int
) -> tuple[list[SupportResult], dict[int, SupportResult | None], float, FloatArray, bool]:
    """Refine until every gap <= tol.

    Returns the results in angle order, the exact intervals (position -> the query whose
    supporting line carries that edge), the certified bound, the outer polygon's vertices
    and whether the tolerance was reached.
    """
    res = sorted(first, key=lambda r: _angle(r.direction))
    nodes = [_node(r) for r in res]
    nxt = list(range(1, len(res))) + [0]
    noise = NOISE * solver.scale
    heap = [(-_gap(nodes[i], nodes[nxt[i]], noise)[0], i, nxt[i]) for i in range(len(res))]
    heapq.heapify(heap)
    converged = True
    while heap:
        negg, a, b = heap[0]
        if nxt[a] != b:
            heapq.heappop(heap)
            continue
        if -negg <= tol:
            break
        if solver.solves >= max_solves:
            converged = False
            break
        heapq.heappop(heap)
        ta, _, _, _, pax, pay = nodes[a]
        tb, _, _, _, pbx, pby = nodes[b]
        span = (tb - ta) % _TWO_PI
        theta = ta + span / 2
        ex, ey = pbx - pax, pby - pay
        if math.hypot(ex, ey) > 1e-12 * solver.scale:
            cand = math.atan2(-ex, ey) % _TWO_PI  # outward normal of the CCW edge
            if 1e-9 < (cand - ta) % _TWO_PI < span - 1e-9:
                theta = cand
        d = np.array([math.cos(theta), math.sin(theta)])
        r = _query_checked(solver, d)
        if r.status is not SupportStatus.OPTIMAL:  # boundedness was settled by the first pass
            raise SolverFailure(f"support query in direction {d.tolist()} returned {r.status.value} during refinement")
        m = _insert(res, nodes, nxt, a, r)
        heapq.heappush(heap, (-_gap(nodes[a], nodes[m], noise)[0], a, m))
        heapq.heappush(heap, (-_gap(nodes[m], nodes[b], noise)[0], m, b))
    if converged:
        _settle_labels(solver, res, nodes, nxt, tol, max_solves)
    ring = [res[i] for i in _ring_order(nxt)]
    exact, bound, outer = _certify(ring, solver.scale)
    return ring, exact, bound, outer, converged


def _ring_order(nxt: list[int]) -> list[int]:
    """Node indices around the ring from node 0, following the ``nxt`` links."""
    order, i = [0], nxt[0]
    while i != 0:
        order.append(i)
        i = nxt[i]
    return order


def _insert(res: list[SupportResult], nodes: list[tuple[float, ...]], nxt: list[int], a: int, r: SupportResult) -> int:
    """Link a new support result into the ring after node ``a``; returns its index."""
    m = len(res)
    res.append(r)
    nodes.append(_node(r))
    nxt.append(nxt[a])
    nxt[a] = m
    return m


def _settle_labels(
    solver: SupportSolver,
    res: list[SupportResult],
    nodes: list[tuple[float, ...]],
    nxt: list[int],
    tol: float,
    max_solves: int,
) -> None:
    """Query the normal of each long edge whose label the sampling left open.

    That is a curved chord between points of different types (a transition, or a straight
    piece hidden between a corner and a curve), or a straight edge with no face point to
    label it. The query along the edge's normal either lands on its face (the piece becomes
    exact, labelled by that face point's states) or finds a point between. A few rounds
    localise each transition.
    """
    etol = _exact_tol(solver.scale)
    for _ in range(SETTLE_ROUNDS):
        order = _ring_order(nxt)
        ring_nodes = [nodes[i] for i in order]
        carry_next, carry_prev = _lines_carry(ring_nodes, etol)
        m = len(order)
        face = [carry_next[i] and carry_prev[i] for i in range(m)]
        classify(res)
        todo = []
        for pos in range(m):
            j = (pos + 1) % m
            na, nb = ring_nodes[pos], ring_nodes[j]
            if math.hypot(nb[4] - na[4], nb[5] - na[5]) <= SETTLE_LENGTH * tol:
                continue
            ra, rb = res[order[pos]], res[order[j]]
            if carry_next[pos] or carry_prev[j]:
                ask = not (face[pos] or face[j] or ra.states == rb.states)
            else:
                ask = ra.states != rb.states  # different types, or one type's different states
            if ask:
                todo.append(order[pos])
        if not todo or solver.solves + len(todo) > max_solves:
            return
        for a in todo:
            b = nxt[a]
            ex, ey = nodes[b][4] - nodes[a][4], nodes[b][5] - nodes[a][5]
            theta = math.atan2(-ex, ey) % _TWO_PI
            span = (nodes[b][0] - nodes[a][0]) % _TWO_PI
            if not 0 < (theta - nodes[a][0]) % _TWO_PI < span:
                continue
            r = _query_checked(solver, np.array([math.cos(theta), math.sin(theta)]))
            if r.status is not SupportStatus.OPTIMAL:
                continue
            _insert(res, nodes, nxt, a, r)


def _exact_tol(scale: float) -> float:
    """How close to a supporting line an edge must be to count as an exact piece (m).

    A fixed fraction of the stance, not of the tolerance: near a smooth junction a curve is
    within a loose tolerance of its tangent, and must not pass for a straight piece.
    """
    return EXACT_TOL * scale


def _lines_carry(nodes: list[tuple[float, ...]], etol: float) -> tuple[list[bool], list[bool]]:
    """For each node: whether its supporting line carries the next node, and the previous one."""
    a = np.array(nodes)
    d, h, p = a[:, 1:3], a[:, 3], a[:, 4:6]
    nxt = h - np.einsum("ij,ij->i", d, np.roll(p, -1, axis=0)) <= etol
    prv = h - np.einsum("ij,ij->i", d, np.roll(p, 1, axis=0)) <= etol
    return nxt.tolist(), prv.tolist()


def _certify(
    ring: list[SupportResult], scale: float
) -> tuple[dict[int, SupportResult | None], float, FloatArray]:
    """Exact edges, the certified bound and the outer polygon of a ring of support results.

    An edge is exact (a straight piece of the true boundary) when one end's supporting line
    carries the other end. Its label comes from a face point: a support point whose line
    carries both its neighbours (the answer to a query along that face's normal); failing
    that, from two ends that agree; otherwise it is straight but unlabelled (``None``).
    """
    nodes = [_node(r) for r in ring]
    noise = NOISE * scale
    n = len(ring)
    classify(ring)
    exact: dict[int, SupportResult | None] = {}
    outer, bound = [], 0.0
    carry_next, carry_prev = _lines_carry(nodes, _exact_tol(scale))
    face = [carry_next[i] and carry_prev[i] for i in range(n)]
    for pos in range(n):
        j = (pos + 1) % n
        g, qx, qy = _gap(nodes[pos], nodes[j], noise)
        if math.isfinite(qx):
            outer.append((qx, qy))
        if carry_next[pos] or carry_prev[j]:
            ra, rb = ring[pos], ring[j]
            exact[pos] = ra if face[pos] else rb if face[j] else ra if ra.states == rb.states else None
            g = 0.0
        bound = max(bound, g)
    return exact, bound, np.array(outer).reshape(-1, 2)


def support_region(
    stance: Stance, tolerance: float | None = None, directions: int | None = None, max_solves: int = MAX_SOLVES
) -> SocpRegion:
    r"""Compute :math:`\\tilde{\\mathcal R}` by support queries (the SOCP method).

    Parameters
    ----------
    stance
        The stance.
    tolerance
        Target Hausdorff bound in metres (default ``1e-4`` times the stance diameter).
    directions
        If given, query exactly this many uniform directions (no refinement); the bound is
        then whatever those directions certify.
    max_solves
        Safety cap on the number of queries; if reached, ``converged`` is false.

    Returns
    -------
    SocpRegion

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> reg = support_region(st)
    >>> reg.status, round(reg.area, 6), reg.hausdorff_bound <= 1e-4
    ('bounded', 0.5, True)
    """
    t0 = time.perf_counter()
    tol = 1e-4 * stance.diameter if tolerance is None else float(tolerance)
    if not tol > 0 or not math.isfinite(tol):
        raise StanceError(f"tolerance must be a positive number of metres, got {tolerance}", "/tolerance")
    n0 = INITIAL_DIRECTIONS if directions is None else int(directions)
    if n0 < 3:
        raise StanceError(f"directions must be at least 3, got {directions}", "/directions")
    cap = max_solves if directions is None else n0
    angles = 2 * math.pi * np.arange(n0) / n0
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    solver = SupportSolver(stance)
    first = [_query_checked(solver, dirs[0])]
    if first[0].status is SupportStatus.INFEASIBLE:
        return SocpRegion("empty", solves=solver.solves, tolerance=tol, seconds=time.perf_counter() - t0)
    first += [_query_checked(solver, d) for d in dirs[1:]]
    rays = [r.ray for r in first if r.status is SupportStatus.UNBOUNDED and r.ray is not None]
    unbounded = any(r.status is SupportStatus.UNBOUNDED for r in first)
    solves = 0
    box = None
    if unbounded:
        solves = solver.solves
        half = CLIP_DIAMETERS * stance.diameter
        c = stance.centroid
        box = (float(c[0] - half), float(c[1] - half), float(c[0] + half), float(c[1] + half))
        solver = SupportSolver(stance, box=half)
        first = [_query_checked(solver, d) for d in dirs]
    ring, exact, bound, outer, converged = _refine(solver, first, tol, cap - solves if directions is None else 0)
    polygon, outer_polygon = _polygons(ring, outer, stance.scale)
    region = SocpRegion(
        "unbounded" if unbounded else "bounded",
        results=ring,
        exact=exact,
        polygon=polygon,
        outer_polygon=outer_polygon,
        hausdorff_bound=bound,
        tolerance=tol,
        converged=bound <= tol,
        recession_directions=_dedupe_rays(rays),
        clip_box=box,
        solves=solves + solver.solves,
        _solver=solver,
    )
    if not unbounded and _width(polygon) <= tol:
        # No interior at this tolerance: report the point or the segment, not a sliver.
        region.status = "degenerate"
        ends = canonical_polygon(polygon)
        if len(ends) > 2:
            ends = canonical_polygon(ends[[0, int(np.argmax(np.linalg.norm(ends - ends[0], axis=1)))]])
        if len(ends) == 2 and np.linalg.norm(ends[1] - ends[0]) <= tol:
            ends = ends.mean(axis=0, keepdims=True)
        region.polygon = np.asarray(ends)
    region.seconds = time.perf_counter() - t0
    return region


def _dedupe_rays(rays: list[FloatArray]) -> list[FloatArray]:
    out: list[FloatArray] = []
    for r in sorted(rays, key=_angle):
        if not out or abs(((_angle(r) - _angle(out[-1]) + math.pi) % (2 * math.pi)) - math.pi) > 1e-6:
            out.append(r)
    return out


def _dimension(socp: SocpRegion) -> int | None:
    if socp.status == "empty":
        return None
    width = _width(socp.polygon)
    if width > socp.tolerance:
        return 2
    p = socp.polygon
    extent = float(np.max(np.linalg.norm(p - p[0], axis=1))) if len(p) else 0.0
    return 1 if extent > socp.tolerance else 0


def compute_region(
    stance: Stance | Mapping[str, Any],
    tolerance: float | None = None,
    directions: int | None = None,
    method: str | None = None,
) -> Region:
    r"""Compute the feasible COM region :math:`\\tilde{\\mathcal R}` of a stance.

    Parameters
    ----------
    stance
        A :class:`~solver.stance.Stance`, or the request's JSON object (its ``tolerance``,
        ``directions`` and ``method`` are used when the arguments are not given).
    tolerance
        Target certified Hausdorff bound in metres (default ``1e-4`` x the stance diameter).
    directions
        Sample this many uniform directions instead of refining adaptively.
    method
        ``"both"`` (default where the analytic method applies), ``"socp"`` or ``"analytic"``.

    Returns
    -------
    Region
        Never ``None``: an empty, unbounded or degenerate region is a valid answer.

    Raises
    ------
    StanceError
        Invalid stance or options.
    SolverFailure
        Clarabel could not answer some direction even after a retry.

    Examples
    --------
    >>> reg = compute_region({"contacts": [{"position": [x, y, 0.0], "normal": [0, 0, 1]}
    ...                                    for x, y in [(0, 0), (1, 0), (0, 1)]], "mu": 0.5}, method="socp")
    >>> reg.status, reg.dimension, reg.polygon.round(6).tolist()
    ('bounded', 2, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    """
    t0 = time.perf_counter()
    if not isinstance(stance, Stance):
        if tolerance is None and stance.get("tolerance") is not None:
            tolerance = stance["tolerance"]
        if directions is None and stance.get("directions") is not None:
            directions = stance["directions"]
        if method is None and stance.get("method") is not None:
            method = stance["method"]
        stance = Stance.from_dict(stance)
    if method is None:
        method = "both"
    if method not in METHODS:
        raise StanceError(f"method must be one of {list(METHODS)}, got {method!r}", "/method")
    if directions is not None and (isinstance(directions, bool) or not isinstance(directions, int)):
        raise StanceError(f"directions must be an integer, got {directions!r}", "/directions")
    if tolerance is not None and (isinstance(tolerance, bool) or not isinstance(tolerance, (int, float))):
        raise StanceError(f"tolerance must be a number of metres, got {tolerance!r}", "/tolerance")
    socp = None
    if method in ("both", "socp"):
        socp = support_region(stance, tolerance, directions)
    analytic = crosscheck = None
    if method in ("both", "analytic"):
        analytic, crosscheck = _analytic_blocks(stance, socp, method)
    if socp is not None:
        status, dim = socp.status, _dimension(socp)
    else:
        assert analytic is not None
        status = analytic.get("status", "not_applicable")
        if status == "not_applicable":
            raise StanceError(f"the analytic method does not apply: {analytic.get('reason')}", "/method")
        poly = np.asarray(analytic.get("polygon", []), dtype=np.float64).reshape(-1, 2)
        dim = None if status == "empty" else 2 if len(poly) >= 3 else max(len(poly) - 1, 0)
    return Region(status, dim, stance, socp, analytic, crosscheck, time.perf_counter() - t0)


def _analytic_blocks(
    stance: Stance, socp: SocpRegion | None, method: str
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The ``analytic`` block and, beside an SOCP region, the ``crosscheck`` block."""
    from solver.analytic import analytic_region
    from solver.crosscheck import crosscheck

    if stance.k > ANALYTIC_MAX_CONTACTS:
        reason = (
            f"the analytic method takes the hull of all C(k, 3) triplet regions (section VI); "
            f"it is limited to {ANALYTIC_MAX_CONTACTS} contacts (got {stance.k})"
        )
        block = {"status": "not_applicable", "reason": reason}
        return block, (None if socp is None else dict(block))
    analytic = analytic_region(stance).to_dict()
    if socp is None:
        return analytic, None
    check = crosscheck(socp.to_dict(stance), analytic, socp.tolerance)
    mismatches = check.get("label_mismatches") or []
    if mismatches:
        # A sampled SOCP chord takes its end points' label and can hide a short straight piece.
        # Ask the SOCP itself along the analytic piece's normal there; its answer decides.
        socp.add_directions(_normals_near(analytic, [m["point"] for m in mismatches]))
        check = crosscheck(socp.to_dict(stance), analytic, socp.tolerance)
        check["resolved_by_queries"] = len(mismatches)
    return analytic, check


def _normals_near(block: dict[str, Any], points: list[list[float]]) -> list[FloatArray]:
    """Outward normals of a CCW boundary's segments nearest to each point (deduplicated)."""
    segs = [
        (np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
        for piece in block.get("boundary", [])
        for a, b in zip(piece["points"][:-1], piece["points"][1:], strict=True)
        if a != b
    ]
    out: list[FloatArray] = []
    for p in points:
        q = np.asarray(p, dtype=np.float64)
        best, normal = math.inf, None
        for a, b in segs:
            e = b - a
            t = min(1.0, max(0.0, float((q - a) @ e / (e @ e))))
            dist = float(np.linalg.norm(q - a - t * e))
            if dist < best:
                best, normal = dist, np.array([e[1], -e[0]]) / math.hypot(e[0], e[1])
        if normal is not None and all(abs(_angle(normal) - _angle(o)) > 1e-9 for o in out):
            out.append(normal)
    return out
