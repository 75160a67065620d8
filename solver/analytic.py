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
vertex's normal is used only where its line supports the hull; where the curves cannot close a
gap (a bridge from a segment's end or a contact's own point), the edges' own normals at such
corners are proved by Lagrangian duality (:mod:`solver.analytic_corner`). Whether the curves are
:math:`\tilde{\mathcal R}` at all is what the cross-check tests.

For *k* > 3 tame stances section VI states that :math:`\tilde{\mathcal R}` is the hull of the
triplets' regions; that hull is computed (an inner bound, flagged ``inner_bound_only``), skipping
every tame triplet whose support triangle lies inside the hull already found (its region lies in
its triangle, Theorem 1), the remaining triplets' curves sampled in one vectorised pass
(:mod:`solver.analytic_many`). Before refining, candidates strictly inside the hull are dropped
and only the rest get their type-3 tangents. The ring's lines support the regions of the triplets
whose pieces they carry, not necessarily the others': the bound is then raised to cover every
full triplet's region (:func:`_triplet_reach`: each triplet's outer polygon from planar twists,
refined along its curve where it reaches beyond the polygon, :mod:`solver.analytic_reach`), and
curve points found beyond the polygon join it. No conic solver is used here.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.analytic_hull import Hull, flatten, hull_ring, lift_rule, pair
from solver.analytic_many import many_pieces
from solver.analytic_outer import TripletOuter
from solver.analytic_pieces import Curves, Piece, triplet_pieces, with_tangents
from solver.analytic_reach import _edges as polygon_edges
from solver.analytic_reach import triplet_reach
from solver.analytic_refine import ATTEMPTS, refine
from solver.analytic_refine import MAX_SPLIT as _MAX_SPLIT
from solver.certified import STATE_NAMES, CertifiedRegion, finish
from solver.degenerate import mark_degenerate
from solver.face_mechanics import face_margins
from solver.stance import Stance

__all__ = ["AnalyticRegion", "analytic_region", "DEFAULT_SAMPLES", "FLOOR"]

FloatArray = NDArray[np.float64]
#: Samples of each of the three parametrisations of a type-3 curve before refinement.
DEFAULT_SAMPLES = 24
#: What the analytic method certifies at best, in stance scales (closed forms and Newton to ~1e-12).
FLOOR = 1e-9
#: Refinement limits: rounds and candidate points.
_MAX_ROUNDS = 40
_MAX_POINTS = 3000
#: Times the polygon is rebuilt with the curve points the triplets' bound found beyond it.
_REPASSES = 2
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
    pieces: list[Piece] = []
    curves: Curves = []
    skipped: list[tuple[int, int, int]] = []
    if k == 3:
        pieces = triplet_pieces(stance, (0, 1, 2), samples, 0, curves)
    else:
        outers: list[TripletOuter] = []
        pieces, skipped = many_pieces(stance, samples, curves, outers=outers)
    for i in np.flatnonzero(stance.quasi_flat_contacts):  # a quasi-flat contact holds the body alone
        f = np.zeros((1, k, 3))
        f[0, i, 2] = 1.0
        states = np.zeros(k, np.int8)
        states[i] = _CODE["sticking"]
        x0 = (stance.positions[i, :2] - stance.centroid[:2]) / stance.scale
        pieces.append(Piece(0, -10 - int(i), -1, x0[None, :], f, states, None, np.full((1, 2), np.nan)))
    region, flat = _certified(stance, with_tangents(pieces, curves, k), curves, tol)
    if k > 3 and region.status == "bounded":
        for again in range(_REPASSES, -1, -1):
            found = _triplet_reach(stance, region, outers, curves, flat, tol, samples, again == 0)
            if found is None:
                break
            # Curve points of a triplet beyond the polygon, past the level: the polygon takes them in.
            pieces += found
            region, flat = _certified(stance, with_tangents(pieces, curves, k), curves, tol)
            if region.status != "bounded":
                break
    mark_degenerate(region)  # as the SOCP's: no interior at the tolerance, the point or the segment
    region.inner_bound_only = k > 3
    region.skipped_triplets = skipped
    if k > 3:
        region.extras.update(inner_bound_only=True, skipped_triplets=[list(t) for t in skipped])
    region.seconds = time.perf_counter() - t0
    return region


