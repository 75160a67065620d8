r"""The *k* > 3 bound over every triplet's region: outer polygons from planar twists, refined where they reach out.

For *k* > 3 the analytic polygon *P* lies in the hull *H* of the tame triplets' regions
:math:`R_T` (its vertices are feasible points of them), so the Hausdorff distance is
:math:`\max_T \max_d\, h_{R_T}(d) - h_P(d)`: a bound *b* holds once every :math:`R_T` lies in a
convex set whose vertices are within *b* of *P*. The ring's lines support only the regions of the
triplets whose pieces they carry (another triplet's arc may pass between the samples of its
curve), so each full triplet is bounded on its own here, by the outer polygon of
:mod:`solver.analytic_outer`: its triangle cut by half-planes of planar twists, each valid for
*any* twist, so that the bound is rigorous whatever the rounding.

The twists are those of the triplet's outer polygon (rotations about its contacts, tangents at
its segments' ends) and those tight at its type-3 curve points (:func:`~solver.analytic_outer.curve_lines`):
the coarse samples, the main refinement's points, the type-2 junctions and the curve's points at
its tipping segments' ends. Where a vertex of that polygon lies more than the level beyond *P*
(the larger of *b* and half the target), the arc between the two curve points whose lines cross
there is split, as the main refinement does (interpolated angles projected onto the curve, then
steps along its tangents, then every curve point at interpolated values of one angle), until no
vertex does or the tries run out. Points found beyond *P* are handed back as candidates, so that
the polygon can take them in. The cost is a few vectorised passes per round, not a 3-contact
region per triplet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from solver.analytic_batch import evaluate_many
from solver.analytic_outer import TripletOuter, clip_lines
from solver.analytic_pieces import Curves, Piece, type3_piece
from solver.analytic_reach_start import _add_lines, _start, _Triplet
from solver.analytic_refine import arc_pieces, projected
from solver.stance import Stance

__all__ = ["Reach", "triplet_reach"]

FloatArray = NDArray[np.float64]
#: Refinement rounds of the triplets' outer polygons.
_ROUNDS = 14
#: Tries per pair of curve points (interpolation, tangent steps, sampling at one angle's values).
_ATTEMPTS = 3
#: Most pieces one arc is split into per try.
_MAX_SPLIT = 16
#: Most curve points of one triplet.
_MAX_ROWS = 3000
#: Far above what rounding moves a point's distance from the polygon by (normalised; a few 1e-16).
_ROUNDING = 1e-12
#: Far above how far a curve point may lie outside its triplet's outer polygon (normalised; ~1e-12).
_ON_CURVE = 1e-9


@dataclass
class Reach:
    """What :func:`triplet_reach` found: the bound over every triplet's region, and points beyond the polygon."""

    reach: dict[tuple[int, int, int], float] = field(default_factory=dict)  # normalised, of the triplets checked
    escapes: list[Piece] = field(default_factory=list)  # curve points found beyond the polygon
    failed: list[tuple[int, int, int]] = field(default_factory=list)  # triplets this could not bound (reach inf)
    # Each full triplet's outer polygon (normalised): the one its reach was measured on, a container of its region.
    polygons: dict[tuple[int, int, int], FloatArray] = field(default_factory=dict)


