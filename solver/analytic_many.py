r"""Candidate pieces of a *k* > 3 tame stance: the triplets' curves (Or & Rimon, section VI).

For *k* > 3 :math:`\tilde{\mathcal R}` is taken as the hull of the tame triplets' regions (an inner
bound), plus the two-contact (type-1) segments of every pair. Triplets go largest triangle first so
that the hull grows fast; a tame triplet whose triangle lies strictly inside the hull found so far is
skipped (Theorem 1: its region lies in its triangle), one that only touches it contributes its
segments. What is cheap is done once for all: tameness of every triplet in one vectorised pass,
each pair's segment (and its piece's arrays) once, every type-2 segment's piece arrays in one pass,
and the hull's depth at every contact only when the hull has grown and a triplet needs it: one with
a contact beyond a facet that the points since left in place is full without it (:class:`_Facets`).

The hull found so far starts from the quasi-flat contacts' own points (:math:`e \in \mathcal C_i`:
contact *i* holds the body alone, :math:`f_i = e`), which :func:`~solver.analytic.analytic_region`
adds as candidates in any case. A tame triplet of three quasi-flat contacts therefore never
needs its type-2 and type-3 curves: every candidate point of its own lies in its triangle
(Theorem 1), and the triangle is the hull of three candidates. (Its region *is* the triangle:
:math:`f_m = \lambda_m e` holds the barycentre :math:`\sum_m \lambda_m \tilde x_m`.) Such a triplet
contributes its type-1 segments only, for their exact normals along its edges.

Most other triplets' regions touch the hull (at a shared segment's end, at a quasi-flat contact)
without reaching beyond it, so their triangles never lie inside it. Their type-3 curves, the costly
part, are sampled only where the triplet's outer polygon (:mod:`solver.analytic_outer`: the triangle
cut by the half-planes of planar twists, tight at its segments' ends and along its type-2 lines)
reaches beyond the hull of the candidates found so far, in rounds, farthest first. A curve left
unsampled lies within :data:`_REACH` of the hull: its points could not move it by more.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from solver.analytic_batch import evaluate_many, sample_many
from solver.analytic_curves import Candidate
from solver.analytic_outer import TripletOuter, many_twist_lines, outer_polygon
from solver.analytic_pairs import Layout, PairSegment, type1_of
from solver.analytic_pieces import (
    FINER,
    Curves,
    LazyCurve,
    Piece,
    curve_ends_of,
    frame,
    sample_finer,
    segment_piece,
    stance_piece,
    type3_piece,
)
from solver.analytic_straight import type2_many
from solver.analytic_type3 import Evaluated, Type3Curve
from solver.stance import GEOMETRY_TOL, Stance

__all__ = ["many_pieces", "tame_triplets"]

FloatArray = NDArray[np.float64]
#: How far (stance scales) a triplet's outer polygon may reach beyond the hull with its curve unsampled.
_REACH = 1e-10
#: Depth (stance scales) beyond a facet that shows a contact outside the grown hull (:class:`_Facets`).
_BEYOND = 2e-12


def tame_triplets(st: Stance, trips: NDArray[np.intp]) -> NDArray[np.bool_]:
    r"""Whether each three-contact sub-stance ``trips (T, 3)`` is tame, all at once.

    The same test as :attr:`Stance.tame` on ``Stance(positions[idx], normals[idx], mu[idx])``: the
    contacts are not collinear (the base plane's normal is longer than ``GEOMETRY_TOL`` times the
    sub-stance's scale squared, and the normalised triangle's area above ``GEOMETRY_TOL``), and for
    every edge :math:`x_i x_j` the third contact's cone gives torques :math:`f\cdot w`,
    :math:`w = (x_j - x_i)\times(x_m - x_i)`, of the sign :math:`\sigma` of an upward force
    inside the triangle only: :math:`\sigma\, n_m\cdot\hat w > \mu_m/\sqrt{1+\mu_m^2}` (the
    edge's own contacts have :math:`w = 0` and pass).
    """
    x = st.positions[trips]  # (T, 3, 3)
    n, mu = st.normals[trips], st.mu[trips]
    centre = x.mean(axis=1)
    r = np.sqrt(((x - centre[:, None]) ** 2).sum(axis=2)).max(axis=1)
    big = np.abs(x).reshape(len(x), -1).max(axis=1)
    scale = np.where(r > 1e-9 * np.maximum(1.0, big), r, 1.0)
    a, b = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    normal = np.cross(a, b)
    plane = np.sqrt((normal * normal).sum(axis=1)) > GEOMETRY_TOL * scale**2
    p = (x[:, :, :2] - centre[:, None, :2]) / scale[:, None, None]
    turn = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
            - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    flat_ok = 0.5 * np.abs(turn) > GEOMETRY_TOL
    ok = plane & flat_ok
    inside = x[:, :, :2].mean(axis=1)  # (T, 2)
    bound = mu / np.sqrt(1.0 + mu**2) + GEOMETRY_TOL  # (T, 3)
    for i, j, m in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        axis = x[:, j] - x[:, i]
        sigma = np.sign(axis[:, 0] * (inside[:, 1] - x[:, i, 1]) - axis[:, 1] * (inside[:, 0] - x[:, i, 0]))
        w = np.cross(axis, x[:, m] - x[:, i])
        length = np.sqrt((w * w).sum(axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = sigma * (w * n[:, m]).sum(axis=1) / length
        ok &= (sigma != 0) & ((length <= GEOMETRY_TOL * scale**2) | (cos > bound[:, m]))
    return np.asarray(ok)


def many_pieces(st: Stance, samples: int, curves: Curves, flat: NDArray[np.bool_] | None = None,
                outers: list[TripletOuter] | None = None) -> tuple[list[Piece], list[tuple[int, int, int]]]:
    """Pieces of every triplet whose triangle is not inside the hull found so far (largest first).

    Returns the pieces (straight ones first) and the triplets that are not tame (their type-1
    segments, two-contact problems, are still valid candidates). ``flat`` marks the contacts
    whose points are candidates of their own (default: the quasi-flat contacts, which
    :func:`~solver.analytic.analytic_region` adds); all False turns the shortcut off. Each full
    triplet's outer polygon, twist lines and curve points so far are appended to ``outers`` when it is
    given (:class:`~solver.analytic_outer.TripletOuter`).
    """
    p = (st.positions[:, :2] - st.centroid[:2]) / st.scale
    trips = np.array(list(itertools.combinations(range(st.k), 3)), dtype=np.intp)
    a, b, c = p[trips[:, 0]], p[trips[:, 1]], p[trips[:, 2]]
    area = np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    tame = tame_triplets(st, trips).tolist()
    flat = st.quasi_flat_contacts if flat is None else flat
    all_flat = np.all(flat[trips], axis=1).tolist()
    x_all = (st.positions - st.centroid) / st.scale
    pieces: list[Piece] = []
    full: list[tuple[int, tuple[int, int, int], list[Candidate]]] = []  # (place in pieces, triplet, its straight candidates)
    full_arrays: list[list[tuple[FloatArray, FloatArray]]] = []  # each full triplet's type-2 pieces' arrays
    skipped: list[tuple[int, int, int]] = []
    done_pairs: set[tuple[int, int]] = set()
    pair_ends: dict[tuple[int, int], PairSegment | None] = {}  # each ordered pair's tipping segment, computed once
    shared: dict[tuple[int, int], tuple[FloatArray, FloatArray]] = {}  # ... and its piece's forces and normals
    layouts: dict[tuple[int, int, int, bool], Layout] = {}  # ... and its arrays in a triplet's layout
    hull_pts = np.zeros((0, 2))  # the hull's vertices so far (the hull of them is the hull of all)
    pending: list[FloatArray] = [p[flat]]  # points added since the depths were computed: the quasi-flat points first
    depth: FloatArray | None = None  # each contact's depth outside the hull (negative inside)
    depth_l: list[float] = []  # the same as floats: read three at a time per triplet
    eq: FloatArray | None = None  # the hull's facets
    facets: _Facets | None = None  # ... and which contacts lie beyond them (_Facets.beyond)
    order_of = np.argsort(-area, kind="stable").tolist()
    # Every tame triplet's type-2 segments in one pass (the few later found inside the hull cost little there).
    maybe = [t for t in order_of if tame[t] and not all_flat[t]]
    sel = trips[maybe].reshape(-1, 3)
    s_all, t_all = st.tangents
    arrays = (x_all, st.normals, st.mu, s_all, t_all)
    rank = {t: o for o, t in enumerate(order_of)}
    layout: list[list[tuple[FloatArray, FloatArray]]] = [[] for _ in maybe]  # their pieces' arrays
    type2 = dict(zip(maybe, type2_many(x_all[sel], st.normals[sel], s_all[sel], t_all[sel], st.mu[sel],
                                       [1000 * rank[t] + 10 for t in maybe], (sel.reshape(-1, 3), st.k, layout)),
                     strict=True)) if maybe else {}
    shared2 = dict(zip(maybe, layout, strict=True))
    for order, t in enumerate(order_of):
        idx = (int(trips[t, 0]), int(trips[t, 1]), int(trips[t, 2]))
        segments_only = not tame[t]
        if tame[t]:
            beyond = bool(pending) and facets is not None and facets.beyond(idx, pending)
            if pending and not beyond:
                hull_pts, depth, eq_new = _grow(hull_pts, pending, p, eq, depth)
                if eq_new is not eq:
                    eq = eq_new
                    facets = None if eq is None else _Facets(p, eq)
                depth_l = [] if depth is None else depth.tolist()
                pending = []
                if facets is not None:
                    facets.restart()
            if beyond:
                segments_only = False  # a contact beyond a facet that the new points left in place
            elif depth is not None:
                d0, d1, d2 = depth_l[idx[0]], depth_l[idx[1]], depth_l[idx[2]]
                if d0 < -1e-9 and d1 < -1e-9 and d2 < -1e-9:
                    continue  # Theorem 1: a tame triplet's region lies in its triangle, already inside
                segments_only = d0 <= 1e-12 and d1 <= 1e-12 and d2 <= 1e-12  # touching the hull: only its edges' segments
            segments_only |= all_flat[t]  # its triangle is the hull of three candidates (see the module's notes)
        if not tame[t]:
            skipped.append(idx)
        if segments_only:
            # A pair's segment is the same in every triplet that holds it: emit it once.
            keys = [(min(idx[i], idx[j]), max(idx[i], idx[j])) for i, j in ((0, 1), (1, 2), (2, 0))]
            todo = tuple(p_ for p_, key in enumerate(keys) if key not in done_pairs)
            done_pairs.update(keys)
            new = [segment_piece(c, idx, st.k, -1, shared) for c in type1_of(
                *arrays, idx, 1000 * order, pair_ends, layouts, todo, angles=False)] if todo else []
            pieces += new
            pending += [q.points for q in new]
        else:  # its type-3 curve is sampled below if it can reach beyond the hull
            cands = type1_of(*arrays, idx, 1000 * order, pair_ends, layouts) + type2[t]
            full.append((len(pieces), idx, cands))  # its pieces wait for its curve's index
            full_arrays.append(shared2[t])
            pending += [c.points for c in cands]
    if pending:
        hull_pts = np.concatenate([hull_pts, *pending])
    return _with_curves(st, pieces, full, hull_pts, samples, curves, outers, shared, full_arrays), sorted(skipped)


def _with_curves(st: Stance, pieces: list[Piece], full: list[tuple[int, tuple[int, int, int], list[Candidate]]],
                 points: FloatArray, samples: int, curves: Curves,
                 outers: list[TripletOuter] | None = None,
                 shared: dict[tuple[int, int], tuple[FloatArray, FloatArray]] | None = None,
                 arrays: list[list[tuple[FloatArray, FloatArray]]] | None = None) -> list[Piece]:
    """The pieces, with the type-3 curves of the full triplets whose outer polygon reaches beyond the hull.

    A full triplet's region lies in its :func:`~solver.analytic_outer.outer_polygon`; where that
    polygon lies within :data:`_REACH` of the hull of the candidates found so far, the triplet's
    type-3 points (a subset of its region) cannot move the hull by more, and its curve is not
    sampled (it stays in ``curves``: the refinement may still walk it from its segments' ends, and
    the corners of its segments read its normals). The others are sampled in rounds, those
    reaching farthest first, the hull growing with each round's points.
    """
    x_all = (st.positions - st.centroid) / st.scale
    s_all, t_all = st.tangents
    sel = np.array([idx for _, idx, _ in full], dtype=np.intp).reshape(-1, 3)
    x, nrm, s_, t_, mu_ = x_all[sel], st.normals[sel], s_all[sel], t_all[sel], st.mu[sel]
    frames = [frame(xt) for xt in x]
    tips = [[(i, j, f) for c in cands if c.kind == 1 for i, j in [[m for m in range(3) if c.states[m] != "lifted"]]
             for f in c.forces] for _, _, cands in full]
    n_o = np.array([f[2] for f in frames]).reshape(-1, 3)
    lines = many_twist_lines(x, nrm, s_, t_, mu_, n_o, tips) if full else []
    outer = [outer_polygon(xt[:, :2], ln) for xt, ln in zip(x, lines, strict=True)]
    sampled: dict[int, tuple[Type3Curve, FloatArray, Evaluated]] = {}  # by position in ``full``
    todo = list(range(len(full)))
    while todo:
        reach = _reach(points, [outer[u] for u in todo])
        top = float(np.max(reach))
        if not top > _REACH:
            break
        cut = 0.5 * top if top > 0 else -np.inf  # this round: the farthest, and all within half of it
        batch = [u for u, r in zip(todo, reach.tolist(), strict=True) if r >= cut]
        todo = [u for u, r in zip(todo, reach.tolist(), strict=True) if _REACH < r < cut]
        # each triplet's rows of the stance's normalised arrays: the curve_of(st, idx) of each, to the bit
        curs = [Type3Curve(x[u], nrm[u], s_[u], t_[u], mu_[u], frames[u]) for u in batch]
        ends = [curve_ends_of(full[u][2]) for u in batch]
        phis = [np.concatenate([phi, e]) for phi, e in zip(sample_many(curs, samples), ends, strict=True)]
        for u, cur, phi, ev, e in zip(batch, curs, phis, evaluate_many(curs, phis, tangents=False), ends, strict=True):
            finer = samples
            # short feasible arcs: few of the sampled points (not the faces' ends after them) feasible
            while sample_finer(int(np.count_nonzero(ev[2][:len(phi) - len(e)])), finer):
                finer *= FINER
                phi = np.concatenate([cur.sample(finer), e])
                ev = evaluate_many([cur], [phi], tangents=False)[0]
            sampled[u] = (cur, phi, ev)
            points = np.concatenate([points, ev[0][ev[2]]])
    out: list[Piece] = []
    type3: list[Piece] = []
    start = 0
    for u, (place, idx, cands) in enumerate(full):  # in the triplets' order, as they came
        m = len(curves)
        if u in sampled:
            cur, phi, ev = sampled[u]
            piece = type3_piece(cur, phi, idx, st.k, m, ev, tangents=False)
            if piece is not None:
                type3.append(piece)
            known, at = phi[ev[2]], ev[0][ev[2]]
        else:
            cur = LazyCurve(x[u], nrm[u], s_[u], t_[u], mu_[u], frames[u])
            known, at = curve_ends_of(cands), np.zeros((0, 2))
        curves.append((cur, idx))
        if outers is not None:
            tip_phi = [c.phi for c in cands if c.kind == 1 and c.phi is not None]
            outers.append(TripletOuter(idx, m, lines[u], outer[u], known, at, u not in sampled,
                                       np.concatenate(tip_phi) if tip_phi else np.zeros((0, 3)),
                                       np.concatenate([c.points for c in cands]) if cands else np.zeros((0, 2))))
        out += pieces[start:place]
        if arrays is None:
            out += [segment_piece(c, idx, st.k, m, shared) for c in cands]
        else:  # the type-2 candidates (after the type-1) with their arrays in the stance's layout
            two = iter(arrays[u])
            out += [segment_piece(c, idx, st.k, m, shared) if c.kind != 2
                    else stance_piece(c, idx, st.k, m, *next(two)) for c in cands]
        start = place
    return sorted(out + pieces[start:] + type3, key=lambda q: q.kind)


def _reach(points: FloatArray, polys: list[FloatArray]) -> FloatArray:
    """How far each polygon reaches beyond the hull of ``points`` (its vertices' largest depth; -inf if empty)."""
    try:
        eq = ConvexHull(points).equations
    except (QhullError, ValueError):
        return np.full(len(polys), np.inf)
    return np.array([float(np.max(q @ eq[:, :2].T + eq[:, 2])) if len(q) else -np.inf for q in polys])


class _Facets:
    r"""The hull's facets ``eq``, to show a triplet full without growing the hull by the points since.

    A facet line that every new point lies on the inner side of (the test of :func:`_grow`) still
    supports the grown hull along the same edge (its two vertices stay extreme), so it is a facet of
    that hull too: a contact beyond it by more than :data:`_BEYOND` is beyond the grown hull by as
    much, and its triplet is full (neither inside nor touching it) without the grown hull being
    built. The margin, twice the touching level of :func:`many_pieces`, is far above the rounding of
    a facet recomputed from the same vertices. The new points' largest value on each facet is kept
    as they come (``restart`` when the hull has taken them in).
    """

    def __init__(self, p: FloatArray, eq: FloatArray) -> None:
        self.eq = eq
        far = (p @ eq[:, :2].T + eq[:, 2] > _BEYOND).tolist()  # (k, F): contact beyond facet
        self.far = [[f for f, v in enumerate(row) if v] for row in far]
        self.restart()

    def restart(self) -> None:
        self.top: FloatArray | None = None  # each facet's largest value at the points since
        self.seen = 0  # how many of the pending arrays ``top`` holds

    def beyond(self, idx: tuple[int, int, int], pending: list[FloatArray]) -> bool:
        """Whether a contact of the triplet ``idx`` lies beyond a facet that every pending point is inside."""
        cand = self.far[idx[0]] + self.far[idx[1]] + self.far[idx[2]]
        if not cand:
            return False
        if self.seen < len(pending):
            new = pending[self.seen] if self.seen == len(pending) - 1 else np.concatenate(pending[self.seen:])
            top = np.max(new @ self.eq[:, :2].T + self.eq[:, 2], axis=0)
            self.top = top if self.top is None else np.maximum(self.top, top)
            self.top_l = self.top.tolist()
            self.seen = len(pending)
        return any(self.top_l[f] <= 0.0 for f in cand)


def _grow(hull_pts: FloatArray, pending: list[FloatArray], p: FloatArray, eq: FloatArray | None,
          depth: FloatArray | None) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """The hull's vertices with the new points, every contact's depth outside it (None: no hull yet), its facets.

    When every new point lies inside the hull already (``eq``), nothing changes: no new hull.
    """
    new = np.concatenate(pending)
    if eq is not None and depth is not None and np.all(new @ eq[:, :2].T + eq[:, 2] <= 0.0):
        return hull_pts, depth, eq
    pts = np.concatenate([hull_pts, new])
    if len(pts) < 3:
        return pts, None, None
    try:
        h = ConvexHull(pts)
    except QhullError:
        return pts, None, None
    return pts[h.vertices], np.max(p @ h.equations[:, :2].T + h.equations[:, 2], axis=1), h.equations
