r"""Two certified regions compared: Hausdorff distance by support functions, labels along the boundary.

For convex sets the Hausdorff distance is :math:`\max_{\|d\|=1} |h_A(d) - h_B(d)|`
(:func:`solver.polygon.hausdorff`, exact for polygons, no clipping). If both methods are right,
each polygon is within its own certified bound of the same region, so

.. math:: d_H(P_{socp}, P_{analytic}) \le b_{socp} + b_{analytic} + \text{slack},

with a numerical slack of :data:`SLACK` stance scales. Labels are compared along the boundary,
not by direction (a straight piece is a single direction): each typed piece of one method is
sampled away from its ends and the other method's label is read at the nearest boundary point,
both ways; corners (within :func:`margin` of a piece's end) are not judged, nor are faces whose
sticking contact stays as close to sliding as the state rule resolves (:data:`RESOLVED`).

Both boundaries are laid out as one polyline and all samples of both methods are projected in one
pass (:func:`solver.nearest.nearest_on_boundaries`, exact for every sample near enough to be
judged): some 150 array operations in all and none per sample or segment, each about 10 k instructions
whatever its size, so the comparison costs a small part of a region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import accumulate
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.boundary_pieces import BoundaryPiece
from solver.certified import CertifiedRegion
from solver.nearest import ComplexArray, nearest_on_boundaries
from solver.polygon import support_difference
from solver.util import round12, round_fixed

__all__ = ["Crosscheck", "crosscheck", "SLACK"]

FloatArray = NDArray[np.float64]
#: Numerical slack of the comparison, in stance scales (both methods' rounding, not their bounds).
SLACK = 5e-9
#: Label samples per boundary piece, at most.
MAX_SAMPLES = 16
#: A type-2 piece whose sticking contact's force stays within this fraction of itself of sliding all
#: along (:attr:`~solver.boundary_pieces.BoundaryPiece.margin`) has a label at the resolution of the
#: state rule, and is not judged. Sliding is read to :data:`~solver.contact_state.SLIDE_TOL` (1e-4)
#: of the force, or where the cone's multiplier exceeds the margin: on such a face the SOCP's
#: default answers land inside it (their direction a few 1e-6 rad off its normal, its objective flat
#: to the solver's accuracy) with a margin of a few 1e-4 and a multiplier as large, the face's
#: end's, so both labels describe its forces. Such faces took 15 of the 37 disagreements on 80 000
#: random tame stances at the default tolerance (faces 11-180 tolerances long, margins 2e-5 to
#: 7.5e-4) and are about 0.5% of the two methods' faces there, few of their length.
RESOLVED = 1e-3


@dataclass(frozen=True)
class Crosscheck:
    r"""The comparison of the SOCP and the analytic region.

    Attributes
    ----------
    status
        ``compared`` or ``not_applicable`` (with ``reason``).
    hausdorff, direction
        :math:`\max_d |h_{socp}(d) - h_{analytic}(d)|` (m) and the direction where it is reached.
    allowed
        The two certified bounds plus the slack (m): ``agree`` needs ``hausdorff <= allowed``.
    analytic_excess
        :math:`\max_d (h_{analytic} - h_{socp})` (m): how far the analytic polygon reaches
        outside the SOCP one (for *k* > 3 the triplet hull must stay inside).
    area_relative_difference
        :math:`|A_{socp} - A_{analytic}| / A_{socp}`; 0 when both areas are 0, undefined (null in
        JSON) when only the SOCP's is.
    labels_agree, label_mismatches, labels_compared
        Whether the boundary types agree where both are known, the first disagreements, and the
        number of points compared.
    unresolved_faces
        Type-2 pieces of either method not judged, their label at the state rule's resolution
        (:data:`RESOLVED`).
    """

    status: str
    agree: bool
    reason: str = ""
    socp_status: str = ""
    analytic_status: str = ""
    hausdorff: float = math.nan
    direction: FloatArray = field(default_factory=lambda: np.zeros(2))
    allowed: float = math.nan
    analytic_excess: float = math.nan
    area_relative_difference: float = math.nan
    labels_agree: bool = True
    label_mismatches: list[dict[str, Any]] = field(default_factory=list)
    labels_compared: int = 0
    unresolved_faces: int = 0
    inner_bound_only: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The ``crosscheck`` block of a region's JSON."""
        if self.status == "not_applicable":
            return {"status": self.status, "reason": self.reason}
        out: dict[str, Any] = {"status": self.status, "socp_status": self.socp_status,
                               "analytic_status": self.analytic_status, "agree": self.agree}
        if math.isfinite(self.hausdorff):
            out.update(
                hausdorff=round12(self.hausdorff),
                direction=round_fixed(self.direction),
                allowed=_number(self.allowed),
                analytic_excess=round12(self.analytic_excess),
                area_relative_difference=_number(self.area_relative_difference),
                labels_agree=self.labels_agree,
                labels_compared=self.labels_compared,
                label_mismatches=self.label_mismatches,
                unresolved_faces=self.unresolved_faces,
            )
        if self.inner_bound_only:
            out["inner_bound_only"] = True
        return out


