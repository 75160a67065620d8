r"""The adaptive support-query loop: which directions to ask, until the certified bound is met.

Support points in direction order form a :class:`~solver.certified.BoundaryRing` whose normals are
the query directions. Each edge keeps its gap (that of :func:`~solver.certified.certify`) until a
new point lands between its ends, and each round queries new directions only where the gap exceeds
the tolerance (:func:`solver.query_plan.plan`: along a straight edge's normal, a curved arc split
into equal angles).

Label settling then asks about each long edge whose end states differ, a few rounds
(:data:`SETTLE_ROUNDS`), so that a transition between pieces is placed to within a few tolerances;
it stops as soon as no edge is left undecided. An edge is *exact* (a straight piece of the
boundary) when one end's supporting line carries the other end; it is labelled by a face point of
its piece (:meth:`~solver.support_ring.SupportRing.face_source`). A long chord of one state may
hide a straight face; after settling, :data:`HUNT_ROUNDS` more rounds ask only those
(:func:`solver.query_plan.settle`).

The first pass asks :data:`INITIAL_DIRECTIONS` uniform directions, the axes: any recession direction
of an unbounded region has a positive product with one of them, the set is symmetric under
mirroring (a mirrored stance costs the same queries) and the refinement places the rest where the
gaps are.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from numpy.typing import NDArray

from solver.certified import CertifiedRegion, finish
from solver.contact_state import row_states
from solver.degenerate import mark_degenerate
from solver.errors import Cancelled, SolverFailure
from solver.face_ends import Precise
from solver.labelled_ring import certified_ring
from solver.query_plan import SLIP_LENGTH, plan, settle
from solver.socp import SupportSolver, SupportStatus
from solver.stance import Stance
from solver.support_ring import SupportRing

__all__ = ["support_region", "INITIAL_DIRECTIONS", "MAX_SOLVES", "CLIP_DIAMETERS"]

FloatArray = NDArray[np.float64]
_TWO_PI = 2 * math.pi

#: Directions of the first pass; fixed so results are reproducible.
INITIAL_DIRECTIONS = 4
#: Clip box half-width for unbounded regions, in stance diameters around the contacts.
CLIP_DIAMETERS = 10.0
#: Times the clip box grows tenfold when it misses an unbounded region (:func:`support_region`).
BOX_GROWTH = 3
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
#: Rounds of label settling.
SETTLE_ROUNDS = 4
#: Settling starts once the widest gap is within this many tolerances (with the last refinements).
SETTLE_START = 4.0
#: Rounds after label settling that hunt only hidden faces: a query along a chord's normal lands
#: beside such a face, not on it, and the chords it leaves close in on the face's normal round by round.
HUNT_ROUNDS = 4
#: Below this tolerance (stance scales) a face's junction is placed from precise answers at its ends
#: (:meth:`~solver.socp.SupportSolver.precise_row`, :func:`solver.junction.place_junctions`): from a
#: default one, the model's root lay 0.6 mm off, 600 tolerances at 1e-6 of the diameter, and 1-5 mm
#: (12-100 tolerances) on 3 of 1000 random tame stances at 3e-5. At the default tolerance (1.7e-4
#: stance scales on a triangle) it would cost +6% solves; there only the uncertain faces (:data:`SPREAD`).
PRECISE_BELOW = 1e-4
#: Above it, a face's ends are asked precisely where its junction from default answers moves by more
#: than this many tolerances for their forces' accuracy (:func:`solver.face_mechanics.end_spread`):
#: it took 6 of the 39 disagreements on 50 000 random tame stances at the default tolerance, at +0.7%
#: solves there, +0.25% at 3e-4, +0.04% at 1e-3, none coarser (a third of a tolerance took the same 6,
#: at +1.9%; every face, as below PRECISE_BELOW, 14 at +6%).
SPREAD = 1.0


def _precise(solver: SupportSolver, stance: Stance) -> Precise:
    """A direction's precise answer for the junction rule: its point, forces (weights) and states."""
    k = stance.k

    def answer(normal: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int8]] | None:
        row = solver.precise_row(math.atan2(float(normal[1]), float(normal[0])))
        if row is None:
            return None
        codes = np.array(row_states([row], stance.normals, stance.mu, 5, 7 + 3 * k)[0], np.int8)
        return np.array(row[3:5]), np.array(row[5 : 5 + 3 * k]).reshape(k, 3), codes

    return answer


