r"""Or & Rimon's analytic boundary of :math:`\tilde{\mathcal R}` for tame stances, certified (sections IV, VI).

For a tame 3-contact stance every boundary point of :math:`\tilde{\mathcal R}` lies on a
candidate curve of Corollary IV.3 (:mod:`solver.analytic_curves`): type-1 segments (tipping,
Lemma IV.1.2), type-2 segments (two contacts sliding, eq. (6)) and type-3 curves (all three
sliding, eqs. (3) and (7)). Every candidate point is *feasible* (its forces are in the cones and
balance gravity), and carries the outward normal of its piece: a straight piece's own normal, or,
on a type-3 curve, the normal of the curve's tangent (:meth:`Type3Curve.tangents`).

The region is the hull of the candidates. Its vertices, each with the supporting line of the
piece it lies on, form a :class:`~solver.certified.BoundaryRing`, certified exactly like the SOCP
region's: the ``hausdorff_bound`` bounds the distance between the analytic polygon and the
analytic boundary (the paper's curves). Each type-3 arc is refined along its own parameter, new
angles projected onto the curve, until that bound is at most the request's tolerance. A hull
vertex's normal is used only where its line supports the hull; whether the curves are
:math:`\tilde{\mathcal R}` at all is what the cross-check tests.

For *k* > 3 tame stances section VI states that :math:`\tilde{\mathcal R}` is the hull of the
triplets' regions; that hull is computed (an inner bound, flagged ``inner_bound_only``), skipping
every tame triplet whose support triangle lies inside the hull already found (its region lies in
its triangle, Theorem 1). No conic solver is used here.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from solver.analytic_curves import Candidate, Type3Curve, type1_candidates, type2_candidates
from solver.certified import STATE_NAMES, BoundaryRing, CertifiedRegion, certify, finish
from solver.stance import Stance

__all__ = ["AnalyticRegion", "analytic_region", "DEFAULT_SAMPLES", "FLOOR"]

FloatArray = NDArray[np.float64]
#: Samples of each of the three parametrisations of a type-3 curve before refinement.
DEFAULT_SAMPLES = 24
#: What the analytic method certifies at best, in stance scales (closed forms and Newton to ~1e-12).
FLOOR = 1e-9
#: Coincidence of candidate points (stance scales): parametrisations and double roots repeat points.
_EPS = 1e-9
#: Refinement limits: rounds, points, and pieces one arc is split into per round.
_MAX_ROUNDS = 40
_MAX_POINTS = 3000
_MAX_SPLIT = 24
#: Tries at one edge (even split, then guesses crowded towards the ends).
_ATTEMPTS = 3
#: How far (rad) a vertex's normal may lie past an edge's own normal and still certify it (rounding of
#: tangents: on a densely sampled arc the chord normals and the tangent normals differ by little).
_SIDE = 1e-6
_FRICTIONLESS = 1e-6
_CODE = {name: i for i, name in enumerate(STATE_NAMES)}


@dataclass(eq=False)
class AnalyticRegion(CertifiedRegion):
    """The analytic region: a :class:`~solver.certified.CertifiedRegion` and its candidates.

    Attributes
    ----------
    candidate_points, candidate_forces, candidate_types
        Every feasible candidate (n, 2) in m, its forces (n, k, 3) in N and its curve type (n,).
    inner_bound_only, skipped_triplets
        For *k* > 3: always True, and the triplets that are not tame (their type-1 segments only).
    """

    candidate_points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    candidate_forces: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    candidate_types: NDArray[np.int_] = field(default_factory=lambda: np.zeros(0, int))
    inner_bound_only: bool = False
    skipped_triplets: list[tuple[int, int, int]] = field(default_factory=list)


@dataclass
class _Piece:
    """Candidate points of one curve, in the normalised frame of the whole stance."""

    kind: int  # 1, 2, 3; 0 for a quasi-flat contact's own point
    curve: int  # straight pieces: an id shared by their two end points; -1 otherwise
    triplet: int  # index of the type-3 curve its angles belong to (-1: none)
    points: FloatArray  # (n, 2)
    forces: FloatArray  # (n, k, 3) in weights
    states: NDArray[np.int8]  # (k,)
    phi: FloatArray | None  # (n, 3) angles of (5) on the triplet's contacts
    normals: FloatArray  # (n, 2) unit, unoriented; NaN where none
    speed: FloatArray | None = None  # (n,) type 3: how fast the COM moves per unit angle along the curve


def _perp(v: FloatArray) -> FloatArray:
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.stack((v[..., 1], -v[..., 0]), axis=-1) / np.hypot(v[..., 0], v[..., 1])[..., None]
    return np.asarray(n)


def _globalise(c: Candidate, idx: tuple[int, ...], k: int) -> tuple[FloatArray, NDArray[np.int8]]:
    forces = np.zeros((len(c.points), k, 3))
    states = np.zeros(k, np.int8)
    for local, g in enumerate(idx):
        forces[:, g] = c.forces[:, local]
        states[g] = _CODE[c.states[local]]
    return forces, states


def _triplet_pieces(st: Stance, idx: tuple[int, int, int], samples: int, curve0: int,
                    curves: list[tuple[Type3Curve, tuple[int, ...]]]) -> list[_Piece]:
    """All candidate pieces of the sub-stance ``idx`` (normalised frame of the whole stance)."""
    sel = list(idx)
    x = (st.positions[sel] - st.centroid) / st.scale
    n, mu = st.normals[sel], st.mu[sel]
    s, t = st.tangents[0][sel], st.tangents[1][sel]
    out: list[_Piece] = []
    m = len(curves)
    cur = Type3Curve(x, n, s, t, mu, _frame(x))
    curves.append((cur, idx))
    for c in type1_candidates(x, n, mu, curve0, s, t) + type2_candidates(x, n, s, t, mu, curve0 + 10):
        forces, states = _globalise(c, idx, st.k)
        nrm = np.broadcast_to(_perp(c.points[-1] - c.points[0]), (len(c.points), 2)).copy()
        out.append(_Piece(c.kind, c.curve, m, c.points, forces, states, c.phi, nrm))
    piece = _type3_piece(cur, cur.sample(samples), idx, st.k, m)
    if piece is not None:
        out.append(piece)
    return out


def _type3_piece(cur: Type3Curve, phi: FloatArray, idx: tuple[int, ...], k: int, m: int) -> _Piece | None:
    c3 = cur.candidate(phi)
    if c3 is None:
        return None
    forces, states = _globalise(c3, idx, k)
    assert c3.phi is not None
    tphi, dx = cur.tangents(c3.phi)
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.hypot(dx[:, 0], dx[:, 1]) / np.sqrt((tphi * tphi).sum(axis=1))
    return _Piece(3, -1, m, c3.points, forces, states, c3.phi, _perp(dx), speed)


def _frame(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(s_o, t_o, n_o) of the base plane through three points, e . n_o >= 0 (plain floats: tiny)."""
    (p0, p1, p2), (q0, q1, q2), (r0, r1, r2) = x.tolist()
    a0, a1, a2, b0, b1, b2 = q0 - p0, q1 - p1, q2 - p2, r0 - p0, r1 - p1, r2 - p2
    n0, n1, n2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if n2 < 0:
        nn = -nn
    n0, n1, n2 = n0 / nn, n1 / nn, n2 / nn
    e0, e1 = (1.0, 0.0) if abs(n0) < 0.9 else (0.0, 1.0)
    d = e0 * n0 + e1 * n1
    s0, s1, s2 = e0 - d * n0, e1 - d * n1, -d * n2
    ns = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    s0, s1, s2 = s0 / ns, s1 / ns, s2 / ns
    return (np.array([s0, s1, s2]), np.array([n1 * s2 - n2 * s1, n2 * s0 - n0 * s2, n0 * s1 - n1 * s0]),
            np.array([n0, n1, n2]))


