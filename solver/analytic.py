r"""Or & Rimon's analytic boundary of :math:`\tilde{\mathcal R}` for tame stances (section IV, VI).

For a tame 3-contact stance every boundary point of :math:`\tilde{\mathcal R}` lies on a
candidate curve of Corollary IV.3 (:mod:`solver.analytic_curves`):

* type 1 (tipping, Lemma IV.1.2): one force zero, exact segments on the edges;
* type 2 (two contacts sliding, rolling about the third, equation (6)): exact segments;
* type 3 (all three sliding, equations (3) and (7)): sampled curves, refined where the hull
  chords are long (new points projected onto the curve until the chordal error estimate is
  below ``tol``).

Every candidate kept is *feasible* (its forces are in the cones and balance gravity), so
:math:`\tilde{\mathcal R}` = conv(candidates) up to the sampling of type-3 curves. For
*k* > 3 tame stances section VI states that :math:`\tilde{\mathcal R}` is the hull of the
triplets' regions; we compute that hull and flag it ``inner_bound_only``.

Sign convention: :math:`\tilde x = J E^T \tau / w`, :math:`J = [[0, -1], [1, 0]]` (the paper
prints :math:`J^T`); one vertical force *w* at (a, b, 0) gives :math:`\tilde x = (a, b)`.
No conic solver is used here.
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
from solver.stance import Stance

__all__ = ["AnalyticRegion", "analytic_region", "DEFAULT_SAMPLES", "DEFAULT_TOL"]

FloatArray = NDArray[np.float64]
#: Samples of each type-3 parametrisation (three parametrisations are used) before refinement.
DEFAULT_SAMPLES = 64
#: Target chordal error of the type-3 chords, relative to the stance scale (see ``tol``).
DEFAULT_TOL = 1e-4
#: Refinement rounds (each: hull, split the chords whose error estimate exceeds ``tol``).
_REFINE_ROUNDS = 3
#: Chords are split into ``_OVERSPLIT * sqrt(err / tol)`` pieces (the error falls as length^2).
_OVERSPLIT = 1.5
#: Most new points per chord and round.
_MAX_SPLIT = 24
_FRICTIONLESS = 1e-6


@dataclass(frozen=True)
class AnalyticRegion:
    r"""The analytic :math:`\tilde{\mathcal R}` of a stance (or why it is not applicable).

    Attributes
    ----------
    status
        ``"bounded"``, ``"empty"``, ``"degenerate"`` (a point or a segment) or ``"not_applicable"``.
    reason
        Why not applicable (empty string otherwise).
    polygon
        CCW vertices (m, 2), starting at the lexicographically smallest.
    boundary
        Pieces ``{"type": 1|2|3|None, "points": (n, 2), "contact_states": [...], "exact": bool}``;
        ``None`` only for *k* > 3 bridges between different triplets.
    area, seconds, sampling_error
        Area (m^2), wall time (s) and an estimate of the chordal error (m) of the type-3 chords.
    candidate_points, candidate_forces, candidate_types
        Every feasible candidate (n, 2), its forces (n, k, 3) in N and its curve type (n,).
    inner_bound_only, skipped_triplets
        For *k* > 3: always True, and the triplets that are not tame (not included).
    """

    status: str
    reason: str = ""
    polygon: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    boundary: list[dict[str, Any]] = field(default_factory=list)
    area: float = 0.0
    seconds: float = 0.0
    sampling_error: float = 0.0
    candidate_points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    candidate_forces: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    candidate_types: NDArray[np.int_] = field(default_factory=lambda: np.zeros(0, int))
    inner_bound_only: bool = False
    skipped_triplets: list[tuple[int, int, int]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON fields matching the ``socp`` block of a region.

        Examples
        --------
        >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
        >>> d = analytic_region(st).to_dict()
        >>> d["status"], d["polygon"], [p["type"] for p in d["boundary"]]
        ('bounded', [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [1, 1, 1])
        """
        if self.status == "not_applicable":
            return {"status": self.status, "reason": self.reason}
        out: dict[str, Any] = {
            "status": self.status,
            "polygon": [[float(a), float(b)] for a, b in self.polygon],
            "boundary": [
                {**p, "points": [[float(a), float(b)] for a, b in p["points"]]} for p in self.boundary
            ],
            "area": self.area,
            "seconds": self.seconds,
            "sampling_error": self.sampling_error,
        }
        if self.inner_bound_only:
            out["inner_bound_only"] = True
            out["skipped_triplets"] = [list(t) for t in self.skipped_triplets]
        return out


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