def _number(v: float) -> float | None:
    """A JSON number, or ``None`` (null) where it is undefined or infinite.

    The area's relative difference has no value when the SOCP region has no area (a degenerate
    point or segment) and the analytic one has some; a bound that is not finite makes ``allowed``
    infinite. JSON has no infinity: null says "no number" in both cases.
    """
    return round12(v) if math.isfinite(v) else None


#: Labels are resolved no better than this (stance scales) near a junction: a contact state is read to
#: :data:`solver.certified.SLIDE_TOL` of the force, and near a smooth type-2/type-3 junction a rolling
#: force stays that close to sliding over a stretch of boundary.
LABEL_RESOLUTION = 3e-4


def margin(a: CertifiedRegion, b: CertifiedRegion) -> float:
    """How far from a piece's ends labels are not judged (m): the junctions are known that well."""
    return max(3.0 * max(a.tolerance, a.hausdorff_bound + b.hausdorff_bound), LABEL_RESOLUTION * a.scale)


@dataclass(frozen=True)
class _Layout:
    """Both regions' boundaries as one polyline: segments, their piece, arc lengths along the whole.

    Pieces of the analytic region come first, then the SOCP one's; ``first`` bounds each region's
    segments, so one pass samples both and projects every sample on the other region.
    """

    starts: ComplexArray  # points as x + iy
    ends: ComplexArray
    cum: FloatArray  # arc length at each segment's start, along the whole polyline
    seg: FloatArray  # each segment's length
    piece: NDArray[np.intp]
    piece_start: FloatArray  # arc length at each piece's start
    piece_len: FloatArray
    types: NDArray[np.int8]  # each piece's type, 0 when untyped or clip
    region: NDArray[np.intp]  # each piece's region, 0 analytic, 1 SOCP
    first: NDArray[np.intp]  # segments of region r: first[r] to first[r + 1] - 1
    facing: NDArray[np.intp]  # the region each piece's samples are read on, 1 - region
    delta: ComplexArray  # ends - starts
    piece_bounds: list[float]  # arc length at each piece's start, and at the end, as Python floats
    type_list: list[int]  # types as Python ints


def _layout(regions: tuple[CertifiedRegion, CertifiedRegion]) -> _Layout:
    runs = [[p for p in r.boundary if len(p.points) >= 2] for r in regions]  # a piece is a run of segments
    pieces = runs[0] + runs[1]
    if not pieces:
        z = np.zeros(0)
        e = np.zeros(0, np.intp)
        c = np.zeros(0, np.complex128)
        return _Layout(c, c, z, z, e, z, z, np.zeros(0, np.int8), e, np.zeros(3, np.intp), e, c, [0.0], [])
    n_seg = [len(p.points) - 1 for p in pieces]
    bounds = list(accumulate(n_seg, initial=0))  # each piece's first segment, and the end
    pts = np.concatenate([p.points for p in pieces], dtype=np.float64).view(np.complex128)[:, 0]
    piece = np.arange(len(pieces), dtype=np.intp).repeat(n_seg)
    at = np.arange(len(piece)) + piece  # segment j of piece q starts at point j + q: one extra point a piece
    starts, ends = pts[at], pts[1:][at]
    delta = ends - starts
    seg = np.abs(delta)
    cs = np.zeros(len(seg) + 1)
    seg.cumsum(out=cs[1:])
    at_bounds = cs[bounds]
    n_first = len(runs[0])
    first = np.array([0, bounds[n_first], bounds[-1]], np.intp)
    type_list = [p.type if p.type in (1, 2, 3) and not _unresolved(p) else 0 for p in pieces]
    n_second = len(pieces) - n_first
    region = np.array([0] * n_first + [1] * n_second, np.intp)
    return _Layout(starts, ends, cs[:-1], seg, piece, at_bounds[:-1], at_bounds[1:] - at_bounds[:-1],
                   np.array(type_list, np.int8), region, first, np.array([1] * n_first + [0] * n_second, np.intp),
                   delta, at_bounds.tolist(), type_list)


