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

from solver.analytic_batch import evaluate_many, sample_many
from solver.analytic_curves import _cross
from solver.analytic_outer import TripletOuter, clip_lines, curve_lines
from solver.analytic_pieces import Curves, Piece, frame, type3_piece
from solver.analytic_refine import arc_pieces, projected
from solver.analytic_type3 import Type3Curve
from solver.stance import Stance

__all__ = ["Reach", "triplet_reach"]

FloatArray = NDArray[np.float64]
#: Refinement rounds of the triplets' outer polygons.
_ROUNDS = 14
#: Tries per pair of curve points (interpolation, tangent steps, sampling at one angle's values).
_ATTEMPTS = 3
#: Most pieces one arc is split into per try.
_MAX_SPLIT = 16
#: A line within this of its own point (relative to its size) is kept. Lines tight at boundary points
#: pass through them to ~1e-12, but a point projected onto the curve to 1e-9 rad near a corner can be
#: off by more (a threshold of 1e-9 left seed 11 #54 at 78 tolerances); the lines of points inside the
#: region pass at 0.1-0.5 of their size.
_TIGHT = 1e-3
#: Most curve points of one triplet.
_MAX_ROWS = 3000


@dataclass
class Reach:
    """What :func:`triplet_reach` found: the bound over every triplet's region, and points beyond the polygon."""

    reach: dict[tuple[int, int, int], float] = field(default_factory=dict)  # normalised, of the triplets checked
    escapes: list[Piece] = field(default_factory=list)  # curve points found beyond the polygon
    failed: list[tuple[int, int, int]] = field(default_factory=list)  # triplets this could not bound (reach inf)


@dataclass
class _Triplet:
    rec: TripletOuter
    x: FloatArray  # (3, 3) normalised contacts
    n: FloatArray
    s: FloatArray
    t: FloatArray
    mu: FloatArray
    n_o: FloatArray
    phi: FloatArray  # (r, 3) curve points (angles) ...
    points: FloatArray  # (r, 2) ... their COM points ...
    lines: FloatArray  # (r, 3) ... and their twists' half-planes
    depth: FloatArray = field(default_factory=lambda: np.zeros(0))  # (r,) each point's distance beyond the polygon
    tried: dict[tuple[int, int], int] = field(default_factory=dict)
    reach: float = math.inf
    done: bool = False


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
    out = Reach()
    todo = [rec for rec in outers if len(rec.polygon) and float(np.max(_distance(rec.polygon, edges))) > bound]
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
            verts = clip[0]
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
        if not math.isfinite(tr.reach):
            out.failed.append(tr.rec.idx)
        out.reach[tr.rec.idx] = tr.reach
        tr.rec.phi, tr.rec.points = tr.phi, tr.points  # a second pass starts from what was found
        piece = _beyond(st, tr, curves, polygon, edges, level)
        if piece is not None:
            out.escapes.append(piece)
    return out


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


def _start(st: Stance, recs: list[TripletOuter], curves: Curves, flat: dict[str, FloatArray],
           samples: int) -> list[_Triplet]:
    """The triplets' curve points: samples, the main rows on each curve, its segments' ends on the curve.

    All triplets at once: one sampling pass for the curves the main pass left unsampled, one
    evaluation of every triplet's rows (:func:`~solver.analytic_batch.evaluate_many`, the same
    arithmetic as one curve at a time), one pass for the twist lines.
    """
    cur = [curves[rec.curve][0] for rec in recs]
    phi = [rec.phi for rec in recs]
    pts = [rec.points for rec in recs]
    lazy = [u for u, rec in enumerate(recs) if rec.unsampled]  # curves the main pass left alone
    if lazy:
        coarse = [np.concatenate([ph, recs[u].phi]) for u, ph in zip(lazy, sample_many([cur[u] for u in lazy], samples),
                                                                     strict=True)]
        for u, ph, ev in zip(lazy, coarse, evaluate_many([cur[u] for u in lazy], coarse, tangents=False), strict=True):
            phi[u], pts[u] = ph[ev[2]], ev[0][ev[2]]
            recs[u].unsampled = False
    finite = np.all(np.isfinite(flat["phi"]), axis=1)
    tipping = flat["kind"] == 1
    rows_of = []
    for u, rec in enumerate(recs):
        mine = flat["triplet"] == rec.curve
        rows = flat["phi"][mine & finite]  # type-3 rows, type-2 junctions
        ends = _tip_ends(cur[u], np.concatenate([rec.tips, flat["phi"][mine & tipping]]))
        rows_of.append(np.concatenate([rows, ends]) if len(ends) else rows)
    more = [u for u, rows in enumerate(rows_of) if len(rows)]
    for u, ev in zip(more, evaluate_many([cur[u] for u in more], [rows_of[u] for u in more], tangents=False),
                     strict=True):
        phi[u], pts[u] = np.concatenate([phi[u], rows_of[u][ev[2]]]), np.concatenate([pts[u], ev[0][ev[2]]])
    trips = []
    for rec, ph, p in zip(recs, phi, pts, strict=True):
        sel = list(rec.idx)
        x = (st.positions[sel] - st.centroid) / st.scale
        trips.append(_Triplet(rec, x, st.normals[sel], st.tangents[0][sel], st.tangents[1][sel], st.mu[sel],
                              frame(x)[2], ph, p, np.zeros((0, 3))))
    _add_lines(trips, [len(tr.phi) for tr in trips])
    return trips


