r"""Or & Rimon's analytic boundary of :math:`\tilde{\mathcal R}` for tame stances (section IV, VI).

For a tame 3-contact stance every boundary point of :math:`\tilde{\mathcal R}` lies on a
candidate curve of Corollary IV.3 (:mod:`solver.analytic_curves`):

* type 1 (tipping, Lemma IV.1.2): one force zero, exact segments on the edges;
* type 2 (two contacts sliding, rolling about the third, equation (6)): exact segments;
* type 3 (all three sliding, equations (3) and (7)): sampled curves.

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

from solver.analytic_curves import Candidate, type1_candidates, type2_candidates, type3_candidates
from solver.stance import Stance

__all__ = ["AnalyticRegion", "analytic_region", "DEFAULT_SAMPLES"]

FloatArray = NDArray[np.float64]
#: Samples of each type-3 parametrisation (three parametrisations are used).
DEFAULT_SAMPLES = 96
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
    """(s_o, t_o, n_o) of the base plane through three points, e . n_o >= 0."""
    no = np.cross(x[1] - x[0], x[2] - x[0])
    no /= np.linalg.norm(no)
    if no[2] < 0:
        no = -no
    ref = np.array([1.0, 0.0, 0.0]) if abs(no[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    so = ref - (ref @ no) * no
    so /= np.linalg.norm(so)
    return so, np.cross(no, so), no


def _triplet(st: Stance, idx: tuple[int, int, int], origin: FloatArray, scale: float,
             samples: int, curve0: int) -> list[tuple[Candidate, tuple[int, int, int]]]:
    """All candidates of the sub-stance ``idx`` (normalised frame of the whole stance)."""
    x = (st.positions[list(idx)] - origin) / scale
    n = st.normals[list(idx)]
    s, t = st.tangents[0][list(idx)], st.tangents[1][list(idx)]
    mu = st.mu[list(idx)]
    cands = type1_candidates(x, n, mu, curve0) + type2_candidates(x, n, s, t, mu, curve0 + 10)
    c3 = type3_candidates(x, n, s, t, mu, _frame(x), samples)
    if c3 is not None:
        cands.append(Candidate(3, curve0 + 99, c3.points, c3.forces, c3.states))
    return [(c, idx) for c in cands]


def _not_applicable(reason: str, t0: float) -> AnalyticRegion:
    return AnalyticRegion("not_applicable", reason, seconds=time.perf_counter() - t0)


def analytic_region(stance: Stance, samples: int = DEFAULT_SAMPLES) -> AnalyticRegion:
    r"""The analytic feasible COM region :math:`\tilde{\mathcal R}` (Or & Rimon, Corollary IV.3).

    Parameters
    ----------
    stance
        The stance; *k* = 3 tame stances are exact up to type-3 sampling, *k* > 3 tame stances
        give the hull of the tame triplets' regions plus the two-contact segments and the
        quasi-flat contacts' own points (section VI; an inner bound).
    samples
        Samples of each of the three parametrisations of the type-3 curves.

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
    if k == 3:
        cands = list(_triplet(stance, (0, 1, 2), origin, scale, samples, 0))
    else:
        for m, idx in enumerate(itertools.combinations(range(k), 3)):
            sub = Stance(stance.positions[list(idx)], stance.normals[list(idx)], stance.mu[list(idx)])
            if sub.base_plane is None or not sub.tame:
                skipped.append(idx)
                # its type-1 segments (two-contact problems) are still valid candidates
                x = (stance.positions[list(idx)] - origin) / scale
                cands += [(c, idx) for c in type1_candidates(x, sub.normals, sub.mu, 1000 * m)]
                continue
            cands += _triplet(stance, idx, origin, scale, samples, 1000 * m)
        for i in np.flatnonzero(stance.quasi_flat_contacts):
            f = np.zeros((1, 3, 3))
            f[0, 0, 2] = 1.0
            x0 = (stance.positions[i, :2] - origin[:2]) / scale
            cands.append((Candidate(1, -10 - int(i), x0[None, :], f, ("sticking", "lifted", "lifted")), (int(i), -1, -1)))
    return _assemble(stance, cands, origin, scale, skipped, t0)


