r"""Which analytic candidate rows a hull vertex carries: the rows at its point, and straight pieces' ends on its line.

A hull vertex carries the normals, forces and states of every candidate row at its point (within
:data:`~solver.analytic_hull.EPS`). A junction where a straight piece meets a curve is found twice,
by two closed forms: as the segment's end (type-1 ends, the interval of eq. (6)'s ray in the
rolling contact's cone) and as a curve point next to it (a root of the curve's parametrisation).
The two may lie some 1e-8 stance scales apart, and where the curve leaves the segment smoothly the
curve's point is collinear with the segment to rounding: the hull keeps whichever lies farther
along the line, and when that is the curve's point the segment's end carried no vertex. The hull
edge along the segment then had the segment's rows at one end only and was labelled as the curve
(a random tame stance at the default tolerance: an 11.5 mm type-2 face labelled type 3 over its
whole length, the curve's samples up to 1.7 um inside it). A vertex therefore also carries the end
rows of straight pieces within :data:`JOIN` of it whose line passes through it
(:func:`vertex_rows`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["JOIN", "near_pairs", "vertex_rows"]

FloatArray = NDArray[np.float64]
#: How far (stance scales) from a hull vertex on its line a straight piece's end still carries it: past
#: the two closed forms' disagreement at a junction (1e-8), short of any label's resolution (the
#: cross-check's is 3e-4). Along a curve of curvature up to 2e3 the line holds within 1e-9 that far.
JOIN = 1e-6


def _sweep(pts: FloatArray, verts: NDArray[np.intp], eps: float) -> tuple[
        NDArray[np.intp], NDArray[np.intp], FloatArray]:
    """Pairs (a, c) with ``|pts[verts[a]] - pts[c]| <= eps``, sorted by a then c, and their squared distances."""
    order = np.argsort(pts[:, 0], kind="stable")
    xs = pts[order, 0]
    vx = pts[verts, 0]
    lo = np.searchsorted(xs, vx - eps, "left")
    hi = np.searchsorted(xs, vx + eps, "right")
    cnt = hi - lo
    vi = np.repeat(np.arange(len(verts)), cnt)
    ci = order[np.repeat(lo - np.cumsum(cnt) + cnt, cnt) + np.arange(len(vi))]
    dx, dy = pts[verts[vi], 0] - pts[ci, 0], pts[verts[vi], 1] - pts[ci, 1]
    d2 = dx * dx + dy * dy
    ok = d2 <= eps * eps
    return vi[ok], ci[ok], d2[ok]


def near_pairs(pts: FloatArray, verts: NDArray[np.intp], eps: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs (a, c) with ``|pts[verts[a]] - pts[c]| <= eps``, sorted by a then c (no dense matrix)."""
    vi, ci, _ = _sweep(pts, verts, eps)
    return vi, ci


def vertex_rows(pts: FloatArray, normals: FloatArray, kind: NDArray[np.int_], verts: NDArray[np.intp],
                eps: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    r"""The rows each hull vertex carries: pairs (a, c), sorted by a then c.

    Row *c* at :math:`p` is carried by vertex :math:`v` = ``pts[verts[a]]`` when
    :math:`|v - p| \le` ``eps``, or when it is a straight piece's (kind 1 or 2), within
    :data:`JOIN` of the vertex, with normal :math:`n` and :math:`|n\cdot(v - p)| \le` ``eps``:
    the piece's line passes through the vertex, so an edge from it to a vertex that carries the
    piece's other end lies on the piece. Whether the piece's normal supports the hull at the
    vertex is checked as for any row (``hull_ring``). One sweep of :data:`JOIN` for both.
    """
    vi, ci, d2 = _sweep(pts, verts, JOIN)
    at = d2 <= eps * eps
    if not at.all():
        far = np.flatnonzero(~at)
        v, c = verts[vi[far]], ci[far]
        k = kind[c]
        at[far] = ((k == 1) | (k == 2)) & (np.abs(((pts[v] - pts[c]) * normals[c]).sum(axis=1)) <= eps)
    return vi[at], ci[at]