@dataclass
class _Curves:
    """Type-3 curves of the triplets, for refinement: the curve, its triplet and its curve id."""

    items: list[tuple[Type3Curve, tuple[int, int, int], int]] = field(default_factory=list)


def _triplet(st: Stance, idx: tuple[int, int, int], origin: FloatArray, scale: float,
             samples: int, curve0: int, curves: _Curves) -> list[tuple[Candidate, tuple[int, int, int]]]:
    """All candidates of the sub-stance ``idx`` (normalised frame of the whole stance)."""
    x = (st.positions[list(idx)] - origin) / scale
    n = st.normals[list(idx)]
    s, t = st.tangents[0][list(idx)], st.tangents[1][list(idx)]
    mu = st.mu[list(idx)]
    cands = type1_candidates(x, n, mu, curve0, s, t) + type2_candidates(x, n, s, t, mu, curve0 + 10)
    cur = Type3Curve(x, n, s, t, mu, _frame(x))
    curves.items.append((cur, idx, curve0 + 99))
    c3 = cur.candidate(cur.sample(samples))
    if c3 is not None:
        cands.append(Candidate(3, curve0 + 99, c3.points, c3.forces, c3.states, c3.phi))
    return [(c, idx) for c in cands]


def _refine(cands: list[tuple[Candidate, tuple[int, ...]]], curves: _Curves, tol: float) -> ConvexHull | None:
    r"""Add type-3 points where hull chords of type-3 curves have an error estimate above ``tol``.

    Each round takes the hull of all candidates; for every edge whose ends carry angles from
    the same triplet (type-3 samples, type-2 end points) and that is not an exact segment, it
    estimates the chordal error (:func:`_chord_errors`) and splits the chord into
    :math:`p = \lceil 1.5\sqrt{\text{err}/\text{tol}}\rceil` pieces (sagitta ~ length^2): the
    angles are interpolated and projected onto the curve (:meth:`Type3Curve.project`). New
    points are feasible by construction, so the hull can only grow towards the region.
    Returns the hull of the final candidates when it was computed (else None).
    """
    owner = {idx: m for m, (_, idx, _) in enumerate(curves.items)}
    tried: set[tuple[int, int]] = set()
    for _ in range(_REFINE_ROUNDS if cands and curves.items else 0):
        pts = np.concatenate([c.points for c, _ in cands])
        if len(pts) < 3:
            return None
        phi = np.concatenate([c.phi if c.phi is not None else np.full((len(c.points), 3), np.nan) for c, _ in cands])
        counts = [len(c.points) for c, _ in cands]
        trip = np.repeat([owner.get(tuple(idx), -1) for _, idx in cands], counts)  # type: ignore[arg-type]
        exact = np.repeat([c.curve if c.kind in (1, 2) else -1 for c, _ in cands], counts)
        try:
            hull = ConvexHull(pts)
        except QhullError:
            return None
        verts = np.asarray(hull.vertices)
        v0, v1 = verts, np.concatenate((verts[1:], verts[:1]))
        err = _chord_errors(pts[verts], np.zeros(len(verts), bool))
        a, b = phi[v0], phi[v1]
        a, b = np.where(np.isnan(a), b, a), np.where(np.isnan(b), a, b)  # a lifted contact: the other end
        ok = ((trip[v0] == trip[v1]) & (trip[v0] >= 0) & np.all(np.isfinite(a) & np.isfinite(b), axis=1)
              & ~((exact[v0] == exact[v1]) & (exact[v0] >= 0)) & (err > tol))
        e = [j for j in np.flatnonzero(ok).tolist() if (int(v0[j]), int(v1[j])) not in tried]
        if not e:
            return hull
        tried.update((int(v0[j]), int(v1[j])) for j in e)
        pieces = np.minimum(np.ceil(_OVERSPLIT * np.sqrt(err[e] / tol)), _MAX_SPLIT).astype(int)
        pieces = np.maximum(pieces, 2)
        rep = np.repeat(np.arange(len(e)), pieces - 1)
        frac = (np.arange(len(rep)) - np.repeat(np.cumsum(pieces - 1) - (pieces - 1), pieces - 1) + 1) / pieces[rep]
        a, b = a[e][rep], b[e][rep]
        guess = a + frac[:, None] * ((b - a + np.pi) % (2 * np.pi) - np.pi)
        which = trip[v0[e]][rep]
        added = False
        for m in sorted(set(which.tolist())):
            cur, idx, curve = curves.items[m]
            new_phi, conv = cur.project(guess if len(curves.items) == 1 else guess[which == m])
            c3 = cur.candidate(new_phi[conv])
            if c3 is not None:
                cands.append((Candidate(3, curve, c3.points, c3.forces, c3.states, c3.phi), idx))
                added = True
        if not added:
            return hull
    return None


