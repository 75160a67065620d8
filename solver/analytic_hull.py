r"""The ring of the analytic candidates' hull: each vertex with the supporting line of each edge's piece.

Every hull vertex carries the normals of the candidates that coincide with it, oriented outward and
kept only where their line supports the hull; an edge along one straight piece is exact and takes
that piece's normal at both ends, any other edge the tightest valid normals on either side. The
result is a :class:`~solver.certified.BoundaryRing`, certified like the SOCP's.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from solver.analytic_corner import CornerProver
from solver.analytic_near import vertex_rows
from solver.analytic_pieces import Piece
from solver.certified import BoundaryRing, certify
from solver.contact_state import LIFT_TOL, LIFTED
from solver.face_lift import split_at_lift
from solver.stance import Stance

__all__ = ["Hull", "flatten", "hull_ring", "lift_rule", "pair"]

FloatArray = NDArray[np.float64]
#: Coincidence of candidate points (stance scales): parametrisations and double roots repeat points.
EPS = 1e-9
#: How far (rad) a vertex's normal may lie past an edge's own normal and still certify it (rounding of
#: tangents: on a densely sampled arc the chord normals and the tangent normals differ by little).
_SIDE = 1e-6


@dataclass
class Hull:
    """The hull of all candidates: vertices, their coincident rows, the ring built on them."""

    verts: NDArray[np.intp]
    ring: BoundaryRing
    rows: NDArray[np.intp]  # (2m,) candidate row of each ring entry
    edge_gap: FloatArray  # (m,) gap of each hull edge
    edge_exact: NDArray[np.bool_]
    outer: FloatArray
    slack: float
    vertex_rows: list[list[int]]  # the candidate rows that coincide with each hull vertex


def flatten(pieces: list[Piece], k: int) -> dict[str, Any]:
    """All pieces' candidate rows as parallel arrays (points, normals, forces, states, kind, curve, ...).

    The optional per-row fields (NaN where a piece has none) are filled into one NaN array each, slice
    by slice: a NaN block per piece to concatenate cost a numpy call per piece and field.
    """
    counts = [len(q.points) for q in pieces]
    total = sum(counts)
    ends = list(itertools.accumulate(counts))
    optional: dict[str, FloatArray] = {}
    for name, shape in (("phi", (3,)), ("speed", ()), ("tphi", (3,)), ("dcom", (2,))):
        out = np.full((total, *shape), np.nan)
        for q, stop, n in zip(pieces, ends, counts, strict=True):
            v = getattr(q, name)
            if v is not None:
                out[stop - n : stop] = v
        optional[name] = out
    return {
        "points": np.concatenate([q.points for q in pieces]) if pieces else np.zeros((0, 2)),
        "normals": np.concatenate([q.normals for q in pieces]) if pieces else np.zeros((0, 2)),
        "forces": np.concatenate([q.forces for q in pieces]) if pieces else np.zeros((0, k, 3)),
        "states": np.repeat(np.array([q.states for q in pieces], np.int8).reshape(-1, k), counts, axis=0),
        "kind": np.repeat([q.kind for q in pieces], counts).astype(int),
        "curve": np.repeat([q.curve for q in pieces], counts).astype(int),
        "triplet": np.repeat([q.triplet for q in pieces], counts).astype(int),
        **optional,
    }


def hull_ring(st: Stance, flat: dict[str, Any], prove: bool = False,
              triplets: list[tuple[int, ...]] | None = None) -> Hull | None:
    """The ring of the candidates' hull: each vertex with the supporting line of each edge's piece.

    Every vertex carries the normals of the candidates that coincide with it, oriented outward
    and kept only where their line supports the hull (a tolerance of :data:`EPS`, added to the
    bound as ``slack``). An edge that lies on one straight piece (type 1 or 2) is exact and takes
    that piece's normal at both ends; any other edge takes, at its start, the valid normal just
    before its own and, at its end, the one just after: the tightest lines that certify it.

    With ``prove`` (once the refinement has stalled) a vertex at a corner (a segment's end, a
    contact's point) also takes its edges' own normals where duality proves them
    (:class:`~solver.analytic_corner.CornerProver`; ``triplets`` are the contacts of each
    triplet's curve), and a vertex with no normal at all leaves the ring.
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
    dv = vp - vp[np.arange(-1, len(vp) - 1)]  # each vertex from the one before it
    apart = np.hypot(dv[:, 0], dv[:, 1]) > EPS
    verts = verts[apart] if apart.any() else verts[:1]
    m = len(verts)
    if m < 3:
        return None
    vp = pts[verts]
    centre = vp.mean(axis=0)
    vi, ci = vertex_rows(pts, flat["normals"], flat["kind"], verts, EPS)
    nrm = flat["normals"][ci]
    nrm = np.where(((nrm * (vp[vi] - centre)).sum(axis=1) < 0)[:, None], -nrm, nrm)
    # A line supports a convex polygon at a vertex iff both neighbours lie below it; only lines
    # that tilt within EPS past a neighbour are checked against every vertex.
    here = (nrm * vp[vi]).sum(axis=1)
    local = np.maximum((nrm * vp[(vi - 1) % m]).sum(axis=1), (nrm * vp[(vi + 1) % m]).sum(axis=1)) - here
    viol = np.where(local <= 0, 0.0, local)
    near_edge = np.flatnonzero((local > 0) & (local <= EPS))
    if len(near_edge):
        viol[near_edge] = np.max(nrm[near_edge] @ vp.T, axis=1) - here[near_edge]
    valid = np.isfinite(viol) & (viol <= EPS)
    slack = float(np.max(viol[valid], initial=0.0))
    # A vertex none of whose normals supports the hull (a type-1 end where other triplets' curves
    # pass just outside its segment, a sample on a tight turn of a curve) leaves both its edges
    # uncertified. With ``prove`` it leaves the ring: it lies under its neighbours' lines (they were
    # checked against it), so the edge that skips it is certified by them, its depth in that gap.
    # Only once the refinement has stalled: its rows are what refines the two edges.
    has = np.bincount(vi[valid], minlength=m) > 0
    prover = None
    if prove:
        # Corners (a segment's end, a contact's point) prove the hull edges' own normals by duality
        # (solver.analytic_corner): a vertex with no supporting normal of its own may have them.
        prover = CornerProver(st, flat, vp, (vi, ci, nrm), triplets or [], EPS)
        e0 = np.roll(vp, -1, axis=0) - vp
        own = np.stack([e0[:, 1], -e0[:, 0]], axis=1) / np.hypot(e0[:, 0], e0[:, 1])[:, None]
        for a in np.flatnonzero(~has).tolist():
            if prover.corner(a) and (math.isfinite(prover.slack(a, own[a])) or math.isfinite(prover.slack(a, own[a - 1]))):
                has[a] = True
    orig = np.arange(m)  # each vertex's index before the drop (the prover's)
    if prove and not np.all(has) and np.count_nonzero(has) >= 3:
        new_index = np.cumsum(has) - 1
        kept = np.flatnonzero(has)
        sel = has[vi]
        verts, vp, m, orig = verts[has], vp[has], int(np.count_nonzero(has)), kept
        vi, ci, nrm, valid, viol = new_index[vi[sel]], ci[sel], nrm[sel], valid[sel], viol[sel]
    kind, curve = flat["kind"][ci], flat["curve"][ci]
    start = np.searchsorted(vi, np.arange(m))  # each vertex's rows are contiguous (vi ascending), never empty
    nxt = np.arange(1, m + 1)  # the end vertex b of each edge a
    nxt[-1] = 0
    vb = vp[nxt]
    e = vb - vp
    base = np.arctan2(-e[:, 0], e[:, 1])  # each edge's outward normal
    ang = np.arctan2(nrm[:, 1], nrm[:, 0])
    # An edge along one straight piece is exact: that piece's normal at both ends.
    sh_a, sh_b = _shared(vi, kind, curve, m)
    # Any other edge: at its start the valid normal just before its own, at its end the one just after.
    sa = _closest(vi, start, valid, -_wrap(ang - base[vi]))
    sb = _closest(vi, start, valid, _wrap(ang - base[(vi - 1) % m]))[nxt]
    pair_ok = valid[np.maximum(sh_a, 0)] & valid[np.maximum(sh_b, 0)]
    shared = _on_piece(sh_a, pair_ok, sa, sb)  # sh_a, sh_b are read only where it holds
    sb_normal = sb.copy()
    # A valid normal supports the hull to EPS, so it lies at most about EPS / |e| past the edge's
    # own normal (the other end is under its line): on a tiny edge the two may come in reverse order.
    both = ~shared & (sa >= 0) & (sb >= 0)
    turn = _wrap(ang[sb] - ang[sa])
    reach = 4 * _SIDE + 2 * EPS / np.maximum(np.hypot(e[:, 0], e[:, 1]), EPS)
    maybe = np.flatnonzero(both & (turn < 0) & (turn > -reach * (1 + 1e-9)))
    for a in maybe.tolist():  # rare; judged as one edge at a time always was, to the last bit
        b = int(nxt[a])
        reverse = 4 * _SIDE + 2 * EPS / max(math.hypot(*(vp[b] - vp[a])), EPS)
        if -reverse < float(turn[a]) < 0:
            # Both normals near a tiny edge's own but in reverse order: the lines cross on the wrong
            # side and certify nothing (a span of almost a turn). The start's line, moved to the end
            # point, holds up to their offset along it: added to the slack.
            na = nrm[sa[a]]
            slack = max(slack, float(viol[sa[a]]) + max(0.0, float(na @ (vp[a] - vp[b]))))
            sb_normal[a] = sa[a]
    # A type-3 row at either end (the start's first) labels the edge.
    three = np.full(m, -1, np.intp)
    rows3 = np.flatnonzero(kind == 3)
    if len(rows3):
        v3 = vi[rows3]
        first3 = np.append(True, v3[1:] != v3[:-1])  # vi ascends: the first row of each vertex
        three[v3[first3]] = rows3[first3]
    three = np.where(three >= 0, three, three[nxt])
    picked = np.full(2 * m, -1, np.intp)  # the near pair whose normal each ring entry takes (-1: none)
    picked[0::2] = np.where(shared, np.where(pair_ok, sh_a, -1), sa)
    picked[1::2] = np.where(shared, np.where(pair_ok, sh_b, -1), sb_normal)
    rep = np.empty(2 * m, np.intp)  # the near pair whose forces and states each ring entry shows
    rep[0::2] = np.where(shared, sh_a, np.where(sa >= 0, sa, start))
    rep[1::2] = np.where(shared, sh_b, np.where(sb >= 0, sb, start[nxt]))
    label = np.full(2 * m, -1, np.intp)  # the near pair whose states label the edge
    label[0::2] = np.where(shared, sh_a, three)
    edge_type = np.zeros(2 * m, np.int8)
    edge_type[0::2] = np.where(shared, kind[np.maximum(sh_a, 0)], np.where(three >= 0, 3, 0))
    exact = np.zeros(2 * m, bool)
    exact[0::2] = shared
    ring_n = np.where((picked >= 0)[:, None], nrm[np.maximum(picked, 0)], np.nan)
    if prover is not None:
        over_l = [math.nan] * (2 * m)  # a ring entry's normal angle proved at a corner (NaN: none)
        slack = _proved(prover, orig, base.tolist(), picked.tolist(), exact.tolist(), over_l, slack,
                        ang.tolist(), vp)
        over = np.array(over_l)
        proved = np.isfinite(over)
        ring_n[proved, 0], ring_n[proved, 1] = np.cos(over[proved]), np.sin(over[proved])
    ring_rows = ci[rep]
    edge_states = np.where((label >= 0)[:, None], flat["states"][ci[np.maximum(label, 0)]], -1).astype(np.int8)
    points = np.repeat(vp, 2, axis=0)
    points[1::2] = vb
    values = (ring_n * points).sum(axis=1)
    forces = flat["forces"][ring_rows] * st.weight
    ring = BoundaryRing(points, ring_n, values, forces, flat["states"][ring_rows], edge_type, edge_states, exact)
    gaps, outer = certify(ring, 0.0)
    gaps = np.where(np.isfinite(gaps), gaps, np.inf)
    # World coordinates for the region; the refinement reads the normalised gaps.
    world = BoundaryRing(st.centroid[:2] + st.scale * points, ring_n, st.scale * values + ring_n @ st.centroid[:2],
                         forces, ring.states, edge_type, edge_states, exact)
    cands, ends = ci.tolist(), [*start.tolist(), len(ci)]
    return Hull(verts, world, ring_rows, gaps[0::2], exact[0::2], outer, slack,
                [cands[ends[a]:ends[a + 1]] for a in range(m)])


def lift_rule(ring: BoundaryRing, weight: float, shortest: float = 0.0) -> tuple[BoundaryRing, NDArray[np.intp]]:
    r"""The ring with every contact whose force is at most :data:`LIFT_TOL` weights marked lifted.

    A candidate's states are those of its construction, which the documented state rule (README,
    "Contact states"; the SOCP's support points are read by it) need not give its forces: at the
    end of a type-1 segment where one of its tipping contacts lets go (a contact's own point,
    :math:`f = 0` there) the segment's states call that contact sticking, and a type-2 face may
    have a sliding contact that carries a few 1e-6 of the weight all along. The points' states
    take the rule's ``lifted``; so does each contact of an exact type-2 edge over the stretch
    where its force, affine along the face, is below the level: the edge is split there
    (:func:`~solver.face_lift.split_at_lift`, no nearer than ``shortest`` (m) to its ends), and
    that stretch is the tipping segment of the other two contacts, its type read again from its
    states (1), as the SOCP's state rule reads the same face. Returns the ring and where the
    splits went (:func:`numpy.insert`'s indices).
    """
    level = LIFT_TOL * weight
    f = ring.forces
    low = np.sqrt(np.einsum("nkc,nkc->nk", f, f)) <= level  # (n, k)
    states = np.where(low, LIFTED, ring.states).astype(np.int8)
    arrays, at = split_at_lift((ring.points, ring.normals, ring.values, f, states, ring.edge_type,
                                ring.edge_states, ring.edge_exact), level, shortest)
    return BoundaryRing(*arrays), at


def _proved(prover: CornerProver, orig: NDArray[np.intp], base: list[float], pick: list[int], exact: list[bool],
            over: list[float], slack: float, ang: list[float], vp: FloatArray) -> float:
    """Fill ``over`` with the normals proved at the ring's corners; returns the slack with their offsets.

    Each ring entry at a corner takes its edge's own normal where it is proved; one with no normal
    at all, else the neighbouring edge's (a supporting line at that vertex too). Exact edges that
    have their piece's normal keep it.
    """
    m = len(base)
    corner = prover.corners[orig]
    # Only an edge with a corner at an end has a slot to prove, or a proved normal to reorder.
    for a in np.flatnonzero(corner | np.roll(corner, -1)).tolist():
        b = a + 1 if a + 1 < m else 0
        for slot, end, other in ((2 * a, a, a - 1), (2 * a + 1, b, b)):
            if (exact[2 * a] and pick[slot] >= 0) or not corner[end]:
                continue
            for theta in (base[a],) if pick[slot] >= 0 else (base[a], base[other]):
                off = prover.slack(int(orig[end]), np.array([math.cos(theta), math.sin(theta)]))
                if math.isfinite(off):
                    over[slot], slack = theta, max(slack, off)
                    break
        # A proved normal and a row's normal within _SIDE of the edge's own, in reverse order: the
        # lines cross on the wrong side. The row's line, moved to the proved end, holds up to their
        # offset along it (as in hull_ring).
        s0, s1 = 2 * a, 2 * a + 1
        t0 = over[s0] if math.isfinite(over[s0]) else (ang[pick[s0]] if pick[s0] >= 0 else math.nan)
        t1 = over[s1] if math.isfinite(over[s1]) else (ang[pick[s1]] if pick[s1] >= 0 else math.nan)
        one = math.isfinite(over[s0]) != math.isfinite(over[s1])
        if one and -4 * _SIDE < (t1 - t0 + math.pi) % (2 * math.pi) - math.pi < 0:
            keep, moved, src, dst = (s0, s1, a, b) if math.isfinite(over[s1]) else (s1, s0, b, a)
            theta = ang[pick[keep]]  # the row's normal (the proved one is dropped)
            nk = np.array([math.cos(theta), math.sin(theta)])
            over[moved] = theta
            slack = max(slack, max(0.0, float(nk @ (vp[src] - vp[dst]))))
    return slack


def _wrap(x: FloatArray) -> FloatArray:
    """Angles into ``[-pi, pi)``: ``(x + pi) % (2 pi) - pi``, the same float operations as on Python floats."""
    return np.asarray(np.mod(x + math.pi, 2 * math.pi) - math.pi)


def _closest(vi: NDArray[np.intp], start: NDArray[np.intp], valid: NDArray[np.bool_], off: FloatArray) -> NDArray[np.intp]:
    """At each vertex, the valid row whose normal lies nearest the edge's own from the edge's side, or -1.

    ``off`` is each row's angle past the edge's own normal towards that side (negative: on the
    edge's side). The nearest with ``off >= -_SIDE`` wins; where every valid normal lies farther
    past the edge's own, the one least past it (a tiny edge, see the reverse order in
    :func:`hull_ring`); ties go to the first row. One sort by (vertex, class, distance, row): the rows
    of vertex ``a`` are contiguous and never empty, so its best is the sorted entry ``start[a]``.
    """
    near = off >= -_SIDE
    cls = np.where(valid, np.where(near, 0, 1), 2)
    dist = np.where(near, off, -off)
    best = np.lexsort((dist, vi * 3 + cls))[start]  # a stable sort: ties keep the row order
    return np.where(cls[best] < 2, best, -1)


def _on_piece(sh_a: NDArray[np.intp], pair_ok: NDArray[np.bool_], sa: NDArray[np.intp], sb: NDArray[np.intp]
              ) -> NDArray[np.bool_]:
    """Which edges lie along one straight piece: both ends carry its rows, and its normal supports them.

    An edge between two points near a straight piece's end on its line (curve points where the
    curve leaves the face tangentially: their vertex rows carry the face's end,
    :func:`~solver.analytic_near.vertex_rows`) may have both ends carry the piece's row while the
    piece's normal supports neither end. Such an edge takes its ends' own valid normals ``sa``,
    ``sb`` (-1: none), as any other edge does; only without them does it stay the piece's (and get
    no normal). On 312#998 (seed 312, the default tolerance) four such edges 3e-8 stance scales
    long had no normal at all, and the analytic bound was infinite.
    """
    return np.asarray((sh_a >= 0) & (pair_ok | (sa < 0) | (sb < 0)))


def _shared(vi: NDArray[np.intp], kind: NDArray[np.int_], curve: NDArray[np.int_],
            m: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The rows ``(sa, sb)`` of the straight piece each edge ``a -> a + 1`` lies on (-1: none).

    A row at vertex ``a`` and one at ``a + 1`` of one straight piece (kind 1 or 2 and one ``curve``
    id) put the edge on it; of several such pieces the least ``(kind, curve, row)`` at ``a`` is
    taken, and at ``a + 1`` the last row of that piece.
    """
    sa = np.full(m, -1, np.intp)
    sb = np.full(m, -1, np.intp)
    rows = np.flatnonzero((kind == 1) | (kind == 2))
    if len(rows) < 2:
        return sa, sb
    lo = int(curve[rows].min())
    width = 2 * (int(curve[rows].max()) - lo + 1)
    piece = (kind[rows] - 1) * (width // 2) + (curve[rows] - lo)  # orders as (kind, curve)
    code_a = vi[rows] * width + piece  # (edge, piece) of the row as its edge's start
    code_b = ((vi[rows] - 1) % m) * width + piece  # ... and as the previous edge's end
    ob = np.argsort(code_b, kind="stable")
    cb = code_b[ob]
    last = np.flatnonzero(np.append(cb[1:] != cb[:-1], True))  # rows ascend within a code
    uniq_b, row_b = cb[last], rows[ob[last]]
    pos = np.minimum(np.searchsorted(uniq_b, code_a), len(uniq_b) - 1)
    hit = np.flatnonzero(uniq_b[pos] == code_a)
    if len(hit) == 0:
        return sa, sb
    hit = hit[np.lexsort((rows[hit], code_a[hit]))]  # by (edge, kind, curve, row)
    edge = vi[rows[hit]]
    first = hit[np.append(True, edge[1:] != edge[:-1])]
    sa[vi[rows[first]]] = rows[first]
    sb[vi[rows[first]]] = row_b[pos[first]]
    return sa, sb


def pair(hull: Hull, j: int, flat: dict[str, Any]) -> tuple[int, int]:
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