def _query(solver: SupportSolver, theta: float) -> tuple[SupportStatus, list[float] | None, FloatArray | None]:
    """One support query at angle ``theta``, retried at two slightly rotated angles if Clarabel fails."""
    for nudge in (0.0, 1e-7, -1e-7):
        status, row, ray = solver.solve_angle(theta + nudge)
        if status is not SupportStatus.FAILED:
            return status, row, ray
    raise SolverFailure(
        f"Clarabel failed on the support query at angle {theta:.9g} rad after retries; the stance may be "
        "badly conditioned (check for near-duplicate contacts or extreme mu)"
    )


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
    missed = False
    if any(s is SupportStatus.UNBOUNDED for s, _, _ in first):
        c = stance.centroid
        half = CLIP_DIAMETERS * stance.diameter
        # The first pass's support points lie in R~: the box reaches twice as far as the farthest, so
        # that a region lying wholly away from the contacts (walls of low friction hold the body only
        # far off to one side) is clipped, not missed. Without such a point, the box grows tenfold
        # until it meets R~, a few times.
        seen = [max(abs(row[3] - c[0]), abs(row[4] - c[1])) for s, row, _ in first if row is not None]
        half = max(half, 2 * max(seen, default=0.0))
        for grow in range(BOX_GROWTH + 1):
            spent += solver.solves
            solver = SupportSolver(stance, box=half)
            first = [_query(solver, t) for t in angles]
            missed = not any(s is SupportStatus.OPTIMAL for s, _, _ in first)
            if not missed or grow == BOX_GROWTH:
                break
            half *= 10
        box = (float(c[0] - half), float(c[1] - half), float(c[0] + half), float(c[1] + half))
    ring = SupportRing(stance, noise, etol)
    ring.add(_optimal(first))
    cap = max_solves if directions is None else n0
    settle_left = SETTLE_ROUNDS
    hunt_left = HUNT_ROUNDS
    capped = False
    while directions is None and ring.order:
        if cancel is not None and cancel.is_set():
            raise Cancelled("the region computation was cancelled")
        todo = plan(ring, target)
        if settle_left + hunt_left > 0 and max(ring.gap) <= SETTLE_START * target:
            # Close to the bound: settle labels in the same rounds as the last refinements, and
            # once more after them, then hunt hidden faces; a round counts only when it asks something.
            hunting = settle_left == 0
            planned = set(np.round(todo, 9).tolist())
            ask = [t for t in settle(ring, tol, stance.diameter, hunting) if round(t, 9) not in planned]
            if hunting:
                hunt_left -= bool(ask)
            else:
                settle_left -= bool(ask)
            todo += ask
        if not todo:
            break
        left = cap - solver.solves - spent
        if len(todo) > left:  # the budget's last queries go to the widest gaps, then stop
            capped, todo = True, todo[: max(left, 0)]
            if not todo:
                break
        res = [_query(solver, t) for t in todo]
        if any(s is not SupportStatus.OPTIMAL for s, _, _ in res):  # boundedness was settled by the first pass
            bad = next(s for s, _, _ in res if s is not SupportStatus.OPTIMAL)
            raise SolverFailure(f"a support query returned {bad.value} during refinement")
        ring.add(_optimal(res))
        if capped:
            break
    out = region("unbounded" if box is not None else "bounded", clip_box=box,
                 recession_directions=_dedupe_rays(rays))
    if missed:
        assert box is not None
        out.warnings.append(
            f"R~ is unbounded and does not meet the clip box of half-width {(box[2] - box[0]) / 2:.3g} m round the "
            "contacts' centroid: no polygon; the recession directions say where it extends")
    fine = tol < PRECISE_BELOW * scale  # where a face's model from a default answer is off by tolerances
    # above it, only where a face's junction from its default answers is uncertain by a tolerance
    out.ring, gaps, outer = certified_ring(stance, ring, box, _precise(solver, stance), SLIP_LENGTH * tol,
                                           None if fine else SPREAD * tol, shortest=tol)
    out.extras["solves"] = solver.solves + spent
    limit = f"the cap of {cap} support queries" if capped else f"{n0} uniform directions" if directions else ""
    finish(out, gaps, outer, 3 * noise, noise, limit)
    if box is None:
        mark_degenerate(out)  # no interior at this tolerance: the point or the segment, not a sliver
    out.seconds = time.perf_counter() - t0
    return out


def _optimal(res: list[tuple[SupportStatus, list[float] | None, FloatArray | None]]) -> list[list[float]]:
    return [row for s, row, _ in res if s is SupportStatus.OPTIMAL and row is not None]


def _dedupe_rays(rays: list[FloatArray]) -> list[FloatArray]:
    out: list[FloatArray] = []
    for r in sorted(rays, key=lambda v: math.atan2(v[1], v[0]) % _TWO_PI):
        a = math.atan2(r[1], r[0])
        if not out or abs(((a - math.atan2(out[-1][1], out[-1][0]) + math.pi) % _TWO_PI) - math.pi) > 1e-6:
            out.append(r)
    return out