def _not_applicable(reason: str, t0: float) -> AnalyticRegion:
    return AnalyticRegion("not_applicable", reason, seconds=time.perf_counter() - t0)


def analytic_region(stance: Stance, samples: int = DEFAULT_SAMPLES, tol: float = DEFAULT_TOL) -> AnalyticRegion:
    r"""The analytic feasible COM region :math:`\tilde{\mathcal R}` (Or & Rimon, Corollary IV.3).

    Parameters
    ----------
    stance
        The stance; *k* = 3 tame stances are exact up to type-3 sampling, *k* > 3 tame stances
        give the hull of the tame triplets' regions plus the two-contact segments and the
        quasi-flat contacts' own points (section VI; an inner bound).
    samples
        Samples of each of the three parametrisations of the type-3 curves (before refinement).
    tol
        Target chordal error of the type-3 chords relative to :attr:`Stance.scale`: chords
        whose error estimate exceeds it are split by projecting new points onto the curve
        (a few rounds; ``sampling_error`` reports what is left).

    Returns
    -------
    AnalyticRegion
        Status ``not_applicable`` (with a reason) for *k* < 3, non-tame stances, collinear
        contacts and frictionless contacts; never a wrong polygon.

    Notes
    -----
    Candidates are feasible by construction; the region is their convex hull. Each hull edge
    takes the type of a curve both its end points lie on (exact type-1/2 segments first),
    else type 3 (a chord of a sampled type-3 curve). ``sampling_error`` is the largest height
    of the triangle between a non-exact chord and the extensions of its neighbouring edges:
    for a convex boundary through the hull vertices the arc lies in that triangle.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> r = analytic_region(st)
    >>> r.status, round(r.area, 12)
    ('bounded', 0.5)
    >>> analytic_region(Stance([[0, 0, 0], [1, 0, 0]], [[0, 0, 1]] * 2)).reason
    'needs at least 3 contacts (got 2)'
    """
    t0 = time.perf_counter()
    k = stance.k
    if k < 3:
        return _not_applicable(f"needs at least 3 contacts (got {k})", t0)
    if np.any(stance.mu < _FRICTIONLESS):
        return _not_applicable("frictionless contacts (mu = 0) are outside the boundary parametrisation (5)", t0)
    if k == 3 and stance.base_plane is None:
        return _not_applicable("degenerate base plane: the three contacts are collinear", t0)
    if not stance.tame:
        return _not_applicable("stance is not tame" if k == 3 else f"k={k} > 3 stance is not tame", t0)
    origin, scale = stance.centroid, stance.scale
    cands: list[tuple[Candidate, tuple[int, ...]]] = []
    skipped: list[tuple[int, int, int]] = []
    curves = _Curves()
    if k == 3:
        cands = list(_triplet(stance, (0, 1, 2), origin, scale, samples, 0, curves))
    else:
        for m, idx in enumerate(itertools.combinations(range(k), 3)):
            sub = Stance(stance.positions[list(idx)], stance.normals[list(idx)], stance.mu[list(idx)])
            if sub.base_plane is None or not sub.tame:
                skipped.append(idx)
                # its type-1 segments (two-contact problems) are still valid candidates
                x = (stance.positions[list(idx)] - origin) / scale
                cands += [(c, idx) for c in type1_candidates(x, sub.normals, sub.mu, 1000 * m)]
                continue
            cands += _triplet(stance, idx, origin, scale, samples, 1000 * m, curves)
    # A quasi-flat contact holds the body alone: its own projection is feasible.
    for i in np.flatnonzero(stance.quasi_flat_contacts):
        f = np.zeros((1, 3, 3))
        f[0, 0, 2] = 1.0
        x0 = (stance.positions[i, :2] - origin[:2]) / scale
        cands.append((Candidate(1, -10 - int(i), x0[None, :], f, ("sticking", "lifted", "lifted")),
                      (int(i), -1, -1)))
    hull = _refine(cands, curves, tol)
    return _assemble(stance, cands, origin, scale, skipped, t0, hull)