def _triplet_reach(st: Stance, region: AnalyticRegion, outers: list[TripletOuter], curves: Curves,
                   flat: dict[str, Any], tol: float, samples: int, last: bool = False) -> list[Piece] | None:
    r"""Raise a k > 3 region's bound to cover every full triplet's region, not only its sampled arcs.

    The ring's lines support the regions of the triplets whose pieces they carry; another
    triplet's arc may pass between their samples. The bound holds for the hull of all the
    triplets' regions once each region :math:`R_T` lies within it of the polygon *P*, i.e.
    :math:`\max_d h_{R_T}(d) - h_P(d) \le b`: checked on each triplet's outer polygon from
    planar twists, refined along its curve where it reaches farther
    (:func:`~solver.analytic_reach.triplet_reach`). A triplet whose polygon cannot be built is
    certified as its own 3-contact region (whose supporting lines' crossings hold :math:`R_T` too).
    Returns the curve points found beyond the polygon when they keep it from the tolerance (the
    caller adds them and calls again), else None once the bound is set.
    """
    scale = st.scale
    poly = (region.polygon - st.centroid[:2]) / scale
    target = max(tol, 2 * FLOOR * scale) / scale
    got = triplet_reach(st, poly, region.hausdorff_bound / scale, outers, curves, flat, target, samples)
    reach = {idx: r * scale for idx, r in got.reach.items()}
    containers = [st.centroid[:2] + scale * q for q in got.polygons.values()]
    for idx in got.failed:
        reach[idx], own = _own_reach(st, idx, tol, region.polygon)
        containers.append(own)
    worst, who = max(((r, idx) for idx, r in reach.items()), default=(-math.inf, None))
    if got.escapes and worst > region.tolerance and not last:
        return got.escapes
    _contain(region, containers)
    if who is None or worst <= region.hausdorff_bound:
        return None
    region.hausdorff_bound = worst
    was = region.converged
    region.converged = worst <= region.tolerance
    if was and not region.converged:
        region.warnings.append(
            f"triplet {list(who)}'s region reaches {worst:.3g} m beyond the polygon, past the tolerance "
            f"{region.tolerance:.3g} m: an arc between the samples of another triplet's curve")
    return None


def _own_reach(st: Stance, idx: tuple[int, int, int], tol: float, poly: FloatArray) -> tuple[float, FloatArray]:
    """How far a triplet's own certified region's outer polygon reaches beyond ``poly`` (m; inf: none), and that polygon."""
    from solver.polygon import canonical_polygon, support_difference

    none = np.zeros((0, 2))
    sub = Stance(st.positions[list(idx)], st.normals[list(idx)], st.mu[list(idx)], weight=st.weight)
    own = analytic_region(sub, tolerance=tol)
    if own.status in ("empty", "not_applicable"):
        return -math.inf, none
    if own.status != "bounded" or not math.isfinite(own.hausdorff_bound) or len(own.outer_polygon) < 3:
        return math.inf, none
    outer = canonical_polygon(own.outer_polygon)
    return support_difference(outer, poly)[0], outer


def _contain(region: AnalyticRegion, containers: list[FloatArray]) -> None:
    r"""Make a k > 3 region's outer polygon the hull of the ring's and of the triplets' own outer polygons (m).

    The ring's lines support only the regions of the triplets whose pieces they carry: another
    triplet's region may cross them (by up to half a tolerance on random 4-6 contact stances).
    Each full triplet's region lies in its own outer polygon (its twists' half-planes, or its
    certified 3-contact region's), and what the other triplets contribute (their segments, a
    triangle inside the candidates' hull) lies in the ring's, so the hull :math:`O` of them all
    holds the triplet hull. Each of those polygons lies within the bound of the inner polygon
    *P* (the triplets' reach sets it), so :math:`\max_d h_O(d) - h_P(d)` stays within it too.
    The half-planes become :math:`O`'s edges, which hold the triplet hull; the ring's do not.
    """
    from solver.polygon import canonical_polygon

    parts = [region.outer_polygon, *[q for q in containers if len(q)]]
    if len(region.outer_polygon) < 3 or len(parts) == 1:
        return
    hull = canonical_polygon(np.concatenate(parts))
    if len(hull) < 3:
        return
    _, _, normals, offsets = polygon_edges(hull)
    region.outer_polygon = hull
    region.outer_lines = np.column_stack((normals, offsets))


