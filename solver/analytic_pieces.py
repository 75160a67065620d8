r"""Candidate pieces of the analytic boundary: the paper's curves of every triplet, each point with its normal.

A piece is the candidate points of one curve of Corollary IV.3 in the normalised frame of the whole
stance (centroid origin, contacts' spread as unit), with the forces that hold each point (global
contact indices), the contacts' states, the angles of eq. (5) where known, and the outward normal of
the piece: a straight segment's own normal, or the normal of a type-3 curve's tangent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from solver.analytic_batch import evaluate_many
from solver.analytic_curves import Candidate, type1_candidates, type2_candidates
from solver.analytic_type3 import Evaluated, Type3Curve
from solver.certified import STATE_NAMES
from solver.stance import Stance

__all__ = [
    "FEW_FEASIBLE", "FINER", "MOST_SAMPLES", "LazyCurve", "Piece", "Curves", "curve_ends", "curve_ends_of", "curve_of", "frame",
    "sample_finer", "segment_piece", "stance_piece", "straight_pieces", "triplet_pieces", "type3_piece",
    "with_tangents",
]

FloatArray = NDArray[np.float64]
#: The type-3 curves found so far, each with the global contacts of its triplet.
Curves = list[tuple[Type3Curve, tuple[int, ...]]]
_CODE = {name: i for i, name in enumerate(STATE_NAMES)}
#: Depth (stance scales) inside the candidates' hull past which a point is dropped: twice the hull's coincidence EPS.
_INSIDE = 2e-9
#: A type-3 curve with fewer feasible points than this among its samples (but some) is sampled again
#: :data:`FINER` times as densely, up to :data:`MOST_SAMPLES` values of each angle: its feasible arcs
#: are short in the angles, and the grid may step over one. On a random tame stance at 3e-3 of the
#: diameter 5 of 72 first samples were feasible, none on an arc of the boundary 7 mm long (12
#: tolerances), and the polygon lay 5.9 mm inside R~, its bound 0.45 tolerances: the missed arc's
#: neighbours' tangent lines crossed just past the chord; on another (3e-5), 4 of 72 and 6 of 288,
#: the polygon 29 tolerances inside R~. Of 1000 such stances, 6 have 1 to 7 feasible first samples,
#: 941 more than 20.
FEW_FEASIBLE = 8
FINER = 4
MOST_SAMPLES = 1536


def sample_finer(feasible: int, samples: int) -> bool:
    """Whether a curve sampled at ``samples`` values of each angle, ``feasible`` of them feasible, is sampled again finer."""
    return 0 < feasible < FEW_FEASIBLE and samples < MOST_SAMPLES


@dataclass
class Piece:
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
    tphi: FloatArray | None = None  # (n, 3) type 3: the curve's tangent in angle space ...
    dcom: FloatArray | None = None  # (n, 2) ... and the COM's along it (Type3Curve.evaluate)


def _perp(v: FloatArray, length: FloatArray) -> FloatArray:
    """The unit normals :math:`(v_y, -v_x)/|v|` of rows ``v (n, 2)`` of lengths ``length`` (NaN for a zero row)."""
    n = np.empty_like(v)
    n[:, 0], n[:, 1] = v[:, 1], -v[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= length[:, None]
    return n


def triplet_pieces(st: Stance, idx: tuple[int, int, int], samples: int, curve0: int,
                    curves: Curves) -> list[Piece]:
    """All candidate pieces of the sub-stance ``idx`` (normalised frame of the whole stance)."""
    out = straight_pieces(st, idx, curve0, curves)
    cur = curves[-1][0]
    ends = curve_ends(out)
    piece = type3_piece(cur, np.concatenate([cur.sample(samples), ends]), idx, st.k, len(curves) - 1, tangents=False)
    # the sampled points that are feasible, not the faces' ends (themselves curve points)
    while piece is not None and sample_finer(len(piece.points) - len(ends), samples):
        samples *= FINER
        piece = type3_piece(cur, np.concatenate([cur.sample(samples), ends]), idx, st.k, len(curves) - 1,
                            tangents=False)
    if piece is not None:
        out.append(piece)
    return out


def straight_pieces(st: Stance, idx: tuple[int, int, int], curve0: int, curves: Curves) -> list[Piece]:
    """The type-1 and type-2 pieces of the sub-stance ``idx``; its type-3 curve is appended to ``curves``."""
    sel = list(idx)
    x = (st.positions[sel] - st.centroid) / st.scale
    n, mu = st.normals[sel], st.mu[sel]
    s, t = st.tangents[0][sel], st.tangents[1][sel]
    m = len(curves)
    curves.append((Type3Curve(x, n, s, t, mu, frame(x)), idx))
    return [segment_piece(c, idx, st.k, m)
            for c in type1_candidates(x, n, mu, curve0, s, t) + type2_candidates(x, n, s, t, mu, curve0 + 10)]


def curve_of(st: Stance, idx: tuple[int, int, int], lazy: bool = False) -> Type3Curve:
    """The type-3 curve of the sub-stance ``idx`` (normalised frame of the whole stance).

    ``lazy``: built on first use (:class:`LazyCurve`), for a curve that may never be read.
    """
    sel = list(idx)
    x = (st.positions[sel] - st.centroid) / st.scale
    n, s, t, mu = st.normals[sel], st.tangents[0][sel], st.tangents[1][sel], st.mu[sel]
    if lazy:
        return LazyCurve(x, n, s, t, mu)
    return Type3Curve(x, n, s, t, mu, frame(x))


class LazyCurve(Type3Curve):
    """A :class:`Type3Curve` whose matrices are computed when first read (most unsampled curves never are).

    ``base`` is :func:`frame` of ``x`` when already known.
    """

    def __init__(self, x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray,
                 base: tuple[FloatArray, FloatArray, FloatArray] | None = None) -> None:
        self._args = (x, n, s, t, mu, base)

    def __getattr__(self, name: str) -> Any:
        # Only attributes not set yet come here: build them all once, then answer.
        if name == "_args" or "_args" not in self.__dict__:
            raise AttributeError(name)
        x, n, s, t, mu, base = self.__dict__.pop("_args")
        Type3Curve.__init__(self, x, n, s, t, mu, frame(x) if base is None else base)
        return getattr(self, name)


def curve_ends_of(cands: list[Candidate]) -> FloatArray:
    """:func:`curve_ends` of straight candidates (their rows stacked first: one mask for all)."""
    rows = [c.phi for c in cands if c.kind == 2 and c.phi is not None]
    if not rows:
        return np.zeros((0, 3))
    phi = np.concatenate(rows)
    return np.asarray(phi[np.isfinite(phi).all(axis=1)])


def curve_ends(pieces: list[Piece]) -> FloatArray:
    """The angles of the type-2 end points that are type-3 curve points too (every force on its cone).

    Where a type-2 segment ends because the rolling contact's force reaches its cone, all three
    contacts slide: the point is on the triplet's type-3 curve, and often the only one known of a
    short feasible arc between it and the next piece (the coarse sampling steps over such arcs).
    As a type-3 row it carries the curve's tangent, so that the refinement can walk the arc from it.
    """
    rows = [q.phi[np.all(np.isfinite(q.phi), axis=1)] for q in pieces if q.kind == 2 and q.phi is not None]
    return np.concatenate(rows) if rows else np.zeros((0, 3))


def segment_piece(c: Candidate, idx: tuple[int, ...], k: int, m: int,
                  shared: dict[tuple[int, int], tuple[FloatArray, FloatArray]] | None = None) -> Piece:
    """A straight (type-1 or type-2) candidate as a piece: both end points carry the segment's normal.

    ``shared`` (one dict per stance, for type-1 candidates of :func:`~solver.analytic_curves.type1_candidates`'
    memo): a tipping segment's forces in the stance's layout and its normals depend on its ordered
    pair of contacts only (the lifted one's force is zero), so every triplet holding the pair gets the
    same read-only arrays.
    """
    n = len(c.points)
    states = np.zeros(k, np.int8)
    key = None
    if shared is not None and c.kind == 1:
        lifted = c.states.index("lifted")
        key = (idx[(lifted + 1) % 3], idx[(lifted + 2) % 3])
        known = shared.get(key)
        if known is not None:
            return stance_piece(c, idx, k, m, *known)
    if k == 3 and idx == (0, 1, 2):  # the whole stance: the forces as they are
        forces = c.forces.copy()
        for g in idx:
            states[g] = _CODE[c.states[g]]
    else:
        forces = np.zeros((n, k, 3))
        for local, g in enumerate(idx):  # plain indexing: a fancy assignment costs more than the three copies
            forces[:, g] = c.forces[:, local]
            states[g] = _CODE[c.states[local]]
    (x0, y0), (x1, y1) = c.points[0].tolist(), c.points[-1].tolist()
    length = math.hypot(x1 - x0, y1 - y0)  # the normal (dy, -dx) / length, NaN for a point
    row = [math.nan, math.nan] if length == 0 else [(y1 - y0) / length, -(x1 - x0) / length]
    normals = np.array([row] * n)
    if key is not None and shared is not None:
        forces.flags.writeable = normals.flags.writeable = False
        shared[key] = (forces, normals)
    return Piece(c.kind, c.curve, m, c.points, forces, states, c.phi, normals)


def stance_piece(c: Candidate, idx: tuple[int, ...], k: int, m: int, forces: FloatArray, normals: FloatArray) -> Piece:
    """:func:`segment_piece` of a straight candidate whose forces in the stance's layout and normals are known."""
    states = np.zeros(k, np.int8)
    for local, g in enumerate(idx):
        states[g] = _CODE[c.states[local]]
    return Piece(c.kind, c.curve, m, c.points, forces, states, c.phi, normals)


def type3_piece(cur: Type3Curve, phi: FloatArray, idx: tuple[int, ...], k: int, m: int,
                evaluated: Evaluated | None = None, tangents: bool = True) -> Piece | None:
    """The feasible curve points among ``phi`` as a type-3 piece of curve ``m``, normals from the tangents.

    ``evaluated`` is :meth:`Type3Curve.evaluate` of ``phi`` when already known (many curves at
    once). Without ``tangents`` the piece has no normals yet (NaN): a coarse sample, most of whose
    points fall inside the hull, gets them only where needed (:func:`with_tangents`).
    """
    pts, f, keep, tphi, dx = cur.evaluate(phi, tangents) if evaluated is None else evaluated
    if not np.any(keep):
        return None
    if k == 3 and tuple(idx) == (0, 1, 2):  # the whole stance: the kept rows are the forces
        forces = f[keep]
        states = np.full(3, _CODE["sliding"], np.int8)
    else:
        forces = np.zeros((int(np.count_nonzero(keep)), k, 3))
        forces[:, list(idx)] = f[keep]
        states = np.zeros(k, np.int8)
        states[list(idx)] = _CODE["sliding"]
    if not tangents:
        return Piece(3, -1, m, pts[keep], forces, states, phi[keep], np.full((len(forces), 2), np.nan))
    tphi, dx = tphi[keep], dx[keep]
    length = np.hypot(dx[:, 0], dx[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = length / np.sqrt((tphi * tphi).sum(axis=1))
    return Piece(3, -1, m, pts[keep], forces, states, phi[keep], _perp(dx, length), speed, tphi, dx)


def frame(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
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


def with_tangents(pieces: list[Piece], curves: Curves, k: int) -> list[Piece]:
    r"""The pieces without the points strictly inside their hull, type-3 normals computed for the rest.

    A straight piece is dropped only when both its ends are inside.

    A point deeper than :data:`_INSIDE` inside the hull of all candidates is never a vertex of
    the hull again (refinement only adds points, so the hull only grows), and nothing reads its
    normal; the coarse type-3 samples are mostly such points. The others get their tangents
    (:meth:`Type3Curve.evaluate`), all curves in one pass.
    """
    pts = np.concatenate([q.points for q in pieces]) if pieces else np.zeros((0, 2))
    keep = np.ones(len(pts), bool)
    if len(pts) >= 3:
        try:
            eq = ConvexHull(pts).equations
            keep = np.max(pts @ eq[:, :2].T + eq[:, 2], axis=1) >= -_INSIDE
        except QhullError:
            pass  # a degenerate hull: keep every point
    out: list[Piece | None] = []
    lazy: list[tuple[int, Piece, FloatArray]] = []  # (slot in out, piece, its points' angles to keep)
    if not pieces:
        return []
    sizes = [len(q.points) for q in pieces]
    starts = np.cumsum([0, *sizes[:-1]]).tolist()
    # points kept per piece, all pieces in one reduction (reduceat needs every piece to have a point)
    counts = (np.add.reduceat(keep, starts, dtype=np.intp).tolist() if min(sizes) > 0
              else [int(np.count_nonzero(keep[a:a + m])) for a, m in zip(starts, sizes, strict=True)])
    for q, start, size, count in zip(pieces, starts, sizes, counts, strict=True):
        if count == 0:
            continue
        if q.kind == 3 and q.tphi is None:
            assert q.phi is not None
            lazy.append((len(out), q, q.phi[keep[start:start + size]]))
            out.append(None)
        elif count == size or q.kind != 3:
            out.append(q)  # straight pieces stay whole: their two ends share the segment's id
        else:
            out.append(_rows(q, keep[start:start + size]))
    if lazy:
        curs = [curves[q.triplet][0] for _, q, _ in lazy]
        evaluated = evaluate_many(curs, [phi for _, _, phi in lazy])
        for (slot, q, phi), cur, ev in zip(lazy, curs, evaluated, strict=True):
            out[slot] = type3_piece(cur, phi, curves[q.triplet][1], k, q.triplet, ev)
    return [q for q in out if q is not None]


def _rows(q: Piece, mask: NDArray[np.bool_]) -> Piece:
    """The rows ``mask`` of a type-3 piece."""
    def take(a: FloatArray | None) -> FloatArray | None:
        return None if a is None else a[mask]

    return Piece(q.kind, q.curve, q.triplet, q.points[mask], q.forces[mask], q.states, take(q.phi), q.normals[mask],
                 take(q.speed), take(q.tphi), take(q.dcom))