def _edges(poly: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Start points, directions, outward unit normals and offsets of a CCW polygon's edges."""
    e = np.roll(poly, -1, axis=0) - poly
    length = np.hypot(e[:, 0], e[:, 1])
    keep = length > 0
    a, e, length = poly[keep], e[keep], length[keep]
    nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / length[:, None]
    return a, e, nrm, (nrm * a).sum(axis=1)


def _distance(q: FloatArray, edges: tuple[FloatArray, FloatArray, FloatArray, FloatArray]) -> FloatArray:
    """Euclidean distance of points ``q (m, 2)`` outside a convex polygon (its edges); the depth inside, negative.

    Outside, the nearest point of the polygon lies on the edge whose line the point is farthest
    beyond (for a nearest point *p*, that edge passes through *p*: its normal is nearest the
    direction from *p* to the point), so one segment per point is measured. A tie can only pick
    a farther segment: the distance is never underestimated.
    """
    a, e, nrm, h = edges
    side = q @ nrm.T - h  # (m, edges)
    best = np.argmax(side, axis=1)
    out = side[np.arange(len(q)), best]
    far = np.flatnonzero(out > 0)
    if len(far):
        j = best[far]
        d = q[far] - a[j]
        w = np.clip((d * e[j]).sum(axis=1) / (e[j] * e[j]).sum(axis=1), 0.0, 1.0)
        gap = d - w[:, None] * e[j]
        out[far] = np.maximum(out[far], np.hypot(gap[:, 0], gap[:, 1]))
    return np.asarray(out)


def triplet_reach(st: Stance, polygon: FloatArray, bound: float, outers: list[TripletOuter], curves: Curves,
                  flat: dict[str, FloatArray], target: float, samples: int) -> Reach:
    r"""How far each full triplet's region may reach beyond the polygon, refining the triplets' outer polygons.

    ``polygon`` and ``bound`` are the ring's (normalised frame), ``flat`` the main refinement's
    candidate rows, ``target`` the normalised target bound. Returns the reach
    :math:`\max_{v} \operatorname{dist}(v, P)` over each outer polygon's vertices *v* (see the
    module's notes) of every triplet whose first outer polygon reaches beyond ``bound`` (the
    others are within it). A triplet whose polygon cannot be built (no point known strictly
    inside it) has reach inf and is listed in ``failed``.
    """
    edges = _edges(polygon)
    out = Reach(polygons={rec.idx: rec.polygon for rec in outers if len(rec.polygon)})
    todo = _beyond_bound(outers, edges, bound)
    if not todo:
        return out
    level = max(bound, 0.5 * target)
    trips = _start(st, todo, curves, flat, samples)
    for _ in range(_ROUNDS):
        guesses: list[list[FloatArray]] = [[] for _ in trips]
        for u, tr in enumerate(trips):
            if tr.done:
                continue
            clip = _clip(tr)
            if clip is None:
                tr.done, tr.reach = True, math.inf
                continue
            verts = out.polygons[tr.rec.idx] = clip[0]
            dist = _distance(verts, edges)
            tr.reach = float(np.max(dist))
            bad = np.flatnonzero(dist > level)
            if not len(bad):
                tr.done = True
                continue
            # The arc to split is the one between the two known points of the region nearest the
            # vertex (an edge of their hull). Where those points lie beyond the polygon too, the
            # region itself reaches out (the polygon must take them in): refine only what lies
            # farther than they do.
            ends, depth = _facing(tr, verts[bad], edges)
            bad_keep = dist[bad] - np.maximum(depth, 0.0) > 0.5 * level
            bad, ends = bad[bad_keep], ends[bad_keep]
            if not len(bad) or len(tr.phi) > _MAX_ROWS:
                tr.done = True
                continue
            guesses[u] = _guesses(tr, curves, ends, dist[bad], verts[bad], level)
            if not guesses[u]:
                tr.done = True
        active = [u for u, g in enumerate(guesses) if g]
        if not active:
            break
        found = _project(trips, active, guesses, curves)
        for u, (phi, pts) in zip(active, found, strict=True):
            tr = trips[u]
            if len(phi) == 0:
                continue
            tr.phi, tr.points = np.concatenate([tr.phi, phi]), np.concatenate([tr.points, pts])
        _add_lines([trips[u] for u in active], [len(p) for p, _ in found])
    for tr in trips:
        if not tr.done:  # the rounds ran out: the polygon as it stands
            clip = _clip(tr)
            tr.reach = math.inf if clip is None else float(np.max(_distance(clip[0], edges)))
            if clip is not None:
                out.polygons[tr.rec.idx] = clip[0]
        if not math.isfinite(tr.reach):
            out.failed.append(tr.rec.idx)
            out.polygons.pop(tr.rec.idx, None)
        out.reach[tr.rec.idx] = tr.reach
        tr.rec.phi, tr.rec.points = tr.phi, tr.points  # a second pass starts from what was found
        # The triplet's curve points lie in its outer polygon (to the curves' accuracy, ~1e-12), so
        # none is farther beyond the polygon than the outer polygon's vertices are.
        if tr.reach + _ON_CURVE < 0.1 * level:
            continue
        piece = _beyond(st, tr, curves, polygon, edges, level)
        if piece is not None:
            out.escapes.append(piece)
    return out


def _beyond_bound(outers: list[TripletOuter], edges: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
                  bound: float) -> list[TripletOuter]:
    """The triplets whose first outer polygon reaches beyond ``bound``: ``max _distance(rec.polygon) > bound``.

    All polygons are measured in one pass; only where that lies within :data:`_ROUNDING` of the
    bound (the one pass's products may round differently from one polygon's) is the polygon
    measured alone, so the choice is each polygon's own, to the bit.
    """
    recs = [rec for rec in outers if len(rec.polygon)]
    if not recs:
        return []
    sizes = [len(rec.polygon) for rec in recs]
    dist = _distance(np.concatenate([rec.polygon for rec in recs]), edges)
    far = np.maximum.reduceat(dist, np.cumsum([0, *sizes[:-1]])).tolist()
    return [rec for rec, d in zip(recs, far, strict=True)
            if d > bound + _ROUNDING or (d >= bound - _ROUNDING and float(np.max(_distance(rec.polygon, edges))) > bound)]


def _beyond(st: Stance, tr: _Triplet, curves: Curves, polygon: FloatArray,
            edges: tuple[FloatArray, FloatArray, FloatArray, FloatArray], level: float) -> Piece | None:
    """The triplet's curve points beyond the polygon (by a tenth of ``level``) that are vertices of the hull with it."""
    far = np.flatnonzero(_depths(tr, edges) > 0.1 * level)
    if not len(far):
        return None
    try:
        verts = ConvexHull(np.concatenate([polygon, tr.points[far]])).vertices
    except QhullError:
        verts = np.arange(len(polygon), len(polygon) + len(far))
    keep = far[verts[verts >= len(polygon)] - len(polygon)]
    cur = curves[tr.rec.curve][0]
    return type3_piece(cur, tr.phi[keep], tr.rec.idx, st.k, tr.rec.curve) if len(keep) else None


def _depths(tr: _Triplet, edges: tuple[FloatArray, FloatArray, FloatArray, FloatArray]) -> FloatArray:
    """Each of the triplet's curve points' distance beyond the polygon, measured once per point (kept in ``tr.depth``)."""
    if len(tr.depth) < len(tr.points):
        tr.depth = np.concatenate([tr.depth, _distance(tr.points[len(tr.depth):], edges)])
    return tr.depth


def _clip(tr: _Triplet) -> tuple[FloatArray, NDArray[np.intp]] | None:
    """The triplet's outer polygon with the lines at each vertex (:func:`~solver.analytic_outer.clip_lines`)."""
    inside = np.concatenate([tr.points, tr.rec.segments])
    if len(inside) < 3:
        return None
    return clip_lines(tr.x[:, :2], np.concatenate([tr.rec.lines, tr.lines]), inside.mean(axis=0))


def _facing(tr: _Triplet, verts: FloatArray, edges: tuple[FloatArray, FloatArray, FloatArray, FloatArray]
            ) -> tuple[NDArray[np.intp], FloatArray]:
    """For each vertex, the ends of the nearest edge of the hull of the region's known points, and their depth.

    Ends index the triplet's curve points; a point of its straight pieces is -1. The depth is
    the larger of the two ends' distances beyond the polygon.
    """
    pts = np.concatenate([tr.points, tr.rec.segments])
    depth = _depths(tr, edges)
    depth = np.concatenate([depth, _distance(tr.rec.segments, edges)]) if len(tr.rec.segments) else depth
    try:
        ring = ConvexHull(pts).vertices
    except (QhullError, ValueError):
        return np.full((len(verts), 2), -1, np.intp), np.full(len(verts), np.inf)
    a, b = ring, np.roll(ring, -1)
    e = pts[b] - pts[a]
    d = verts[:, None, :] - pts[a][None]
    w = np.clip((d * e[None]).sum(axis=2) / np.maximum((e * e).sum(axis=1), 1e-300)[None], 0.0, 1.0)
    gap = d - w[:, :, None] * e[None]
    near = np.argmin((gap * gap).sum(axis=2), axis=1)
    ends = np.stack([a[near], b[near]], axis=1)
    deep = np.maximum(depth[ends[:, 0]], depth[ends[:, 1]])
    return np.where(ends < len(tr.points), ends, -1), deep


def _guesses(tr: _Triplet, curves: Curves, pairs: NDArray[np.intp], dist: FloatArray, verts: FloatArray,
             level: float) -> list[FloatArray]:
    """Angle guesses on the arcs whose curve points' lines cross beyond the polygon (see the module's notes).

    ``pairs`` index the triplet's curve points (-1: a point of its straight pieces). A pair of
    curve points is split by interpolated angles, then (on a retry) by steps along the curve's
    tangents from both, then by every curve point at interpolated values of the angles that
    change most; from a pair with one curve point, steps along its tangent towards the vertex.
    """
    out: list[FloatArray] = []
    walks: list[tuple[int, FloatArray]] = []  # (row, COM steps towards the vertex)
    for (i, j), d, v in zip(pairs.tolist(), dist.tolist(), verts, strict=True):
        pieces = arc_pieces(d, level, _MAX_SPLIT)
        if i < 0 and j < 0:
            continue
        if i < 0 or j < 0:
            r = max(i, j)
            key = (r, -1)
            attempt = tr.tried.get(key, 0)
            if attempt >= _ATTEMPTS:
                continue
            tr.tried[key] = attempt + 1
            reach = float(np.hypot(*(v - tr.points[r])))
            walks.append((r, reach * np.concatenate([np.arange(1, pieces) / pieces, 0.5 ** np.arange(2, 8)])
                          / (1 + attempt)))
            continue
        key = (min(i, j), max(i, j))
        attempt = tr.tried.get(key, 0)
        if attempt >= _ATTEMPTS:
            continue
        tr.tried[key] = attempt + 1
        a, b = tr.phi[i], tr.phi[j]
        delta = (b - a + np.pi) % (2 * np.pi) - np.pi
        if attempt == 0:
            out.append(a + (np.arange(1, pieces) / pieces)[:, None] * delta)
        elif attempt == 1:
            chord = float(np.hypot(*(tr.points[j] - tr.points[i])))
            steps = chord * np.concatenate([np.arange(1, 2 * pieces) / (2 * pieces), 0.5 ** np.arange(2, 8)])
            walks += [(i, steps), (j, steps)]
        else:
            frac = np.arange(1, 2 * pieces) / (2 * pieces)
            values: list[FloatArray] = [np.zeros(0)] * 3
            for ax in np.flatnonzero(np.abs(delta) > 1e-9).tolist():
                values[ax] = a[ax] + frac * delta[ax]
            cur = curves[tr.rec.curve][0]
            found = cur.sample_at(values)
            if len(found):
                out.append(found)
    if walks:
        out += _walk(tr, curves, walks, verts)
    return out


def _walk(tr: _Triplet, curves: Curves, walks: list[tuple[int, FloatArray]], verts: FloatArray) -> list[FloatArray]:
    """Guesses along the curve's tangent at each start row, both ways, the COM moving each step."""
    cur = curves[tr.rec.curve][0]
    rows = [r for r, _ in walks]
    _, _, _, tphi, dx = cur.evaluate(tr.phi[rows])
    speed = np.hypot(dx[:, 0], dx[:, 1])
    out = []
    for (r, steps), tp, v in zip(walks, tphi, speed.tolist(), strict=True):
        if v > 0 and math.isfinite(v):
            go = (steps / v)[:, None] * tp
            out += [tr.phi[r] + go, tr.phi[r] - go]
    return out


def _project(trips: list[_Triplet], active: list[int], guesses: list[list[FloatArray]], curves: Curves
             ) -> list[tuple[FloatArray, FloatArray]]:
    """Each active triplet's guesses projected onto its curve, the feasible ones with their COM points."""
    phis = []
    for u in active:
        cur = curves[trips[u].rec.curve][0]
        phis.append(projected(cur, np.concatenate(guesses[u])))
    evs = evaluate_many([curves[trips[u].rec.curve][0] for u in active], phis, tangents=False)
    return [(phi[ev[2]], ev[0][ev[2]]) for phi, ev in zip(phis, evs, strict=True)]