def _not_applicable(st: Stance, reason: str, t0: float, tol: float) -> AnalyticRegion:
    return AnalyticRegion("not_applicable", st.scale, st.weight, reason=reason, tolerance=tol,
                          seconds=time.perf_counter() - t0)


def analytic_region(stance: Stance, tolerance: float | None = None, samples: int = DEFAULT_SAMPLES) -> AnalyticRegion:
    r"""The analytic feasible COM region :math:`\tilde{\mathcal R}` (Or & Rimon, Corollary IV.3), certified.

    Parameters
    ----------
    stance
        The stance; *k* = 3 tame stances are exact up to the certified bound, *k* > 3 tame
        stances give the hull of the tame triplets' regions plus the two-contact segments and
        the quasi-flat contacts' own points (section VI; an inner bound).
    tolerance
        Target certified bound (m) between the analytic polygon and the paper's curves; default
        ``1e-4`` times the stance diameter. Below :data:`FLOOR` stance scales the refinement stops
        there, with ``converged`` false and a warning.
    samples
        Samples of each of the three parametrisations of the type-3 curves (before refinement).

    Returns
    -------
    AnalyticRegion
        Status ``not_applicable`` (with a reason) for *k* < 3, non-tame stances, collinear
        contacts and frictionless contacts; never a wrong polygon.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> r = analytic_region(st)
    >>> r.status, round(r.area, 12), r.hausdorff_bound < 1e-9
    ('bounded', 0.5, True)
    >>> analytic_region(Stance([[0, 0, 0], [1, 0, 0]], [[0, 0, 1]] * 2)).reason
    'needs at least 3 contacts (got 2)'
    """
    t0 = time.perf_counter()
    k = stance.k
    tol = 1e-4 * stance.diameter if tolerance is None else float(tolerance)
    if k < 3:
        return _not_applicable(stance, f"needs at least 3 contacts (got {k})", t0, tol)
    if np.any(stance.mu < _FRICTIONLESS):
        return _not_applicable(stance, "frictionless contacts (mu = 0) are outside the boundary parametrisation (5)",
                               t0, tol)
    if k == 3 and stance.base_plane is None:
        return _not_applicable(stance, "degenerate base plane: the three contacts are collinear", t0, tol)
    if not stance.tame:
        return _not_applicable(stance, "stance is not tame" if k == 3 else f"k={k} > 3 stance is not tame", t0, tol)
    pieces: list[_Piece] = []
    curves: list[tuple[Type3Curve, tuple[int, ...]]] = []
    skipped: list[tuple[int, int, int]] = []
    if k == 3:
        pieces = _triplet_pieces(stance, (0, 1, 2), samples, 0, curves)
    else:
        pieces, skipped = _many(stance, samples, curves)
    for i in np.flatnonzero(stance.quasi_flat_contacts):  # a quasi-flat contact holds the body alone
        f = np.zeros((1, k, 3))
        f[0, i, 2] = 1.0
        states = np.zeros(k, np.int8)
        states[i] = _CODE["sticking"]
        x0 = (stance.positions[i, :2] - stance.centroid[:2]) / stance.scale
        pieces.append(_Piece(0, -10 - int(i), -1, x0[None, :], f, states, None, np.full((1, 2), np.nan)))
    region = _certified(stance, pieces, curves, tol)
    region.inner_bound_only = k > 3
    region.skipped_triplets = skipped
    if k > 3:
        region.extras.update(inner_bound_only=True, skipped_triplets=[list(t) for t in skipped])
    region.seconds = time.perf_counter() - t0
    return region


