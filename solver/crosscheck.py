r"""Compare the SOCP region with the analytic region of :mod:`solver.analytic`.

Both sides are given as the JSON blocks of :meth:`Region.to_dict()["socp"]` and
:meth:`AnalyticRegion.to_dict`: ``polygon`` (CCW), ``boundary`` pieces with ``type`` and
``points``, and ``hausdorff_bound`` (SOCP) / ``sampling_error`` (analytic).
:func:`socp_reference_block` builds such an SOCP block from plain support queries, for tests.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LineString, Point, Polygon

from solver.boundary import boundary_type
from solver.socp import ContactState, SupportSolver, SupportStatus
from solver.stance import Stance

__all__ = ["crosscheck", "socp_reference_block", "state_type"]

FloatArray = NDArray[np.float64]


def state_type(states: Any) -> int | None:
    """Boundary type implied by contact states: 1 lifted -> 1, 2 sliding + 1 sticking -> 2, 3 sliding -> 3.

    Examples
    --------
    >>> state_type(["sliding", "sticking", "sliding"]), state_type(["lifted", "sticking", "sliding"])
    (2, 1)
    """
    s = [ContactState(getattr(v, "value", v)) for v in states]
    return boundary_type(s) if len(s) == 3 else None
    if s.count("lifted") == 1:
        return 1
    if s.count("sliding") == 3:
        return 3
    if s.count("sliding") == 2 and s.count("sticking") == 1:
        return 2
    return None


def socp_reference_block(stance: Stance, directions: int = 360) -> dict[str, Any]:
    """An SOCP block from ``directions`` uniform support queries (reference for tests).

    The inner polygon is the hull of the support points, the outer one the intersection of
    the support half-planes; ``hausdorff_bound`` is the largest distance from an outer vertex
    to the inner polygon. Long edges are queried once more along their normal: if the answer
    lies on the edge (a flat face), the edge takes the type of the contact states there;
    otherwise an edge takes its end points' common type, or ``None``.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> b = socp_reference_block(st, 36)
    >>> b["status"], sorted({p["type"] for p in b["boundary"]} - {None})
    ('bounded', [1])
    """
    solver = SupportSolver(stance)
    ang = np.linspace(0.0, 2 * np.pi, directions, endpoint=False)
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    res = [solver.query(d) for d in dirs]
    if any(r.status is SupportStatus.INFEASIBLE for r in res):
        return {"status": "empty"}
    if any(r.status is not SupportStatus.OPTIMAL for r in res):
        return {"status": "failed"}
    pts = np.array([r.point for r in res])
    vals = np.array([r.value for r in res])
    types = [state_type(r.states) for r in res]
    inner = Polygon(pts).convex_hull
    # outer polygon: consecutive support lines intersect
    outer = []
    for a in range(directions):
        b = (a + 1) % directions
        m = np.array([dirs[a], dirs[b]])
        outer.append(np.linalg.solve(m, [vals[a], vals[b]]))
    outer_arr = np.array(outer)
    bound = max(inner.exterior.distance(Point(p)) for p in outer_arr)
    # ordered distinct support points (CCW by direction) -> edges
    order: list[int] = []
    for a in range(directions):
        if not order or np.linalg.norm(pts[a] - pts[order[-1]]) > 1e-9 * stance.diameter:
            order.append(a)
    if len(order) > 1 and np.linalg.norm(pts[order[0]] - pts[order[-1]]) <= 1e-9 * stance.diameter:
        order.pop()
    scale = stance.diameter
    boundary: list[dict[str, Any]] = []
    for a, b in zip(order, order[1:] + order[:1], strict=True):
        p, q = pts[a], pts[b]
        typ = types[a] if types[a] == types[b] else None
        length = float(np.linalg.norm(q - p))
        if length > 1e-3 * scale:  # one more query along the chord's normal: a point inside the arc
            nrm = np.array([q[1] - p[1], p[0] - q[0]]) / length
            r = solver.query(nrm)
            typ = None  # a long chord: its end points' states say nothing about its middle
            if r.status is SupportStatus.OPTIMAL and r.point is not None and state_type(r.states) is not None:
                if abs(r.value - nrm @ p) <= 1e-7 * scale:
                    typ = state_type(r.states)  # a flat face: the interior states
                boundary.append({"type": state_type(r.states), "points": [r.point.tolist()], "probe": True})
        if boundary and boundary[-1]["type"] == typ and len(boundary[-1]["points"]) > 1:
            boundary[-1]["points"].append(q.tolist())
        else:
            boundary.append({"type": typ, "points": [p.tolist(), q.tolist()]})
    for a in order:  # every support point as a labelled point
        if types[a] is not None:
            boundary.append({"type": types[a], "points": [pts[a].tolist()], "probe": True})
    poly = np.asarray(inner.exterior.coords)[:-1]
    return {"status": "bounded", "polygon": poly.tolist(), "outer_polygon": outer_arr.tolist(),
            "hausdorff_bound": float(bound), "area": float(inner.area), "boundary": boundary,
            "solves": solver.solves}


#: Label samples per boundary piece, at most (the cross-check's cost is linear in them).
MAX_SAMPLES = 40


def _pieces(block: dict[str, Any]) -> list[tuple[Any, LineString]]:
    out = []
    for p in block.get("boundary", []):
        pts = np.asarray(p["points"], dtype=float)
        if len(pts) >= 2:
            out.append((p["type"], LineString(pts)))
        elif len(pts) == 1:
            out.append((p["type"], Point(pts[0])))
    return out


def _label_mismatches(src: list[tuple[Any, Any]], dst: list[tuple[Any, Any]], margin: float,
                      step: float, reach: float) -> list[dict[str, Any]]:
    """Sample each typed piece of ``src`` and compare it with the nearest ``dst`` line.

    ``src`` pieces are points, or lines sampled away from their ends; compared
    with the nearest ``dst`` line within ``reach`` (skipped when that one is untyped); ``dst``
    lines count only away from their ends (``margin``), so that corners are not judged.
    """
    import shapely

    bad: list[dict[str, Any]] = []
    lines = [(t, g) for t, g in dst if not isinstance(g, Point)]
    for typ, geom in src:
        if typ in (None, "clip"):
            continue
        if isinstance(geom, Point):
            samples = np.array([[geom.x, geom.y]])
        elif geom.length <= 2 * margin:
            continue
        else:
            n = min(max(2, int(geom.length / step)), MAX_SAMPLES)
            at = shapely.line_interpolate_point(geom, np.linspace(margin, geom.length - margin, n))
            samples = shapely.get_coordinates(at)
        pts = shapely.points(samples)
        best_d = np.full(len(samples), np.inf)
        best_t: list[Any] = [None] * len(samples)
        lo, hi = samples.min(axis=0) - reach, samples.max(axis=0) + reach
        for t, other in lines:  # vectorised over the samples, one dst line at a time
            x0, y0, x1, y1 = other.bounds
            if x0 > hi[0] or y0 > hi[1] or x1 < lo[0] or y1 < lo[1]:
                continue  # farther than reach from every sample
            d = shapely.distance(other, pts)
            proj = shapely.line_locate_point(other, pts)
            ok = (d <= reach) & (proj >= margin) & (proj <= other.length - margin) & (d < best_d)
            best_d = np.where(ok, d, best_d)
            for j in np.flatnonzero(ok).tolist():
                best_t[j] = t
        for i, t in enumerate(best_t):
            if t is not None and t not in (None, "clip") and t != typ:
                bad.append({"point": [float(samples[i, 0]), float(samples[i, 1])], "type": typ, "other": t})
    return bad


def crosscheck(socp_block: dict[str, Any], analytic_block: dict[str, Any], tolerance: float,
               slack: float | None = None) -> dict[str, Any]:
    r"""Compare an SOCP block and an analytic block (both as JSON dicts).

    Parameters
    ----------
    socp_block
        ``{"status", "polygon", "boundary", "hausdorff_bound", ...}`` (the region's ``socp`` field
        or :func:`socp_reference_block`).
    analytic_block
        :meth:`AnalyticRegion.to_dict`.
    tolerance
        Length (m) below which pieces are "short"; labels are compared only farther than
        ``3 * tolerance`` from piece ends.
    slack
        Extra allowance on the Hausdorff distance (default ``1e-6`` times the SOCP polygon's
        diameter).

    Returns
    -------
    dict
        ``hausdorff`` (between the boundaries), ``area_relative_difference`` (symmetric
        difference / SOCP area), ``allowed`` (the SOCP bound + sampling error + slack),
        ``labels_agree``, ``label_mismatches``, ``agree``; or ``{"status": "not_applicable",
        "reason"}`` / ``{"status": <socp status>}`` when there is nothing to compare.

    Examples
    --------
    >>> sq = {"status": "bounded", "polygon": [[0, 0], [1, 0], [1, 1], [0, 1]], "hausdorff_bound": 0.0,
    ...       "boundary": [{"type": 1, "points": [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]}]}
    >>> an = {"status": "bounded", "polygon": [[0, 0], [1, 0], [1, 1], [0, 1]], "sampling_error": 0.0,
    ...       "boundary": [{"type": 1, "points": [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]}]}
    >>> c = crosscheck(sq, an, 1e-3)
    >>> c["agree"], c["hausdorff"]
    (True, 0.0)
    """
    if analytic_block.get("status") == "not_applicable":
        return {"status": "not_applicable", "reason": analytic_block.get("reason", "")}
    if socp_block.get("status") != "bounded" or analytic_block.get("status") != "bounded":
        same = socp_block.get("status") == analytic_block.get("status")
        return {"status": "compared", "socp_status": socp_block.get("status"),
                "analytic_status": analytic_block.get("status"), "agree": same}
    ps = Polygon(socp_block["polygon"])
    pa = Polygon(analytic_block["polygon"])
    haus = float(ps.exterior.hausdorff_distance(pa.exterior))
    area_rel = float(ps.symmetric_difference(pa).area / ps.area) if ps.area > 0 else math.inf
    diam = float(np.max(np.ptp(np.asarray(socp_block["polygon"]), axis=0)))
    if slack is None:
        slack = 1e-6 * diam
    allowed = float(socp_block.get("hausdorff_bound", 0.0)) + float(analytic_block.get("sampling_error", 0.0)) + slack
    sp, ap = _pieces(socp_block), _pieces(analytic_block)
    step = max(diam / 200, tolerance)
    reach = haus + 3 * tolerance
    bad = _label_mismatches(ap, sp, 3 * tolerance, step, reach) + _label_mismatches(sp, ap, 3 * tolerance, step, reach)
    return {"status": "compared", "hausdorff": haus, "allowed": allowed, "area_relative_difference": area_rel,
            "labels_agree": not bad, "label_mismatches": bad[:20], "agree": haus <= allowed and not bad,
            "socp_area": float(ps.area), "analytic_area": float(pa.area)}