def _assemble(st: Stance, cands: list[tuple[Candidate, tuple[int, ...]]], origin: FloatArray, scale: float,
              skipped: list[tuple[int, int, int]], t0: float, hull: ConvexHull | None = None) -> AnalyticRegion:
    """Region, boundary pieces and candidates; ``hull`` is the hull of ``cands`` if already known."""
    k = st.k
    if not cands:
        return AnalyticRegion("empty", seconds=time.perf_counter() - t0, inner_bound_only=k > 3,
                              skipped_triplets=skipped)
    pts = np.concatenate([c.points for c, _ in cands])
    counts = [len(c.points) for c, _ in cands]
    kinds = np.repeat([c.kind for c, _ in cands], counts)
    curves = np.repeat([c.curve for c, _ in cands], counts)
    forces = np.zeros((len(pts), k, 3))
    states: list[list[str]] = []
    row = 0
    for c, idx in cands:
        st_k = ["lifted"] * k
        for local, g in enumerate(idx):
            if g >= 0:
                forces[row : row + len(c.points), g] = c.forces[:, local]
                st_k[g] = c.states[local]
        states += [st_k] * len(c.points)
        row += len(c.points)
    world = origin[:2] + scale * pts
    common: dict[str, Any] = dict(candidate_points=world, candidate_forces=forces * st.weight, candidate_types=kinds,
                  inner_bound_only=k > 3, skipped_triplets=skipped)
    try:
        if hull is None:
            hull = ConvexHull(pts)
        verts = np.asarray(hull.vertices)
        area = float(hull.volume) * scale**2
    except QhullError:
        verts, area = np.array([], int), 0.0
    if len(verts) < 3 or area <= 1e-14 * scale**2:
        d = pts - pts.mean(axis=0)
        ext = np.unique([int(np.argmin(d[:, 0] + 1e-3 * d[:, 1])), int(np.argmax(d[:, 0] + 1e-3 * d[:, 1]))])
        return AnalyticRegion("degenerate", polygon=world[ext], seconds=time.perf_counter() - t0, **common)
    # Merge hull vertices closer than eps (the parametrisations and double roots repeat points).
    eps = 1e-7
    vp = pts[verts].tolist()
    keep = [0]
    for j in range(1, len(vp)):
        if math.hypot(vp[j][0] - vp[keep[-1]][0], vp[j][1] - vp[keep[-1]][1]) > eps:
            keep.append(j)
    if len(keep) > 1 and math.hypot(vp[keep[0]][0] - vp[keep[-1]][0], vp[keep[0]][1] - vp[keep[-1]][1]) <= eps:
        keep.pop()
    verts = verts[keep]
    start = int(np.lexsort((world[verts, 1], world[verts, 0]))[0])
    verts = np.concatenate((verts[start:], verts[:start]))
    m = len(verts)
    vi, ci = _near_pairs(pts, verts, eps)
    member: list[set[tuple[int, int]]] = [set() for _ in range(m)]
    for a, kc in zip(vi.tolist(), zip(kinds[ci].tolist(), curves[ci].tolist(), strict=True), strict=True):
        member[a].add(kc)
    exact_of = [{c for c in mem if c[0] in (1, 2) and c[1] > -10} for mem in member]
    has3 = [any(c[0] == 3 for c in mem) for mem in member]
    edges: list[tuple[int | None, int, bool]] = []  # (type, curve, exact) per edge v_a -> v_{a+1}
    for a in range(m):
        b = (a + 1) % m
        common_ids = exact_of[a] & exact_of[b] if exact_of[a] and exact_of[b] else None
        if common_ids:
            e_typ, e_curve = min(common_ids)
            edges.append((e_typ, e_curve, True))
        elif has3[a] or has3[b]:
            edges.append((3, -1, False))
        else:
            edges.append((None, -2, False))
    poly = pts[verts]
    err = _sampling_error(poly, [e[2] for e in edges]) * scale
    boundary: list[dict[str, Any]] = []
    for a, (typ, curve, exact) in enumerate(edges):
        if boundary and boundary[-1]["_key"] == (typ, curve):
            boundary[-1]["_idx"].append((a + 1) % m)
        else:
            boundary.append({"_key": (typ, curve), "_idx": [a, (a + 1) % m], "type": typ, "exact": exact})
    if len(boundary) > 1 and boundary[0]["_key"] == boundary[-1]["_key"] and boundary[0]["_key"][0] == 3:
        last = boundary.pop()
        boundary[0]["_idx"] = last["_idx"][:-1] + boundary[0]["_idx"]
    first: dict[tuple[int, int], int] = {}  # first candidate row of each (type, curve); (3, -1): any type 3
    row = 0
    for c, _ in cands:
        first.setdefault((c.kind, c.curve), row)
        if c.kind == 3:
            first.setdefault((3, -1), row)
        row += len(c.points)
    out = []
    for p in boundary:
        typ, curve = p["_key"]
        r0 = first.get((typ, curve)) if typ is not None else None
        cs = states[r0] if r0 is not None else None
        if typ == 3 and k > 3:
            cs = states[int(verts[p["_idx"][len(p["_idx"]) // 2]])]
        out.append({"type": typ, "points": world[verts[p["_idx"]]], "contact_states": cs, "exact": p["exact"]})
    return AnalyticRegion("bounded", polygon=world[verts], boundary=out, area=area,
                          seconds=time.perf_counter() - t0, sampling_error=err, **common)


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


def _chord_errors(poly: FloatArray, exact: NDArray[np.bool_]) -> FloatArray:
    """Per edge ``poly[a] -> poly[a+1]``: height of the triangle chord / neighbouring-edge extensions.

    The fallback, when the extensions do not meet beyond the chord, is the chord length;
    exact edges get 0.
    """
    ext = poly[np.arange(-1, len(poly) + 2) % len(poly)]  # cyclic neighbours without np.roll
    p0, p1, p2, p3 = ext[:-3], ext[1:-2], ext[2:-1], ext[3:]
    cx, cy = (p2 - p1).T
    length = np.hypot(cx, cy)
    d1x, d1y = (p1 - p0).T
    d2x, d2y = (p2 - p3).T
    det = d2x * d1y - d1x * d2y  # det [d1, -d2]
    with np.errstate(invalid="ignore", divide="ignore"):
        sp = (d2x * cy - cx * d2y) / det
        tp = (d1x * cy - d1y * cx) / det
        height = np.abs(cx * d1y - cy * d1x) * sp / length
    meet = (np.abs(det) > 1e-15) & (sp >= 0) & (tp >= 0)
    out = np.where(meet, height, length)
    return np.where(exact | (length == 0), 0.0, out)


def _sampling_error(poly: FloatArray, exact: list[bool]) -> float:
    """Largest height of the triangles chord / neighbouring-edge extensions over non-exact edges."""
    if len(poly) == 0:
        return 0.0
    return float(np.max(_chord_errors(poly, np.asarray(exact, bool)), initial=0.0))