def _unresolved(piece: BoundaryPiece) -> bool:
    """Whether a piece is a face whose label is at the state rule's resolution (:data:`RESOLVED`): not judged."""
    return piece.type == 2 and piece.margin < RESOLVED


#: Sample slots of a piece (its first ``n`` are used).
_SLOTS = np.arange(MAX_SAMPLES)


def _samples(lay: _Layout, m: float, step: float) -> tuple[ComplexArray, NDArray[np.intp]]:
    """Points along every typed piece, from ``m`` after its start to ``m`` before its end, and their piece."""
    # A few pieces: their counts and spacings in Python floats (the same IEEE operations as in numpy)
    which, start, spacing, count = [], [], [], []
    b = lay.piece_bounds
    for q, typ in enumerate(lay.type_list):
        length = b[q + 1] - b[q]
        if typ > 0 and length > 2 * m:
            n = min(max(int(length / step), 2), MAX_SAMPLES)
            which.append(q)
            start.append(b[q] + m)
            spacing.append((length - 2 * m) / (n - 1))  # evenly spaced over [start + m, end - m]
            count.append(n)
    # a row of slots a piece, cut to its count
    n_arr = np.array(count, np.intp)
    at = (np.array(start)[:, None] + np.array(spacing)[:, None] * _SLOTS)[_SLOTS < n_arr[:, None]]
    s = lay.cum[1:].searchsorted(at, side="right")  # cum[0] = 0 <= at: the segment where each sample lies
    t = (at - lay.cum[s]) / np.maximum(lay.seg[s], 1e-300)
    return lay.starts[s] + t * lay.delta[s], np.array(which, np.intp).repeat(n_arr)


_NAMES = ("analytic", "socp")


def _label_mismatches(lay: _Layout, m: float, step: float, reach: float, centre: complex) -> tuple[
        list[dict[str, Any]], int]:
    """Sample the typed pieces of each region and read the other's label at the nearest boundary point."""
    if lay.first[1] == 0 or lay.first[2] == lay.first[1]:  # a region without a boundary: nothing to read
        return [], 0
    pts, owner = _samples(lay, m, step)
    if len(pts) == 0:
        return [], 0
    typ, other_region = lay.types[owner], lay.facing[owner]
    seg, dist, t = nearest_on_boundaries(pts, other_region, lay.starts, lay.ends, lay.first, centre, reach)
    dst = lay.piece[seg]
    at = lay.cum[seg] + t - lay.piece_start[dst]
    other = lay.types[dst]
    # where a sample's foot may lie on each piece: [m, length - m] on a typed piece, nowhere on the others
    b = lay.piece_bounds
    hi = np.array([b[q + 1] - b[q] - m if typ > 0 else -math.inf for q, typ in enumerate(lay.type_list)])
    judged = (dist <= reach) & (at >= m) & (at <= hi[dst])
    bad = (judged & (other != typ)).nonzero()[0]
    out = []
    for r in (0, 1) if len(bad) else ():  # the first few of each method's
        for i in bad[other_region[bad] != r][:MAX_SAMPLES].tolist():
            out.append({"point": [round12(float(pts[i].real)), round12(float(pts[i].imag))], "method": _NAMES[r],
                        "type": int(typ[i]), "other": int(other[i])})
    return out, int(np.count_nonzero(judged))