def _certified(st: Stance, pieces: list[Piece], curves: Curves, tol: float) -> tuple[AnalyticRegion, dict[str, Any]]:
    """Hull, ring and certificate of the candidates, refining type-3 arcs until the bound is met; the final rows.

    Each round aims straight at the target level. After a round whose hull had edges without a
    certificate (a vertex with no supporting normal: a sample just past where a bridge touches a
    curve), the hulls drop such vertices (``hull_ring(..., prove=True)``), as they do once the
    refinement stalls: the lines of the neighbours certify the edge that skips them.
    """
    scale = st.scale
    target = max(tol, 2 * FLOOR * scale) / scale
    tried: dict[tuple[int, int], int] = {}
    hull: Hull | None = None
    flat = flatten(pieces, st.k)
    new: list[Piece] = []
    triplets = [idx for _, idx in curves]
    prove = False  # whether the ring proves corners' normals and skips vertices without one (hull_ring)
    checked: set[tuple[int, int]] = set()
    for round_ in range(_MAX_ROUNDS):
        flat = _extend(flat, new, st.k)  # the rows so far stay where they are: ``tried`` keys on them
        new = []
        hull = hull_ring(st, flat, prove, triplets)
        if hull is None:
            break
        open_ = (hull.edge_gap > target) & ~hull.edge_exact
        verify = _arcs_to_verify(hull, flat, open_, tried, checked, round_ == 0)
        if not np.any(open_ | verify):
            break
        # Straight to the target when the arcs' splits (gap ~ length^2, so sqrt(gap / target)
        # pieces each) fit the point budget: one round, and the next hull certifies it. Else in
        # steps, the worst edges first, so that a budget spent early leaves an even bound.
        gaps = hull.edge_gap[open_]
        need = float(np.sum(np.minimum(_MAX_SPLIT, 1.2 * np.sqrt(gaps / target) + 1), where=np.isfinite(gaps)))
        worst = float(np.max(gaps, where=np.isfinite(gaps), initial=0.0))
        fits = len(flat["points"]) + 3 * need <= _MAX_POINTS
        level = target if fits else max(target, worst / 16)
        todo = np.flatnonzero((open_ & ~(hull.edge_gap <= level)) | verify).tolist()
        before = sum(tried.values())
        new = refine(flat, hull, todo, level, curves, tried, st.k)
        if sum(len(q.points) for q in pieces) > _MAX_POINTS:
            new = []
            break  # the budget is spent
        if sum(tried.values()) == before:
            if prove:
                break  # every open edge has had all its tries
            # Open edges the curves cannot close: where they end at a corner (a bridge between two
            # pieces, a segment's end), prove the edges' own normals there, and refine what is left.
            prove, new = True, []
            continue
        pieces += new
        # An uncertified edge (an end with no supporting normal) is a sample just past where a
        # bridge between two curves touches one of them (a bitangent), or on a tight turn: only a
        # point at the tangency to ~EPS / length rad would give it a normal, and each round's
        # points land closer but past it again (uneven4: five rounds). The next hull drops such
        # vertices at once: the neighbours' lines, checked against them, certify the edge that
        # skips them (the stalled refinement's own fallback, here a round earlier).
        prove = prove or not bool(np.all(np.isfinite(hull.edge_gap)))
    if hull is not None and not prove and np.any((hull.edge_gap > target) & ~hull.edge_exact):
        hull = hull_ring(st, flat, True, triplets)  # the budget ran out with open edges
    flat = _extend(flat, new, st.k)
    common: dict[str, Any] = dict(
        candidate_points=st.centroid[:2] + scale * flat["points"],
        candidate_forces=flat["forces"] * st.weight,
        candidate_types=flat["kind"],
        tolerance=tol,
    )
    if len(flat["points"]) == 0:
        return AnalyticRegion("empty", scale, st.weight, **common), flat
    if hull is None:
        from solver.polygon import canonical_polygon

        poly = canonical_polygon(common["candidate_points"])
        return AnalyticRegion("degenerate", scale, st.weight, polygon=poly, hausdorff_bound=0.0, **common), flat
    ring, split = lift_rule(hull.ring, st.weight, tol)
    ring = replace(ring, edge_margin=face_margins(ring.forces, ring.edge_type, ring.edge_states, st.normals, st.mu))
    out = AnalyticRegion("bounded", scale, st.weight, ring=ring, **common)
    gaps = np.concatenate([hull.edge_gap[:, None], np.zeros((len(hull.edge_gap), 1))], axis=1).ravel()
    # A split edge's junction lies on its line, which is its ends': the edge's crossing serves both halves.
    outer = np.insert(hull.outer, split, hull.outer[split - 1], axis=0) if len(split) else hull.outer
    limit = f"the budget of {_MAX_POINTS} candidate points" if len(flat["points"]) > _MAX_POINTS else ""
    finish(out, scale * (gaps + hull.slack), scale * outer + st.centroid[:2], 2 * FLOOR * scale,
           1e-12 * scale, limit)
    return out, flat


def _arcs_to_verify(hull: Hull, flat: dict[str, Any], open_: NDArray[np.bool_], tried: dict[tuple[int, int], int],
                    checked: set[tuple[int, int]], first: bool) -> NDArray[np.bool_]:
    r"""The first hull's type-3 arcs already within the target, each split once all the same.

    An arc's gap is certified by its ends' tangent lines, which support the region only where its
    ends are boundary points of it. A type-3 candidate can lie inside the region, on a branch of
    the curve the boundary does not follow: on a random tame stance at 1e-2 of the diameter the
    first samples missed the boundary's branch between two such points 0.28 m apart, whose lines
    then gave the arc a gap under the target, and the polygon lay 1.8 tolerances inside R~ there.
    A point of the curve between them, found or not, tests those lines; the arcs of the first
    hull (both ends on one triplet's curve) are asked so until the refinement's tries run out.
    """
    verify = np.zeros(len(open_), bool)
    if not (first or checked):
        return verify
    closed = ~hull.edge_exact & (hull.edge_gap > 0) & ~open_
    trip = flat["triplet"]
    for j in np.flatnonzero(closed).tolist():
        key = pair(hull, j, flat)
        if first and trip[key[0]] == trip[key[1]] >= 0:
            checked.add(key)
        verify[j] = key in checked and tried.get(key, 0) < ATTEMPTS
    return verify


def _extend(flat: dict[str, Any], new: list[Piece], k: int) -> dict[str, Any]:
    """``flatten(pieces + new)`` from ``flat = flatten(pieces)``: only the new pieces are flattened."""
    if not new:
        return flat
    more = flatten(new, k)
    return {key: np.concatenate([flat[key], more[key]]) for key in flat}