def _many(st: Stance, samples: int, curves: list[tuple[Type3Curve, tuple[int, ...]]]
          ) -> tuple[list[_Piece], list[tuple[int, int, int]]]:
    """Pieces of every triplet whose triangle is not inside the hull found so far (largest first)."""
    p = (st.positions[:, :2] - st.centroid[:2]) / st.scale
    trips = list(itertools.combinations(range(st.k), 3))
    a = [abs((p[j, 0] - p[i, 0]) * (p[m, 1] - p[i, 1]) - (p[j, 1] - p[i, 1]) * (p[m, 0] - p[i, 0]))
         for i, j, m in trips]
    pieces: list[_Piece] = []
    skipped: list[tuple[int, int, int]] = []
    hull_eq: FloatArray | None = None
    for order, t in enumerate(sorted(range(len(trips)), key=lambda i: -a[i])):
        idx = trips[t]
        sub = Stance(st.positions[list(idx)], st.normals[list(idx)], st.mu[list(idx)])
        tame = sub.base_plane is not None and sub.tame
        if tame and hull_eq is not None:
            depth = np.max(p[list(idx)] @ hull_eq[:, :2].T + hull_eq[:, 2], axis=1)
            if np.all(depth < -1e-9):
                continue  # Theorem 1: a tame triplet's region lies in its triangle, already inside
            if np.all(depth <= 1e-12):  # inside, touching the hull: only its edges' segments can lie on it
                x = (st.positions[list(idx)] - st.centroid) / st.scale
                for c in type1_candidates(x, sub.normals, sub.mu, 1000 * order):
                    forces, states = _globalise(c, idx, st.k)
                    nrm = np.broadcast_to(_perp(c.points[-1] - c.points[0]), (len(c.points), 2)).copy()
                    pieces.append(_Piece(1, c.curve, -1, c.points, forces, states, None, nrm))
                continue
        if not tame:
            skipped.append(idx)  # its type-1 segments (two-contact problems) are still valid candidates
            x = (st.positions[list(idx)] - st.centroid) / st.scale
            for c in type1_candidates(x, sub.normals, sub.mu, 1000 * order):
                forces, states = _globalise(c, idx, st.k)
                nrm = np.broadcast_to(_perp(c.points[-1] - c.points[0]), (len(c.points), 2)).copy()
                pieces.append(_Piece(1, c.curve, -1, c.points, forces, states, None, nrm))
        else:
            pieces += _triplet_pieces(st, idx, samples, 1000 * order, curves)
        pts = np.concatenate([q.points for q in pieces]) if pieces else np.zeros((0, 2))
        if len(pts) >= 3:
            try:
                hull_eq = ConvexHull(pts).equations
            except QhullError:
                hull_eq = None
    return sorted(pieces, key=lambda q: q.kind), sorted(skipped)