def _area(poly: FloatArray) -> float:
    r"""Area of a polygon, :math:`\tfrac12 |\sum_i \mathrm{Im}(\bar w_i w_{i+1})|` with :math:`w_i = z_i - z_0`.

    One complex dot product (:func:`solver.polygon.area` takes five array operations); measured
    from a vertex, the terms do not cancel as they do far from the origin.
    """
    if len(poly) < 3:
        return 0.0
    z = np.ascontiguousarray(poly, dtype=np.float64).view(np.complex128)[1:, 0] - complex(*poly[0])
    return 0.5 * abs(float(np.vdot(z[:-1], z[1:]).imag))


def _statuses_agree(socp: CertifiedRegion, analytic: CertifiedRegion) -> bool:
    r"""Whether two compared regions' statuses agree: the same, or one ``degenerate`` and the other ``bounded``.

    A method answers ``degenerate`` when its polygon is no wider than the tolerance; the two
    polygons differ by up to their bounds, so a region about as wide as the tolerance can fall on
    either side of it (random tame stances at 2e-2 to 5e-2 of the diameter: bounded polygons 1.01 to
    1.14 tolerances wide against the other's segment). The Hausdorff test then decides: a convex
    polygon of width *w* lies at least *w*/2 from any segment or point (its two supporting lines
    across the segment's normal are *w* apart), so ``hausdorff <= allowed`` holds only where the
    bounded one is no wider than twice the allowed distance, as thin as the bounds let both be right.
    """
    return socp.status == analytic.status or {socp.status, analytic.status} == {"bounded", "degenerate"}


def crosscheck(socp: CertifiedRegion, analytic: CertifiedRegion, slack: float | None = None) -> Crosscheck:
    r"""Compare the SOCP region with the analytic one; never raises on two valid regions.

    Parameters
    ----------
    socp, analytic
        The two methods' certified regions.
    slack
        Numerical allowance (m) beyond the two bounds; default :data:`SLACK` stance scales.

    Returns
    -------
    Crosscheck
        ``agree`` holds when the regions have the same status (or one is ``degenerate`` and the
        other ``bounded``: :func:`_statuses_agree`) and, when they have a polygon, the Hausdorff
        distance is within the two bounds plus the slack and the labels agree.

    Examples
    --------
    >>> from solver import Stance
    >>> from solver.analytic import analytic_region
    >>> from solver.refine import support_region
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> c = crosscheck(support_region(st), analytic_region(st))
    >>> c.agree, c.hausdorff < 1e-7, c.labels_compared > 0
    (True, True, True)
    """
    if analytic.status == "not_applicable":
        return Crosscheck("not_applicable", False, reason=analytic.reason)
    common: dict[str, Any] = dict(socp_status=socp.status, analytic_status=analytic.status,
                                  inner_bound_only=bool(analytic.extras.get("inner_bound_only", False)))
    if socp.status not in ("bounded", "degenerate") or analytic.status not in ("bounded", "degenerate"):
        return Crosscheck("compared", socp.status == analytic.status, **common)
    hi, u_hi, lo, u_lo = support_difference(socp.polygon, analytic.polygon)
    haus, u = (hi, u_hi) if hi >= -lo else (-lo, u_lo)
    if slack is None:
        slack = SLACK * socp.scale
    allowed = socp.hausdorff_bound + analytic.hausdorff_bound + slack
    a_s, a_a = _area(socp.polygon), _area(analytic.polygon)
    area_rel = abs(a_s - a_a) / a_s if a_s > 0 else (0.0 if a_a == 0 else math.inf)
    m = margin(socp, analytic)
    poly = socp.polygon
    scale = max(*(poly.max(axis=0) - poly.min(axis=0)).tolist(), socp.scale * 1e-12)
    step = max(scale / 60, socp.tolerance)  # a few samples a piece find a wrong label; more cost time
    reach = haus + allowed + 3 * socp.tolerance
    centre = complex(*(poly.sum(axis=0) / len(poly)).tolist())
    bad, compared = _label_mismatches(_layout((analytic, socp)), m, step, reach, centre)
    agree = haus <= allowed and not bad and _statuses_agree(socp, analytic)
    unresolved = sum(_unresolved(p) for r in (analytic, socp) for p in r.boundary)
    return Crosscheck("compared", bool(agree), hausdorff=haus, direction=u, allowed=allowed,
                      analytic_excess=-lo, area_relative_difference=area_rel, labels_agree=not bad,
                      label_mismatches=bad[:20], labels_compared=compared, unresolved_faces=unresolved, **common)
