r"""Two certified regions compared: Hausdorff distance by support functions, labels along the boundary.

For convex sets the Hausdorff distance is :math:`\max_{\|d\|=1} |h_A(d) - h_B(d)|`
(:func:`solver.polygon.hausdorff`, exact for polygons, no clipping). If both methods are right,
each polygon is within its own certified bound of the same region, so

.. math:: d_H(P_{socp}, P_{analytic}) \le b_{socp} + b_{analytic} + \text{slack},

with a numerical slack of :data:`SLACK` stance scales. Labels are compared along the boundary,
not by direction (a straight piece is a single direction): each typed piece of one method is
sampled away from its ends and the other method's label is read at the nearest boundary point,
both ways; corners (within :func:`margin` of a piece's end) are not judged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.certified import CertifiedRegion
from solver.polygon import nearest_on_segments, support_difference
from solver.util import round12, round_fixed

__all__ = ["Crosscheck", "crosscheck", "SLACK"]

FloatArray = NDArray[np.float64]
#: Numerical slack of the comparison, in stance scales (both methods' rounding, not their bounds).
SLACK = 5e-9
#: Label samples per boundary piece, at most.
MAX_SAMPLES = 16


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
    labels_agree, label_mismatches, labels_compared
        Whether the boundary types agree where both are known, the first disagreements, and the
        number of points compared.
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
                allowed=round12(self.allowed),
                analytic_excess=round12(self.analytic_excess),
                area_relative_difference=round12(self.area_relative_difference),
                labels_agree=self.labels_agree,
                labels_compared=self.labels_compared,
                label_mismatches=self.label_mismatches,
            )
        if self.inner_bound_only:
            out["inner_bound_only"] = True
        return out


#: Labels are resolved no better than this (stance scales) near a junction: a contact state is read to
#: :data:`solver.certified.SLIDE_TOL` of the force, and near a smooth type-2/type-3 junction a rolling
#: force stays that close to sliding over a stretch of boundary.
LABEL_RESOLUTION = 3e-4


def margin(a: CertifiedRegion, b: CertifiedRegion) -> float:
    """How far from a piece's ends labels are not judged (m): the junctions are known that well."""
    return max(3.0 * max(a.tolerance, a.hausdorff_bound + b.hausdorff_bound), LABEL_RESOLUTION * a.scale)


@dataclass(frozen=True)
class _Layout:
    """A region's boundary as one polyline: segments, their piece, and arc lengths along the whole."""

    starts: FloatArray
    ends: FloatArray
    cum: FloatArray  # arc length at each segment's start, along the whole boundary
    seg: FloatArray  # each segment's length
    piece: NDArray[np.intp]
    piece_start: FloatArray  # arc length at each piece's start
    piece_len: FloatArray
    types: NDArray[np.int8]  # each piece's type, 0 when untyped or clip


def _layout(r: CertifiedRegion) -> _Layout:
    pieces = r.boundary
    pts = [p.points for p in pieces]
    starts = np.concatenate([q[:-1] for q in pts]) if pts else np.zeros((0, 2))
    ends = np.concatenate([q[1:] for q in pts]) if pts else np.zeros((0, 2))
    seg = np.hypot(*(ends - starts).T)
    counts = [len(q) - 1 for q in pts]
    piece = np.repeat(np.arange(len(pts), dtype=np.intp), counts)
    cum = np.concatenate(([0.0], np.cumsum(seg)[:-1])) if len(seg) else np.zeros(0)
    piece_len = np.asarray(np.bincount(piece, weights=seg, minlength=len(pts)), dtype=np.float64)
    piece_start = np.concatenate(([0.0], np.cumsum(piece_len)[:-1])) if len(pts) else np.zeros(0)
    types = np.array([p.type if p.type in (1, 2, 3) else 0 for p in pieces], np.int8)
    return _Layout(starts, ends, cum, seg, piece, piece_start, piece_len, types)


def _samples(lay: _Layout, m: float, step: float) -> tuple[FloatArray, NDArray[np.int8]]:
    """Points along every typed piece, from ``m`` after its start to ``m`` before its end, and their type."""
    ok = (lay.types > 0) & (lay.piece_len > 2 * m)
    if not np.any(ok):
        return np.zeros((0, 2)), np.zeros(0, np.int8)
    which = np.flatnonzero(ok)
    n = np.clip((lay.piece_len[which] / step).astype(int), 2, MAX_SAMPLES)
    owner = np.repeat(which, n)
    j = np.arange(len(owner)) - np.repeat(np.cumsum(n) - n, n)
    frac = j / np.repeat(n - 1, n)
    at = lay.piece_start[owner] + m + frac * (lay.piece_len[owner] - 2 * m)
    s = np.clip(np.searchsorted(lay.cum, at, side="right") - 1, 0, len(lay.cum) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(lay.seg[s] > 0, (at - lay.cum[s]) / lay.seg[s], 0.0)
    pts = lay.starts[s] + t[:, None] * (lay.ends[s] - lay.starts[s])
    return np.asarray(pts), lay.types[owner]


def _label_mismatches(src: _Layout, dst: _Layout, m: float, step: float, reach: float,
                      src_name: str) -> tuple[list[dict[str, Any]], int]:
    """Sample the typed pieces of ``src`` and read ``dst``'s label at the nearest boundary point."""
    pts, typ = _samples(src, m, step)
    if len(pts) == 0 or len(dst.starts) == 0:
        return [], 0
    seg, dist, t = nearest_on_segments(pts, dst.starts, dst.ends)
    owner = dst.piece[seg]
    at = dst.cum[seg] + t - dst.piece_start[owner]
    other = dst.types[owner]
    judged = (dist <= reach) & (at >= m) & (at <= dst.piece_len[owner] - m) & (other > 0)
    bad = np.flatnonzero(judged & (other != typ))
    out = [{"point": [round12(float(pts[i, 0])), round12(float(pts[i, 1]))], "method": src_name,
            "type": int(typ[i]), "other": int(other[i])} for i in bad[:MAX_SAMPLES].tolist()]
    return out, int(np.count_nonzero(judged))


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
        ``agree`` holds when the regions have the same status and, when bounded, the Hausdorff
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
    a_s, a_a = socp.area, analytic.area
    area_rel = abs(a_s - a_a) / a_s if a_s > 0 else (0.0 if a_a == 0 else math.inf)
    m = margin(socp, analytic)
    scale = max(float(np.max(np.ptp(socp.polygon, axis=0))), socp.scale * 1e-12)
    step = max(scale / 60, socp.tolerance)  # a few samples a piece find a wrong label; more cost time
    reach = haus + allowed + 3 * socp.tolerance
    ls, la = _layout(socp), _layout(analytic)
    bad1, n1 = _label_mismatches(la, ls, m, step, reach, "analytic")
    bad2, n2 = _label_mismatches(ls, la, m, step, reach, "socp")
    bad = bad1 + bad2
    agree = haus <= allowed and not bad and socp.status == analytic.status
    return Crosscheck("compared", bool(agree), hausdorff=haus, direction=u, allowed=allowed,
                      analytic_excess=-lo, area_relative_difference=area_rel, labels_agree=not bad,
                      label_mismatches=bad[:20], labels_compared=n1 + n2, **common)
