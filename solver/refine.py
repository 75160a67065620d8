r"""The adaptive support-query loop: which directions to ask, until the certified bound is met.

Support points in direction order form a :class:`~solver.certified.BoundaryRing` whose normals are
the query directions. Each edge keeps its gap (that of :func:`~solver.certified.certify`) until a
new point lands between its ends, and each round queries new directions only where the gap exceeds
the tolerance:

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

import bisect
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


def _chords(a: list[list[float]], b: list[list[float]], noise: float
            ) -> tuple[list[float], list[float], list[float]]:
    """:func:`~solver.certified.gaps_of` of the edges from rows ``a[i]`` to ``b[i]`` (``(dx, dy, h, px, py)``).

    Also each chord's normal angle in ``[0, 2 pi)`` and its length. The same formula step by step
    on plain floats, since numpy's fixed cost per call would outweigh the arithmetic of the few
    edges a round changes; the transcendental functions are numpy's, one call for all edges (its
    ``arctan2``, ``tan`` and ``hypot`` differ from :mod:`math` in the last bit), so the numbers are
    the same to the bit.

    Examples
    --------
    >>> from solver.certified import gaps_of
    >>> rng = np.random.default_rng(0)
    >>> p, d = rng.normal(size=(40, 2)), rng.normal(size=(40, 2))
    >>> d[5], p[7], d[9], d[11], p[13] = d[4], p[6], -d[8], d[10] * 1.0000000001, p[12] + 1e-9
    >>> d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    >>> h = np.einsum("ij,ij->i", d, p) + rng.uniform(0, 1e-6, 40)
    >>> rows = np.column_stack((d, h, p)).tolist()
    >>> gaps, normals, lengths = _chords(rows, rows[1:] + rows[:1], 1e-7)
    >>> e = np.roll(p, -1, axis=0) - p
    >>> gaps == gaps_of(p, d, h, 1e-7)[0].tolist(), normals == (np.arctan2(-e[:, 0], e[:, 1]) % _TWO_PI).tolist()
    (True, True)
    >>> lengths == np.hypot(e[:, 0], e[:, 1]).tolist()
    True
    """
    m = len(a)
    ex = [q[3] - p[3] for p, q in zip(a, b, strict=True)]
    ey = [q[4] - p[4] for p, q in zip(a, b, strict=True)]
    cross = [p[0] * q[1] - p[1] * q[0] for p, q in zip(a, b, strict=True)]
    dot = [p[0] * q[0] + p[1] * q[1] for p, q in zip(a, b, strict=True)]
    angles = (np.arctan2(np.array([-x for x in ex] + cross), np.array(ey + dot)) % _TWO_PI).tolist()
    gx, gy, half = [0.0] * m, [0.0] * m, [0.0] * m  # the point-to-crossing offsets, the half spans
    for i, (p, q) in enumerate(zip(a, b, strict=True)):
        span = angles[m + i]
        if span > _TWO_PI - 1e-12:  # the same direction, up to rounding
            span = angles[m + i] = 0.0
        if not 1e-12 < span < math.pi - 1e-12:
            continue  # parallel or half a turn: no crossing needed
        half[i] = min(span, math.pi - 1e-12) / 2
        c = cross[i]
        if c == 0.0:  # cannot happen strictly inside the span; numpy's division would give inf
            gx[i] = gy[i] = math.inf
            continue
        qx = (p[2] * q[1] - q[2] * p[1]) / c - p[3]
        qy = (p[0] * q[2] - q[0] * p[2]) / c - p[4]
        ee = ex[i] * ex[i] + ey[i] * ey[i]
        t = (qx * ex[i] + qy * ey[i]) / ee if ee > 0 else 0.0
        t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t  # as np.clip, nan stays nan
        gx[i], gy[i] = qx - t * ex[i], qy - t * ey[i]
    norms = np.hypot(np.array(ex + gx), np.array(ey + gy)).tolist()
    tans = np.tan(np.array(half)).tolist()
    gaps = []
    for i in range(m):
        span, ee = angles[m + i], ex[i] * ex[i] + ey[i] * ey[i]
        if ee <= 0.0:  # one point twice (a corner between two pieces): nothing between them
            gap = 0.0
        elif span >= math.pi - 1e-12:
            gap = math.inf
        elif span <= 1e-12:  # one direction twice: both points lie on its line
            gap = min(math.sqrt(ee), noise)
        else:  # the crossing's distance, capped by the widest triangle the span allows
            cap = math.sqrt(ee) * tans[i] / 2 + noise
            gap = norms[m + i]
            gap = min(gap, cap) if math.isfinite(gap) else cap
        gaps.append(gap + noise)
    return gaps, angles[:m], norms[:m]


class _Ring:
    """The support results so far, in direction order, with what the next round needs of each edge.

    Rows ``(dx, dy, h, px, py, *z)`` (direction, support value and point (m), then the raw
    solution: forces in weights, the normalised COM) are stored in the order they arrive (``a``,
    ``codes``); ``order`` lists them by direction angle. An edge is kept under the store index of
    its first point: it changes only when a point lands between its ends, so a round recomputes
    just the edges on either side of its new points, in plain floats (numpy's fixed cost per call
    on a few edges would cost as much as the solves).
    """

    def __init__(self, stance: Stance, noise: float, etol: float) -> None:
        self.stance, self.noise, self.etol = stance, noise, etol
        self.a = np.zeros((0, 5 + stance.k * 3 + 2))
        self.codes = np.zeros((0, stance.k), np.int8)
        self.order: list[int] = []  # store indices by angle
        self.sorted_ang: list[float] = []  # their angles, for bisection
        # By store index: of the point,
        self.rows: list[list[float]] = []  # (dx, dy, h, px, py)
        self.ang: list[float] = []
        self.states: list[tuple[int, ...]] = []
        self.sliding: list[bool] = []  # every contact sliding
        self.kinds: list[int] = []  # boundary types, filled in only when asked (:meth:`types`)
        # and of the edge from it to the next point.
        self.gap: list[float] = []
        self.normal: list[float] = []  # the chord's outward normal, nan unless strictly inside the span
        self.span: list[float] = []
        self.length: list[float] = []
        self.carry_next: list[bool] = []  # this point's line carries the next point
        self.carried_back: list[bool] = []  # the next point's line carries this one
        self.same: list[bool] = []
        self.curved: list[bool] = []  # both ends all-sliding, in the same states

    def add(self, rows: list[FloatArray]) -> None:
        """Insert new rows in direction order and recompute the edges they touch."""
        if not rows:
            return
        st = self.stance
        new = np.array(rows)
        codes = state_codes(new[:, 5 : 5 + 3 * st.k].reshape(len(new), st.k, 3), st.normals, st.mu)
        base = len(self.rows)
        self.a, self.codes = np.concatenate((self.a, new)), np.concatenate((self.codes, codes))
        ang = (np.arctan2(new[:, 1], new[:, 0]) % _TWO_PI).tolist()
        self.rows += new[:, :5].tolist()
        self.ang += ang
        states = [tuple(c) for c in codes.tolist()]
        self.states += states
        self.sliding += [s.count(SLIDING) == st.k for s in states]
        pad = len(rows)
        for col in (self.gap, self.normal, self.span, self.length):
            col += [math.nan] * pad
        for flag in (self.carry_next, self.carried_back, self.same, self.curved):
            flag += [False] * pad
        order, keys = self.order, self.sorted_ang
        for idx, t in enumerate(ang, base):
            # After any equal angle: the order of a stable sort of the old ring then the new rows.
            pos = bisect.bisect_right(keys, t)
            keys.insert(pos, t)
            order.insert(pos, idx)
        n = len(order)
        at = [i for i, s in enumerate(order) if s >= base]
        self._edges([(order[i], order[(i + 1) % n]) for i in sorted(set(at).union((i - 1) % n for i in at))])

    def _edges(self, pairs: list[tuple[int, int]]) -> None:
        """The state of the edges from store row ``s`` to ``t`` for ``(s, t)`` in ``pairs``."""
        rows, ang, states = self.rows, self.ang, self.states
        a, b = [rows[s] for s, _ in pairs], [rows[t] for _, t in pairs]
        gaps, normals, lengths = _chords(a, b, self.noise)
        etol = self.etol
        for (s, t), p, q, gap, normal, length in zip(pairs, a, b, gaps, normals, lengths, strict=True):
            span = (ang[t] - ang[s]) % _TWO_PI
            off = (normal - ang[s]) % _TWO_PI
            self.normal[s] = normal if length > 0 and 1e-9 < off < span - 1e-9 else math.nan
            self.span[s], self.length[s], self.gap[s] = span, length, gap
            self.carry_next[s] = p[2] - (p[0] * q[3] + p[1] * q[4]) <= etol
            self.carried_back[s] = q[2] - (q[0] * p[3] + q[1] * p[4]) <= etol
            self.same[s] = same = states[s] == states[t]
            self.curved[s] = same and self.sliding[s]

    def faces(self) -> list[bool]:
        """Per point in direction order: whether it is a face point.

        Its line carries both its neighbours and its states are a straight type's (1 or 2); at a
        smooth junction a curve's end point also carries its neighbours, with type 3.
        """
        order, kinds = self.order, self.types()
        return [self.carry_next[s] and self.carried_back[order[i - 1]] and kinds[s] in (1, 2)
                for i, s in enumerate(order)]

    def types(self) -> list[int]:
        """The boundary type of every stored row (computed once per row, only when asked)."""
        if len(self.kinds) < len(self.rows):
            self.kinds += point_types(self.codes[len(self.kinds) :]).tolist()
        return self.kinds

    def arrays(self) -> tuple[FloatArray, NDArray[np.int8], NDArray[np.int8]]:
        """Rows, state codes and boundary types in direction order."""
        idx = np.array(self.order, dtype=np.intp)
        return self.a[idx], self.codes[idx], np.array(self.types(), np.int8)[idx]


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


def _plan(ring: _Ring, target: float) -> list[float]:
    """New directions for the edges whose gap exceeds ``target`` (see the module's docstring)."""
    out: list[float] = []
    gap, ang, span, normal, curved = ring.gap, ring.ang, ring.span, ring.normal, ring.curved
    for s in ring.order:
        g = gap[s]
        if not g > target:
            continue
        nrm = normal[s]
        if curved[s]:
            m = min(MAX_SPLIT, max(2, math.ceil(0.6 * math.sqrt(g / target))))
            a0, w = ang[s], span[s]
            split = [a0 + w * q / m for q in range(1, m)]
            if math.isfinite(nrm):  # the chord's own normal instead of the nearest split: it finds faces
                near = min(range(m - 1), key=lambda q: abs((split[q] - nrm + math.pi) % _TWO_PI - math.pi))
                split[near] = nrm
            out += split
        elif math.isfinite(nrm):
            out.append(nrm)
        else:
            out.append(ang[s] + span[s] / 2)
    return out


def _turn(span: float, length: float) -> float:
    """Turn per length of an edge: ``inf`` or ``nan`` for a point twice, as numpy divides."""
    if length > 0:
        return span / length
    return math.inf if span > 0 else math.nan


def _settle(ring: _Ring, min_length: float) -> list[float]:
    """Normals of the long edges whose labels the sampling left open.

    That is a curved chord between points of different states (a transition, or a straight
    piece hidden between a corner and a curve), or a straight edge with no face point to label
    it. The query along its normal either lands on its face or finds a point between.
    """
    order, n = ring.order, len(ring.order)
    nxt, back, length, span = ring.carry_next, ring.carried_back, ring.length, ring.span
    face = ring.faces()
    out: list[float] = []
    for i, s in enumerate(order):
        nrm = ring.normal[s]
        if not (length[s] > min_length and math.isfinite(nrm)):
            continue
        r, t = order[i - 1], order[(i + 1) % n]
        if nxt[s] or back[s]:  # exact: labelled only by a face point at either end
            ask = not (face[i] or face[(i + 1) % n])
        elif not ring.same[s]:
            ask = True
        else:
            # A straight edge between two junctions has the ends' states of the curves beyond, not its
            # own: only a face point (the answer along its normal) labels it. A sampled chord that turns
            # far less per length than its neighbours may hide such a face between two points of one curve.
            before, after = _turn(span[r], length[r]), _turn(span[t], length[t])
            ask = not (math.isnan(before) or math.isnan(after)) and span[s] / length[s] < FLAT * min(before, after)
        if ask:
            out.append(nrm)
    return out


def _ring_of(stance: Stance, ring: _Ring, clip_box: tuple[float, float, float, float] | None) -> BoundaryRing:
    """The certified ring of support results ``a`` (rows of :class:`_Ring`), with edge labels.

    An exact edge takes the states of a face point (a support point whose line carries both
    its neighbours: the answer to a query along that face's normal); otherwise it is straight
    but unlabelled, since its ends are junctions that carry the states of the pieces beyond. A
    sampled edge takes the states of its two ends when they agree, else it is a transition
    (unlabelled).
    """
    a, codes, types = ring.arrays()
    k, n = stance.k, len(a)
    j = np.arange(1, n + 1) % n
    exact = np.array([ring.carry_next[s] or ring.carried_back[s] for s in ring.order], bool)
    same = np.array([ring.same[s] for s in ring.order], bool)
    face = np.array(ring.faces(), bool)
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
    ring = _Ring(stance, noise, etol)
    ring.add(_optimal(first))
    cap = max_solves if directions is None else n0
    settle_left = SETTLE_ROUNDS
    capped = False
    while directions is None:
        if cancel is not None and cancel.is_set():
            raise Cancelled("the region computation was cancelled")
        todo = _plan(ring, target)
        if settle_left > 0 and max(ring.gap) <= 4 * target:
            # Close to the bound: settle labels in the same rounds as the last refinements.
            settle_left -= 1
            planned = set(np.round(todo, 9).tolist())
            todo += [t for t in _settle(ring, SETTLE_LENGTH * tol) if round(t, 9) not in planned]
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
    out.ring = _ring_of(stance, ring, box)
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