@dataclass
class _Hull:
    """The hull of all candidates: vertices, their coincident rows, the ring built on them."""

    verts: NDArray[np.intp]
    ring: BoundaryRing
    rows: NDArray[np.intp]  # (2m,) candidate row of each ring entry
    edge_gap: FloatArray  # (m,) gap of each hull edge
    edge_exact: NDArray[np.bool_]
    outer: FloatArray
    slack: float
    vertex_rows: list[list[int]]  # the candidate rows that coincide with each hull vertex


def _certified(st: Stance, pieces: list[_Piece], curves: list[tuple[Type3Curve, tuple[int, ...]]], tol: float) -> AnalyticRegion:
    """Hull, ring and certificate of the candidates, refining type-3 arcs until the bound is met."""
    scale = st.scale
    target = max(tol, 2 * FLOOR * scale) / scale
    tried: dict[tuple[int, int], int] = {}
    hull: _Hull | None = None
    for _ in range(_MAX_ROUNDS):
        flat = _flatten(pieces, st.k)
        hull = _hull(st, flat)
        if hull is None:
            break
        open_ = (hull.edge_gap > target) & ~hull.edge_exact
        if not np.any(open_):
            break
        # Refine towards the target in steps, the worst edges first, so that a point budget spent
        # before the target is reached leaves a bound that is even around the ring.
        worst = float(np.max(np.where(open_ & np.isfinite(hull.edge_gap), hull.edge_gap, 0.0)))
        level = max(target, worst / 16)
        todo = np.flatnonzero(open_ & ~(hull.edge_gap <= level)).tolist()
        before = sum(tried.values())
        new = _refine(flat, hull, todo, level, curves, tried, st.k)
        if sum(tried.values()) == before or sum(len(q.points) for q in pieces) > _MAX_POINTS:
            break  # every open edge has had all its tries, or the budget is spent
        pieces += new
    flat = _flatten(pieces, st.k)
    common: dict[str, Any] = dict(
        candidate_points=st.centroid[:2] + scale * flat["points"],
        candidate_forces=flat["forces"] * st.weight,
        candidate_types=flat["kind"],
        tolerance=tol,
    )
    if len(flat["points"]) == 0:
        return AnalyticRegion("empty", scale, st.weight, **common)
    if hull is None:
        from solver.polygon import canonical_polygon

        poly = canonical_polygon(common["candidate_points"])
        return AnalyticRegion("degenerate", scale, st.weight, polygon=poly, hausdorff_bound=0.0, **common)
    out = AnalyticRegion("bounded", scale, st.weight, ring=hull.ring, **common)
    gaps = np.concatenate([hull.edge_gap[:, None], np.zeros((len(hull.edge_gap), 1))], axis=1).ravel()
    limit = f"the budget of {_MAX_POINTS} candidate points" if len(flat["points"]) > _MAX_POINTS else ""
    finish(out, scale * (gaps + hull.slack), scale * hull.outer + st.centroid[:2], 2 * FLOOR * scale,
           1e-12 * scale, limit)
    return out


