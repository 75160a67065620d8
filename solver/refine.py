r"""The adaptive support-query loop: which directions to ask, until the certified bound is met.

Support points in direction order form a :class:`~solver.certified.BoundaryRing` whose normals are
the query directions. Each round computes every edge's gap at once (:func:`~solver.certified.certify`)
and queries new directions only where the gap exceeds the tolerance:

* an edge between points of different contact states, or of a straight type (1 or 2), is asked
  along its own outward normal: on a straight piece the answer lands on the face and closes both
  halves at once;
* a curved (type-3) arc is split into :math:`m = \lceil\sqrt{g/\text{tol}}\rceil` equal angles at
  once, since the gap of an arc falls with the square of its angular width.

Label settling then asks the normal of each long edge whose end states differ, a few rounds, so
that a transition between pieces is placed to within a few tolerances; it stops as soon as no
edge is left undecided. An edge is *exact* (a straight piece of the boundary) when one end's
supporting line carries the other end.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from numpy.typing import NDArray

from solver.certified import (
    CLIP,
    SLIDING,
    BoundaryRing,
    CertifiedRegion,
    certify,
    finish,
    gaps_of,
    point_types,
    state_codes,
)
from solver.errors import Cancelled, SolverFailure
from solver.polygon import canonical_polygon, width
from solver.socp import SupportSolver, SupportStatus
from solver.stance import Stance

__all__ = ["support_region", "INITIAL_DIRECTIONS", "MAX_SOLVES", "CLIP_DIAMETERS"]

FloatArray = NDArray[np.float64]
_TWO_PI = 2 * math.pi

#: Directions of the first pass; fixed so results are reproducible.
INITIAL_DIRECTIONS = 8
#: Clip box half-width for unbounded regions, in stance diameters around the contacts.
CLIP_DIAMETERS = 10.0
#: Upper bound on support queries for one region.
MAX_SOLVES = 4000
#: A support point within this many stance scales of another's supporting line makes the edge
#: between them exact (well above Clarabel's ~1e-9 accuracy, well below any curve's sagitta that
#: matters): a fixed fraction of the stance, not of the tolerance, so that near a smooth junction a
#: curve within a loose tolerance of its tangent does not pass for a straight piece.
EXACT_TOL = 1e-7
#: Accuracy of a support point and value, in stance scales. Clarabel's tolerances are 1e-8 relative;
#: against a solve at 1e-12 the default answers differ by up to 4e-8 scales (1200 random queries).
NOISE = 1e-7
#: Rounds of label settling, and the edge length (in tolerances) worth a query.
SETTLE_ROUNDS = 3
SETTLE_LENGTH = 10.0
#: A sampled chord that turns less per length than this fraction of both neighbours is asked along
#: its normal: it may hide a straight face between two points of one curve.
FLAT = 0.5
#: Most directions one arc is split into in one round.
MAX_SPLIT = 16


class _Ring:
    """The support results so far, sorted by direction angle, with their contact-state codes.

    Rows are ``(dx, dy, h, px, py, *z)``: direction, support value and point (m), and the raw
    solution (forces in weights, then the normalised COM).
    """

    def __init__(self, stance: Stance) -> None:
        self.stance = stance
        self.a = np.zeros((0, 5 + stance.k * 3 + 2))
        self.codes = np.zeros((0, stance.k), np.int8)
        self.types = np.zeros(0, np.int8)

    def add(self, rows: list[FloatArray]) -> None:
        if not rows:
            return
        st = self.stance
        new = np.array(rows)
        codes = state_codes(new[:, 5 : 5 + 3 * st.k].reshape(len(new), st.k, 3), st.normals, st.mu)
        a, c = np.concatenate((self.a, new)), np.concatenate((self.codes, codes))
        t = np.concatenate((self.types, point_types(codes)))
        order = np.argsort(np.arctan2(a[:, 1], a[:, 0]) % _TWO_PI, kind="stable")
        self.a, self.codes, self.types = a[order], c[order], t[order]


def _query(solver: SupportSolver, theta: float) -> tuple[SupportStatus, FloatArray | None, FloatArray | None]:
    """One support query at angle ``theta``, retried at two slightly rotated angles if Clarabel fails."""
    for nudge in (0.0, 1e-7, -1e-7):
        status, row, ray = solver.solve_angle(theta + nudge)
        if status is not SupportStatus.FAILED:
            return status, row, ray
    raise SolverFailure(
        f"Clarabel failed on the support query at angle {theta:.9g} rad after retries; the stance may be "
        "badly conditioned (check for near-duplicate contacts or extreme mu)"
    )


class _Edges:
    """Everything one round needs about the edges ``i -> i+1`` of a ring, computed at once."""

    def __init__(self, a: FloatArray, codes: NDArray[np.int8], kind: NDArray[np.int8], noise: float, etol: float) -> None:
        n = len(a)
        self.j = j = np.arange(1, n + 1) % n
        prv = np.arange(-1, n - 1) % n
        dx, dy, h, px, py = a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4]
        self.ang = ang = np.arctan2(dy, dx) % _TWO_PI
        self.span = span = (ang[j] - ang) % _TWO_PI
        ex, ey = px[j] - px, py[j] - py
        self.length = length = np.hypot(ex, ey)
        normal = np.arctan2(-ex, ey) % _TWO_PI
        off = (normal - ang) % _TWO_PI
        self.normal = np.where((length > 0) & (off > 1e-9) & (off < span - 1e-9), normal, np.nan)
        self.carry_next = h - (dx * px[j] + dy * py[j]) <= etol
        self.carry_prev = h - (dx * px[prv] + dy * py[prv]) <= etol
        self.same = np.all(codes == codes[j], axis=1)
        # A face point: its line carries both neighbours, and its states are a straight type's (1 or
        # 2); at a smooth junction a curve's end point also carries its neighbours, with type 3.
        self.face = self.carry_next & self.carry_prev & ((kind == 1) | (kind == 2))
        self.curved = self.same & np.all(codes == SLIDING, axis=1)
        self.gap = gaps_of(a[:, 3:5], a[:, 0:2], h, noise)[0]


def _plan(e: _Edges, target: float) -> list[float]:
    """New directions for the edges whose gap exceeds ``target`` (see the module's docstring)."""
    out: list[float] = []
    ang, span, normal, gap, curved = e.ang, e.span, e.normal, e.gap, e.curved
    for i in np.flatnonzero(gap > target).tolist():
        if curved[i]:
            m = min(MAX_SPLIT, max(2, math.ceil(0.6 * math.sqrt(gap[i] / target))))
            split = (ang[i] + span[i] * np.arange(1, m) / m).tolist()
            if math.isfinite(normal[i]):  # the chord's own normal instead of the nearest split: it finds faces
                near = int(np.argmin(np.abs((np.array(split) - normal[i] + math.pi) % _TWO_PI - math.pi)))
                split[near] = float(normal[i])
            out += split
        elif math.isfinite(normal[i]):
            out.append(float(normal[i]))
        else:
            out.append(float(ang[i] + span[i] / 2))
    return out


def _settle(e: _Edges, min_length: float) -> list[float]:
    """Normals of the long edges whose labels the sampling left open.

    That is a curved chord between points of different states (a transition, or a straight
    piece hidden between a corner and a curve), or a straight edge with no face point to label
    it. The query along its normal either lands on its face or finds a point between.
    """
    j = e.j
    face = e.face
    exact = e.carry_next | e.carry_prev[j]
    # A straight edge between two junctions has the ends' states of the curves beyond, not its own:
    # only a face point (the answer along its normal) labels it. A sampled chord that turns far
    # less per length than its neighbours may hide such a face between two points of one curve.
    with np.errstate(invalid="ignore", divide="ignore"):
        turn = e.span / e.length
    flat = turn < FLAT * np.minimum(turn[np.arange(-1, len(j) - 1) % len(j)], turn[j])
    ask = (e.length > min_length) & np.where(exact, ~(face | face[j]), ~e.same | flat)
    return [float(t) for t in e.normal[ask] if math.isfinite(t)]


def _ring_of(stance: Stance, ring: _Ring, etol: float, clip_box: tuple[float, float, float, float] | None
             ) -> BoundaryRing:
    """The certified ring of support results ``a`` (rows of :class:`_Ring`), with edge labels.

    An exact edge takes the states of a face point (a support point whose line carries both
    its neighbours: the answer to a query along that face's normal); otherwise it is straight
    but unlabelled, since its ends are junctions that carry the states of the pieces beyond. A
    sampled edge takes the states of its two ends when they agree, else it is a transition
    (unlabelled).
    """
    a, codes = ring.a, ring.codes
    k, n = stance.k, len(a)
    types = ring.types
    e = _Edges(a, codes, types, 0.0, etol)
    nxt, prv, j, same = e.carry_next, e.carry_prev, e.j, e.same
    face = e.face
    exact = nxt | prv[j]
    src = np.where(exact, np.where(face, np.arange(n), np.where(face[j], j, -1)), np.where(same, np.arange(n), -1))
    edge_states = np.where((src >= 0)[:, None], codes[np.maximum(src, 0)], -1).astype(np.int8)
    edge_type = np.where(src >= 0, types[np.maximum(src, 0)], 0).astype(np.int8)
    if clip_box is not None:
        p, q = a[:, 3:5], a[j, 3:5]
        tol = 1e-9 * max(1.0, abs(clip_box[2] - clip_box[0]))
        on = np.zeros(n, bool)
        for axis, value in ((0, clip_box[0]), (0, clip_box[2]), (1, clip_box[1]), (1, clip_box[3])):
            on |= (np.abs(p[:, axis] - value) <= tol) & (np.abs(q[:, axis] - value) <= tol)
        edge_type = np.where(on, CLIP, edge_type).astype(np.int8)
        edge_states[on] = -1
    forces = a[:, 5 : 5 + 3 * k].reshape(n, k, 3) * stance.weight
    return BoundaryRing(a[:, 3:5].copy(), a[:, 0:2].copy(), a[:, 2].copy(), forces, codes,
                        edge_type, edge_states, exact)


def support_region(stance: Stance, tolerance: float | None = None, directions: int | None = None,
                   max_solves: int = MAX_SOLVES, cancel: threading.Event | None = None) -> CertifiedRegion:
    r"""Compute :math:`\tilde{\mathcal R}` by support queries (the SOCP method).

    Parameters
    ----------
    stance
        The stance.
    tolerance
        Target Hausdorff bound in metres (default ``1e-4`` times the stance diameter). Below
        what the solver can certify (:data:`NOISE` stance scales, twice over) the loop stops
        there and says so in ``warnings``.
    directions
        If given, query exactly this many uniform directions (no refinement); the bound is
        then whatever those directions certify.
    max_solves
        Safety cap on the number of queries; if reached, ``converged`` is false.
    cancel
        Checked between rounds of queries: once set, :class:`~solver.errors.Cancelled` is raised.

    Returns
    -------
    CertifiedRegion
        With ``extras["solves"]``; statuses ``bounded``, ``empty``, ``unbounded`` (clipped to a
        box of :data:`CLIP_DIAMETERS` stance diameters, recession rays from the certificates)
        or ``degenerate`` (no interior at the tolerance).

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> reg = support_region(st)
    >>> reg.status, round(reg.area, 6), reg.hausdorff_bound <= 1e-4
    ('bounded', 0.5, True)
    """
    t0 = time.perf_counter()
    tol = 1e-4 * stance.diameter if tolerance is None else float(tolerance)
    scale, weight = stance.scale, stance.weight
    noise, etol = NOISE * scale, EXACT_TOL * scale
    target = max(tol - noise, 2 * noise)  # the polygon's own clean-up adds ``noise`` to the bound
    n0 = INITIAL_DIRECTIONS if directions is None else int(directions)
    solver = SupportSolver(stance)

    def region(status: str, **kw: object) -> CertifiedRegion:
        out = CertifiedRegion(status, scale, weight, tolerance=tol, **kw)  # type: ignore[arg-type]
        out.extras["solves"] = solver.solves + spent
        return out

    spent = 0
    angles = (_TWO_PI * np.arange(n0) / n0).tolist()
    status, row, ray = _query(solver, angles[0])
    if status is SupportStatus.INFEASIBLE:
        r = region("empty")
        r.seconds = time.perf_counter() - t0
        return r
    first = [(status, row, ray)] + [_query(solver, t) for t in angles[1:]]
    rays = [r for s, _, r in first if s is SupportStatus.UNBOUNDED and r is not None]
    box = None
    if any(s is SupportStatus.UNBOUNDED for s, _, _ in first):
        spent = solver.solves
        half = CLIP_DIAMETERS * stance.diameter
        c = stance.centroid
        box = (float(c[0] - half), float(c[1] - half), float(c[0] + half), float(c[1] + half))
        solver = SupportSolver(stance, box=half)
        first = [_query(solver, t) for t in angles]
    ring = _Ring(stance)
    ring.add(_optimal(first))
    cap = max_solves if directions is None else n0
    settle_left = SETTLE_ROUNDS
    capped = False
    while directions is None:
        if cancel is not None and cancel.is_set():
            raise Cancelled("the region computation was cancelled")
        edges = _Edges(ring.a, ring.codes, ring.types, noise, etol)
        todo = _plan(edges, target)
        if settle_left > 0 and float(np.max(edges.gap)) <= 4 * target:
            # Close to the bound: settle labels in the same rounds as the last refinements.
            settle_left -= 1
            planned = set(np.round(todo, 9).tolist())
            todo += [t for t in _settle(edges, SETTLE_LENGTH * tol) if round(t, 9) not in planned]
        if not todo:
            break
        if solver.solves + spent + len(todo) > cap:
            capped = True
            break
        res = [_query(solver, t) for t in todo]
        if any(s is not SupportStatus.OPTIMAL for s, _, _ in res):  # boundedness was settled by the first pass
            bad = next(s for s, _, _ in res if s is not SupportStatus.OPTIMAL)
            raise SolverFailure(f"a support query returned {bad.value} during refinement")
        ring.add(_optimal(res))
    out = region("unbounded" if box is not None else "bounded", clip_box=box,
                 recession_directions=_dedupe_rays(rays))
    out.ring = _ring_of(stance, ring, etol, box)
    gaps, outer = certify(out.ring, noise)
    limit = f"the cap of {cap} support queries" if capped else f"{n0} uniform directions" if directions else ""
    finish(out, gaps, outer, 3 * noise, noise, limit)
    if box is None and width(out.polygon) <= tol:
        # No interior at this tolerance: report the point or the segment, not a sliver.
        out.status = "degenerate"
        ends = canonical_polygon(out.polygon)
        if len(ends) > 2:
            ends = canonical_polygon(ends[[0, int(np.argmax(np.linalg.norm(ends - ends[0], axis=1)))]])
        if len(ends) == 2 and np.linalg.norm(ends[1] - ends[0]) <= tol:
            ends = ends.mean(axis=0, keepdims=True)
        out.polygon = np.asarray(ends)
    out.seconds = time.perf_counter() - t0
    return out


def _optimal(res: list[tuple[SupportStatus, FloatArray | None, FloatArray | None]]) -> list[FloatArray]:
    return [row for s, row, _ in res if s is SupportStatus.OPTIMAL and row is not None]


def _dedupe_rays(rays: list[FloatArray]) -> list[FloatArray]:
    out: list[FloatArray] = []
    for r in sorted(rays, key=lambda v: math.atan2(v[1], v[0]) % _TWO_PI):
        a = math.atan2(r[1], r[0])
        if not out or abs(((a - math.atan2(out[-1][1], out[-1][0]) + math.pi) % _TWO_PI) - math.pi) > 1e-6:
            out.append(r)
    return out