def _assemble(st: Stance, cands: list[tuple[Candidate, tuple[int, ...]]], origin: FloatArray, scale: float,
              skipped: list[tuple[int, int, int]], t0: float) -> AnalyticRegion:
    k = st.k
    if not cands:
        return AnalyticRegion("empty", seconds=time.perf_counter() - t0, inner_bound_only=k > 3, skipped_triplets=skipped)
    pts = np.concatenate([c.points for c, _ in cands])
    kinds = np.concatenate([np.full(len(c.points), c.kind) for c, _ in cands])
    curves = np.concatenate([np.full(len(c.points), c.curve) for c, _ in cands])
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
    common = dict(candidate_points=world, candidate_forces=forces * st.weight, candidate_types=kinds,
                  inner_bound_only=k > 3, skipped_triplets=skipped)
    try:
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
    keep = [int(verts[0])]
    for v in verts[1:]:
        if math.hypot(*(pts[v] - pts[keep[-1]])) > eps:
            keep.append(int(v))
    if len(keep) > 1 and math.hypot(*(pts[keep[0]] - pts[keep[-1]])) <= eps:
        keep.pop()
    verts = np.asarray(keep)
    start = int(np.lexsort((world[verts, 1], world[verts, 0]))[0])
    verts = np.roll(verts, -start)
    member: list[set[tuple[int, int]]] = []
    for v in verts:
        near = np.flatnonzero(np.hypot(*(pts - pts[v]).T) <= eps)
        member.append({(int(kinds[j]), int(curves[j])) for j in near})
    m = len(verts)
    edges: list[tuple[int | None, int, bool]] = []  # (type, curve, exact) per edge v_a -> v_{a+1}
    for a in range(m):
        common_ids = member[a] & member[(a + 1) % m]
        exact = sorted(c for c in common_ids if c[0] in (1, 2) and c[1] > -10)
        if exact:
            edges.append((exact[0][0], exact[0][1], True))
        elif any(c[0] == 3 for c in member[a] | member[(a + 1) % m]):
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
    out = []
    for p in boundary:
        typ, curve = p["_key"]
        cand_rows = np.flatnonzero((kinds == typ) & ((curves == curve) | (typ == 3)))
        cs = states[int(cand_rows[0])] if typ is not None and len(cand_rows) else None
        if typ == 3 and k > 3:
            cs = states[int(verts[p["_idx"][len(p["_idx"]) // 2]])]
        out.append({"type": typ, "points": world[verts[p["_idx"]]], "contact_states": cs, "exact": p["exact"]})
    return AnalyticRegion("bounded", polygon=world[verts], boundary=out, area=area,
                          seconds=time.perf_counter() - t0, sampling_error=err, **common)


def _sampling_error(poly: FloatArray, exact: list[bool]) -> float:
    """Largest height of the triangles chord / neighbouring-edge extensions over non-exact edges."""
    m = len(poly)
    worst = 0.0
    for a in range(m):
        if exact[a]:
            continue
        p0, p1, p2, p3 = poly[a - 1], poly[a], poly[(a + 1) % m], poly[(a + 2) % m]
        chord = p2 - p1
        length = math.hypot(*chord)
        if length == 0:
            continue
        d1, d2 = p1 - p0, p2 - p3
        mat = np.array([[d1[0], -d2[0]], [d1[1], -d2[1]]])
        det = float(np.linalg.det(mat))
        height = length  # fallback when the extensions do not meet beyond the chord
        if abs(det) > 1e-15:
            s, t = np.linalg.solve(mat, chord)
            if s >= 0 and t >= 0:
                apex = p1 + s * d1
                height = abs(float(np.cross(chord, apex - p1))) / length
        worst = max(worst, height)
    return worst