def _tip_ends(cur: Type3Curve, tips: FloatArray) -> FloatArray:
    r"""The curve's points at tipping segments' ends ``tips (m, 3)`` (NaN: the lifted contact), all at once.

    :meth:`Type3Curve.lifted_angles` row by row, in one pass: at an end the curve passes where
    :math:`G = g\cdot P_l = 0`, :math:`g = L_l^T (L_iP_i \times L_jP_j)`, i.e. at
    :math:`\phi_l = \operatorname{atan2}(g_2, g_1) \mp \arccos(-g_3/\|(g_1, g_2)\|)` where
    :math:`\|(g_1, g_2)\| > |g_3|`; the same operations, each row's two roots in turn.
    """
    lost_mask = np.isnan(tips)
    tips = tips[lost_mask.sum(axis=1) == 1]
    if not len(tips):
        return np.zeros((0, 3))
    lost = np.argmax(np.isnan(tips), axis=1)
    i, j = (lost + 1) % 3, (lost + 2) % 3
    at = np.arange(len(tips))

    def column(c: NDArray[np.intp]) -> FloatArray:
        ang = tips[at, c]
        vec = np.stack([np.cos(ang), np.sin(ang), np.ones(len(ang))], axis=1)
        return np.asarray((cur.l_mat[c] @ vec[:, :, None])[:, :, 0])

    g = (cur.l_mat[lost].transpose(0, 2, 1) @ _cross(column(i), column(j))[:, :, None])[:, :, 0]
    r = np.hypot(g[:, 0], g[:, 1])
    has = np.flatnonzero(r > np.abs(g[:, 2]))
    base, d = np.arctan2(g[has, 1], g[has, 0]), np.arccos(-g[has, 2] / r[has])
    out = np.repeat(tips[has], 2, axis=0)
    out[np.arange(len(out)), np.repeat(lost[has], 2)] = np.stack([base - d, base + d], axis=1).ravel()
    return out


def _add_lines(trips: list[_Triplet], counts: list[int]) -> None:
    r"""The twist lines of each triplet's last ``counts`` curve points, all triplets in one pass.

    Only lines tight at their own point are kept (to :data:`_TIGHT` of their size): there the
    point is a boundary point of the region and the line its supporting line. The others (most
    of a curve's points are not on the region's boundary: :math:`\kappa` of mixed signs) are
    valid too, but far from the region's boundary: leaving them out only widens the polygon.
    """
    if not sum(counts):
        return
    tri = np.repeat(np.arange(len(trips)), counts)

    def stack(name: str) -> FloatArray:
        return np.stack([getattr(tr, name) for tr in trips])[tri]

    phi = np.concatenate([tr.phi[len(tr.phi) - c:] for tr, c in zip(trips, counts, strict=True)])
    pts = np.concatenate([tr.points[len(tr.points) - c:] for tr, c in zip(trips, counts, strict=True)])
    x = stack("x")
    lines = curve_lines(x, stack("n"), stack("s"), stack("t"), stack("mu"), stack("n_o"), phi)
    # The barycentric coordinates of each point in its triangle, then the line's value there.
    a, b = x[:, 1, :2] - x[:, 0, :2], x[:, 2, :2] - x[:, 0, :2]
    d = pts - x[:, 0, :2]
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    l1 = (d[:, 0] * b[:, 1] - d[:, 1] * b[:, 0]) / det
    l2 = (a[:, 0] * d[:, 1] - a[:, 1] * d[:, 0]) / det
    value = lines[:, 0] * (1 - l1 - l2) + lines[:, 1] * l1 + lines[:, 2] * l2
    tight = value <= _TIGHT * np.max(np.abs(lines), axis=1)
    start = 0
    for tr, c in zip(trips, counts, strict=True):
        keep = tight[start:start + c]
        tr.lines = np.concatenate([tr.lines, lines[start:start + c][keep]])
        start += c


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