def _flatten(pieces: list[_Piece], k: int) -> dict[str, Any]:
    counts = [len(q.points) for q in pieces]
    phi = [q.phi if q.phi is not None else np.full((len(q.points), 3), np.nan) for q in pieces]
    return {
        "points": np.concatenate([q.points for q in pieces]) if pieces else np.zeros((0, 2)),
        "normals": np.concatenate([q.normals for q in pieces]) if pieces else np.zeros((0, 2)),
        "forces": np.concatenate([q.forces for q in pieces]) if pieces else np.zeros((0, k, 3)),
        "states": np.repeat(np.array([q.states for q in pieces], np.int8).reshape(-1, k), counts, axis=0),
        "kind": np.repeat([q.kind for q in pieces], counts).astype(int),
        "curve": np.repeat([q.curve for q in pieces], counts).astype(int),
        "triplet": np.repeat([q.triplet for q in pieces], counts).astype(int),
        "phi": np.concatenate(phi) if pieces else np.zeros((0, 3)),
        "speed": np.concatenate([q.speed if q.speed is not None else np.full(len(q.points), np.nan) for q in pieces])
        if pieces else np.zeros(0),
    }


def _near_pairs(pts: FloatArray, verts: NDArray[np.intp], eps: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs (a, c) with ``|pts[verts[a]] - pts[c]| <= eps``, sorted by a then c (no dense matrix)."""
    order = np.argsort(pts[:, 0], kind="stable")
    xs = pts[order, 0]
    vx = pts[verts, 0]
    lo = np.searchsorted(xs, vx - eps, "left")
    hi = np.searchsorted(xs, vx + eps, "right")
    cnt = hi - lo
    vi = np.repeat(np.arange(len(verts)), cnt)
    ci = order[np.repeat(lo - np.cumsum(cnt) + cnt, cnt) + np.arange(len(vi))]
    dx, dy = pts[verts[vi], 0] - pts[ci, 0], pts[verts[vi], 1] - pts[ci, 1]
    ok = dx * dx + dy * dy <= eps * eps
    return vi[ok], ci[ok]


def _hull(st: Stance, flat: dict[str, Any]) -> _Hull | None:
    """The ring of the candidates' hull: each vertex with the supporting line of each edge's piece.

    Every vertex carries the normals of the candidates that coincide with it, oriented outward
    and kept only where their line supports the hull (a tolerance of :data:`_EPS`, added to the
    bound as ``slack``). An edge that lies on one straight piece (type 1 or 2) is exact and takes
    that piece's normal at both ends; any other edge takes, at its start, the valid normal just
    before its own and, at its end, the one just after: the tightest lines that certify it.
    """
    pts = flat["points"]
    if len(pts) < 3:
        return None
    try:
        h = ConvexHull(pts)
    except QhullError:
        return None
    if h.volume <= 1e-14:
        return None
    verts = np.asarray(h.vertices)
    vp = pts[verts]
    step = np.hypot(*(vp - np.roll(vp, 1, axis=0)).T)
    verts = verts[step > _EPS] if np.any(step > _EPS) else verts[:1]
    m = len(verts)
    if m < 3:
        return None
    vp = pts[verts]
    centre = vp.mean(axis=0)
    vi, ci = _near_pairs(pts, verts, _EPS)
    nrm = flat["normals"][ci]
    nrm = np.where(((nrm * (vp[vi] - centre)).sum(axis=1) < 0)[:, None], -nrm, nrm)
    # A line supports a convex polygon at a vertex iff both neighbours lie below it; only lines
    # that tilt within _EPS past a neighbour are checked against every vertex.
    here = (nrm * vp[vi]).sum(axis=1)
    local = np.maximum((nrm * vp[(vi - 1) % m]).sum(axis=1), (nrm * vp[(vi + 1) % m]).sum(axis=1)) - here
    viol = np.where(local <= 0, 0.0, local)
    near_edge = np.flatnonzero((local > 0) & (local <= _EPS))
    if len(near_edge):
        viol[near_edge] = np.max(nrm[near_edge] @ vp.T, axis=1) - here[near_edge]
    valid = np.isfinite(viol) & (viol <= _EPS)
    slack = float(np.max(viol[valid], initial=0.0))
    kind, curve = flat["kind"][ci].tolist(), flat["curve"][ci].tolist()
    rows_of: list[list[int]] = [[] for _ in range(m)]
    for r, a in enumerate(vi.tolist()):
        rows_of[a].append(r)
    e = np.roll(vp, -1, axis=0) - vp
    base = np.arctan2(-e[:, 0], e[:, 1]).tolist()  # each edge's outward normal
    ang = np.arctan2(nrm[:, 1], nrm[:, 0]).tolist()
    ok = valid.tolist()
    pick = [-1] * (2 * m)  # the near pair whose normal each ring entry takes (-1: none)
    rep = [0] * (2 * m)  # the near pair whose forces and states it shows
    typ_of = [0] * (2 * m)
    label = [-1] * (2 * m)  # the near pair whose states label the edge
    exact_l = [False] * (2 * m)
    for a in range(m):
        b = a + 1 if a + 1 < m else 0
        ra, rb = rows_of[a], rows_of[b]
        at_b = {(kind[r], curve[r]): r for r in rb if kind[r] in (1, 2)}
        shared = sorted((kind[r], curve[r], r) for r in ra if (kind[r], curve[r]) in at_b)
        if shared:
            t, cid, sa = shared[0]
            sb = at_b[(t, cid)]
            if ok[sa] and ok[sb]:
                pick[2 * a], pick[2 * a + 1] = sa, sb
            rep[2 * a], rep[2 * a + 1], label[2 * a] = sa, sb, sa
            typ_of[2 * a], exact_l[2 * a] = t, True
            continue
        sa, sb = _closest(ra, ok, ang, base[a], -1), _closest(rb, ok, ang, base[a], +1)
        pick[2 * a], pick[2 * a + 1] = sa, sb
        rep[2 * a], rep[2 * a + 1] = (sa if sa >= 0 else ra[0]), (sb if sb >= 0 else rb[0])
        three = [r for r in ra + rb if kind[r] == 3]
        if three:
            typ_of[2 * a], label[2 * a] = 3, three[0]
    picked = np.array(pick)
    ring_n = np.where((picked >= 0)[:, None], nrm[np.maximum(picked, 0)], np.nan)
    ring_rows = ci[np.array(rep)]
    lab = np.array(label)
    edge_states = np.where((lab >= 0)[:, None], flat["states"][ci[np.maximum(lab, 0)]], -1).astype(np.int8)
    edge_type = np.array(typ_of, np.int8)
    exact = np.array(exact_l)
    points = np.repeat(vp, 2, axis=0)
    points[1::2] = np.roll(vp, -1, axis=0)
    values = (ring_n * points).sum(axis=1)
    forces = flat["forces"][ring_rows] * st.weight
    ring = BoundaryRing(points, ring_n, values, forces, flat["states"][ring_rows], edge_type, edge_states, exact)
    gaps, outer = certify(ring, 0.0)
    gaps = np.where(np.isfinite(gaps), gaps, np.inf)
    # World coordinates for the region; the refinement reads the normalised gaps.
    world = BoundaryRing(st.centroid[:2] + st.scale * points, ring_n, st.scale * values + ring_n @ st.centroid[:2],
                         forces, ring.states, edge_type, edge_states, exact)
    cands = ci.tolist()
    return _Hull(verts, world, ring_rows, gaps[0::2], exact[0::2], outer, slack,
                 [[cands[r] for r in rows] for rows in rows_of])


def _closest(rows: list[int], ok: list[bool], ang: list[float], base: float, side: int) -> int:
    """The valid normal at a vertex nearest the edge's own normal, from the edge's ``side`` (-1 before, +1 after)."""
    best, pick = math.inf, -1
    for r in rows:
        if ok[r]:
            off = side * (((ang[r] - base + math.pi) % (2 * math.pi)) - math.pi)
            if -_SIDE <= off < best:
                best, pick = off, r
    return pick


def _refine(flat: dict[str, Any], hull: _Hull, todo: list[int], target: float, curves: list[tuple[Type3Curve, tuple[int, ...]]],
            tried: dict[tuple[int, int], int], k: int) -> list[_Piece]:
    r"""New type-3 points on the arcs of the edges ``todo``, by interpolated angles projected onto the curve.

    An edge is refined when both ends carry angles of the same triplet's curve (type-3 points,
    type-2 end points, type-1 end points with the lifted contact's angle taken from the other
    end); the arc is split into :math:`\lceil 1.2\sqrt{\text{gap}/\text{tol}}\rceil` pieces.
    """
    phi, trip = flat["phi"], flat["triplet"]
    guesses: dict[int, list[FloatArray]] = {}
    values: dict[int, list[list[FloatArray]]] = {}
    walks: dict[int, list[tuple[FloatArray, FloatArray, FloatArray]]] = {}
    for j in todo:
        ra, rb = _pair(hull, j, flat)
        attempt = tried.get((ra, rb), 0)
        if attempt >= _ATTEMPTS or (trip[ra] < 0 and trip[rb] < 0):
            continue
        tried[(ra, rb)] = attempt + 1
        a, b = phi[ra], phi[rb]
        if trip[ra] != trip[rb]:  # a bridge between two triplets' regions: walk each curve towards it
            for start, end in ((ra, rb), (rb, ra)):
                if flat["kind"][start] == 3:
                    chord = flat["points"][end] - flat["points"][start]
                    dist = np.asarray(float(np.hypot(*chord)) * 0.5 ** np.arange(2, 8), dtype=np.float64)
                    walks.setdefault(int(trip[start]), []).append((phi[start], chord, dist))
            continue
        both = np.isfinite(a) & np.isfinite(b)
        if not np.any(both):
            continue
        gap = float(hull.edge_gap[j])
        pieces = 2 if not math.isfinite(gap) else int(min(_MAX_SPLIT, max(2, math.ceil(1.2 * math.sqrt(gap / target)))))
        frac = np.arange(1, pieces)[:, None] / pieces
        delta = (b - a + np.pi) % (2 * np.pi) - np.pi
        t = int(trip[ra])
        va, vb = flat["speed"][ra], flat["speed"][rb]
        even = bool(np.isfinite(va) and np.isfinite(vb) and 0.25 <= va / vb <= 4.0)
        if attempt == 0 and np.all(both):  # two points of the curve: interpolate, then project
            guesses.setdefault(t, []).append(a + frac * delta)
            if even:
                continue
        # Where the COM moves much faster in angle space at one end than at the other, interpolated
        # angles bunch up at the slow end: also step along the curve's tangent from each end that is
        # a curve point, a COM distance at a time ...
        for start, end in ((ra, rb), (rb, ra)):
            if flat["kind"][start] == 3:
                chord = flat["points"][end] - flat["points"][start]
                steps = np.concatenate([frac[:, 0], 0.5 ** np.arange(2, 6)])  # short steps are accurate
                walks.setdefault(t, []).append((phi[start], chord, steps * float(np.hypot(*chord)) / max(attempt, 1)))
        if attempt == 0 and np.all(both):
            continue
        # ... and, at a junction or a missed branch, every curve point at interpolated values of an
        # angle both ends know.
        ax = int(np.argmax(np.where(both, np.abs(delta), -1.0)))
        per_axis = values.setdefault(t, [[], [], []])
        per_axis[ax].append(a[ax] + frac[:, 0] * delta[ax])
    out: list[_Piece] = []
    for t, todo_walks in walks.items():
        _walk(curves[t][0], todo_walks, guesses.setdefault(t, []))
    for t in sorted(set(guesses) | set(values)):
        cur, idx = curves[t]
        parts = []
        if t in guesses:
            new_phi, ok = cur.project(np.concatenate(guesses[t]))
            parts.append(new_phi[ok])
        if t in values:
            parts.append(cur.sample_at([np.concatenate(v) if v else np.zeros(0) for v in values[t]]))
        piece = _type3_piece(cur, np.concatenate(parts), idx, k, t)
        if piece is not None:
            out.append(piece)
    return out


def _walk(cur: Type3Curve, walks: list[tuple[FloatArray, FloatArray, FloatArray]], guesses: list[FloatArray]) -> None:
    """Guesses along the curve's tangent at each ``phi``, the COM moving ``dist`` towards ``chord``'s side."""
    phi = np.array([w[0] for w in walks])
    tphi, dx = cur.tangents(phi)
    speed = np.hypot(dx[:, 0], dx[:, 1])
    for (p0, chord, dist), tp, d, v in zip(walks, tphi, dx, speed.tolist(), strict=True):
        if v > 0 and math.isfinite(v):
            sign = 1.0 if float(d @ chord) >= 0 else -1.0
            guesses.append(p0 + sign * (dist / v)[:, None] * tp)


def _pair(hull: _Hull, j: int, flat: dict[str, Any]) -> tuple[int, int]:
    """The candidate rows at the ends of hull edge ``j`` to refine from: on one triplet's curve if any.

    A vertex often carries rows of several triplets (a contact is in many): prefer a pair from
    the same triplet, type-3 rows first, so that the arc between them can be followed.
    """
    m = len(hull.vertex_rows)
    rows_a, rows_b = hull.vertex_rows[j], hull.vertex_rows[(j + 1) % m]
    trip, kind = flat["triplet"], flat["kind"]
    best: tuple[int, int, int] | None = None
    for ra in rows_a:
        for rb in rows_b:
            if trip[ra] >= 0 and trip[ra] == trip[rb]:
                score = int(kind[ra] == 3) + int(kind[rb] == 3)
                if best is None or score > best[0]:
                    best = (score, ra, rb)
    if best is not None:
        return best[1], best[2]
    return int(hull.rows[2 * j]), int(hull.rows[2 * j + 1])
