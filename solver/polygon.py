r"""Small convex-polygon geometry over numpy arrays: hulls, ring clean-up, widths, support functions.

A convex polygon is an ``(m, 2)`` array of vertices, counter-clockwise; a point (``m = 1``) and a
segment (``m = 2``) are polygons too. The support function of a compact convex set *A* is
:math:`h_A(d) = \max_{a \in A} d \cdot a`; for two such sets the Hausdorff distance is

.. math:: d_H(A, B) = \max_{\|d\| = 1} |h_A(d) - h_B(d)|,

which :func:`hausdorff` evaluates exactly for polygons (no clipping, no GEOS).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "area",
    "canonical_polygon",
    "hausdorff",
    "nearest_on_segments",
    "ring_polygon",
    "start_lexicographic",
    "support",
    "support_difference",
    "width",
]

FloatArray = NDArray[np.float64]


def start_lexicographic(p: FloatArray, eps: float) -> FloatArray:
    """Rotate a ring to start at its lexicographically smallest vertex (x ties within ``eps``)."""
    key_x = np.round(p[:, 0] / eps) if eps > 0 else p[:, 0]
    start = int(np.lexsort((p[:, 1], key_x))[0])
    return np.concatenate((p[start:], p[:start]))


def canonical_polygon(points: FloatArray) -> FloatArray:
    """Convex hull of points, counter-clockwise from the lexicographically smallest vertex.

    Degenerate inputs give the extreme points: one point, or a segment's two end points.

    Examples
    --------
    >>> canonical_polygon(np.array([[1.0, 1], [0, 0], [1, 0], [0, 1], [0.5, 0.5]])).tolist()
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if len(pts) >= 3:
        span = float(np.max(np.ptp(pts, axis=0)))
        try:
            hull = ConvexHull(pts)
            if hull.volume > 1e-14 * span**2:
                return start_lexicographic(pts[hull.vertices], 1e-12 * max(span, 1e-300))
        except QhullError:
            pass
    if len(pts) <= 1:
        return pts
    d = pts - pts.mean(axis=0)
    u = np.linalg.svd(d, full_matrices=False)[2][0]
    proj = d @ u
    ends = pts[[int(np.argmin(proj)), int(np.argmax(proj))]]
    return np.asarray(ends[np.lexsort((ends[:, 1], ends[:, 0]))])


def ring_polygon(points: FloatArray, eps: float) -> FloatArray:
    """The polygon of a convex CCW ring of points: repeats and collinear points dropped.

    Boundary points in direction order already form a convex CCW ring, so a stack walk that
    pops any point lying on the segment from its predecessor to its successor keeps exactly
    the corners. Fewer than three corners: :func:`canonical_polygon` (a point or a segment).

    Examples
    --------
    >>> ring_polygon(np.array([[0, 0], [1, 0], [2, 0], [2, 2], [2, 2], [0, 2.0]]), 1e-9).tolist()
    [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) < 3:
        return canonical_polygon(p) if len(p) else p
    pts = p.tolist()
    e2 = eps * eps

    def between(a: list[float], m: list[float], c: list[float]) -> bool:
        ex, ey = c[0] - a[0], c[1] - a[1]
        rx, ry = m[0] - a[0], m[1] - a[1]
        ee = ex * ex + ey * ey
        if rx * rx + ry * ry <= e2:  # a repeat of a
            return True
        along = rx * ex + ry * ey
        return abs(ex * ry - ey * rx) <= eps * math.sqrt(ee) and 0 <= along <= ee

    stack: list[list[float]] = []
    for q in pts + pts[:2]:  # wrap round so the first points are judged against the last
        while len(stack) >= 2 and between(stack[-2], stack[-1], q):
            stack.pop()
        if stack and (stack[-1][0] - q[0]) ** 2 + (stack[-1][1] - q[1]) ** 2 <= e2:
            continue
        stack.append(q)
    ring = stack
    first = ring[0]  # the wrap-around appended copies of the first corners: keep one lap
    for i in range(1, len(ring)):
        if (ring[i][0] - first[0]) ** 2 + (ring[i][1] - first[1]) ** 2 <= e2:
            ring = ring[:i]
            break
    while len(ring) >= 3 and between(ring[-1], ring[0], ring[1]):  # the walk's start is judged last
        ring = ring[1:]
    out = np.array(ring, dtype=np.float64)
    if len(out) < 3:
        return canonical_polygon(p)
    return start_lexicographic(out, eps)


def area(poly: FloatArray) -> float:
    """Area of a CCW polygon (0 for a point or a segment)."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(x @ np.concatenate((y[1:], y[:1])) - y @ np.concatenate((x[1:], x[:1]))))


def width(poly: FloatArray) -> float:
    """Minimum width of a convex polygon over its edge directions (0 for a point or segment)."""
    if len(poly) < 3:
        return 0.0
    e = np.concatenate((poly[1:], poly[:1])) - poly
    length = np.hypot(e[:, 0], e[:, 1])
    keep = length > 0
    e, length, base = e[keep], length[keep], poly[keep]
    rel = poly[None, :, :] - base[:, None, :]
    dist = np.abs(rel[:, :, 0] * e[:, None, 1] - rel[:, :, 1] * e[:, None, 0]) / length[:, None]
    return float(dist.max(axis=1).min())


def wider_than(poly: FloatArray, w: float) -> bool:
    """Whether a convex polygon's minimum :func:`width` exceeds ``w``, mostly without computing it.

    A convex polygon lies in a strip of its width, at most half its perimeter long, so
    ``area <= width * perimeter / 2``: twice the area over the perimeter above ``w`` settles it
    in O(n); only a thin polygon pays for the O(n^2) width.

    Examples
    --------
    >>> sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    >>> wider_than(sq, 0.99), wider_than(sq, 1.0), wider_than(sq[:2], 0.0)
    (True, False, False)
    """
    if len(poly) < 3:
        return False
    e = np.concatenate((poly[1:], poly[:1])) - poly
    perimeter = float(np.hypot(e[:, 0], e[:, 1]).sum())
    if 2 * area(poly) > w * perimeter:
        return True
    return width(poly) > w


def support(poly: FloatArray, directions: FloatArray) -> FloatArray:
    r"""Support function :math:`h(d) = \max_v d \cdot v` of a polygon for directions ``(n, 2)``.

    Examples
    --------
    >>> support(np.array([[0, 0], [2, 0], [0, 1.0]]), np.array([[1, 0], [0, 1], [-1, 0.0]])).tolist()
    [2.0, 1.0, 0.0]
    """
    return np.asarray(np.max(np.asarray(directions) @ np.asarray(poly).T, axis=1))


def _edge_normal_angles(poly: FloatArray) -> FloatArray:
    """Angles of the outward edge normals of a CCW polygon (both normals of a segment; none of a point)."""
    if len(poly) < 2:
        return np.zeros(0)
    e = np.concatenate((poly[1:], poly[:1])) - poly
    if len(poly) == 2:
        e = e[:1]
        ang = math.atan2(-e[0, 0], e[0, 1])
        return np.array([ang, ang + math.pi])
    return np.asarray(np.arctan2(-e[:, 0], e[:, 1]))


def support_difference(a: FloatArray, b: FloatArray) -> tuple[float, FloatArray, float, FloatArray]:
    r"""The largest and smallest :math:`h_A(d) - h_B(d)` over unit directions, exactly, with their directions.

    Between consecutive breakpoints (the edge normals of both polygons) each support function
    is attained at one vertex, so :math:`h_A - h_B = (v_a - v_b) \cdot u(\phi) =
    |v_a - v_b| \cos(\phi - \psi)`; its extremes over the interval are at an end or at
    :math:`\phi = \psi` or :math:`\psi + \pi` when those lie inside.

    Parameters
    ----------
    a, b
        Convex polygons ``(m, 2)``, counter-clockwise (points and segments allowed).

    Returns
    -------
    tuple
        ``(max, direction of the max, min, direction of the min)``.

    Examples
    --------
    >>> sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    >>> hi, _, lo, _ = support_difference(sq, sq * 0.5)
    >>> round(hi, 12), abs(round(lo, 12))
    (0.707106781187, 0.0)
    """
    pa, pb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    br = np.sort(np.concatenate((_edge_normal_angles(pa), _edge_normal_angles(pb), [0.0])) % (2 * math.pi))
    lo, hi = br, np.concatenate((br[1:], br[:1] + 2 * math.pi))
    mid = 0.5 * (lo + hi)
    dv = pa[_support_vertex(pa, mid)] - pb[_support_vertex(pb, mid)]
    psi = np.arctan2(dv[:, 1], dv[:, 0])
    cand = [lo, hi]
    for off in (0.0, math.pi):  # the extremes of the cosine, where they fall inside the interval
        c = lo + (psi + off - lo) % (2 * math.pi)
        cand.append(np.where(c < hi, c, lo))
    phis = np.stack(cand, axis=1)  # (intervals, 4)
    vals = dv[:, :1] * np.cos(phis) + dv[:, 1:] * np.sin(phis)
    top, bottom = np.unravel_index(int(np.argmax(vals)), vals.shape), np.unravel_index(int(np.argmin(vals)), vals.shape)
    p_top, p_bottom = float(phis[top]), float(phis[bottom])
    return (float(vals[top]), np.array([math.cos(p_top), math.sin(p_top)]),
            float(vals[bottom]), np.array([math.cos(p_bottom), math.sin(p_bottom)]))


def _support_vertex(poly: FloatArray, angles: FloatArray) -> NDArray[np.intp]:
    """Index of the vertex where each direction's support is attained (ties: any).

    A convex CCW polygon's vertex *i* supports the directions between the normals of the edges
    before and after it, so a sorted search finds it; small or irregular polygons are scanned.
    """
    if len(poly) > 64:
        e = np.concatenate((poly[1:], poly[:1])) - poly
        alpha = np.unwrap(np.arctan2(-e[:, 0], e[:, 1]))
        if np.all(np.diff(alpha) >= 0) and alpha[-1] - alpha[0] < 2 * math.pi:
            # vertex i + 1 supports (alpha_i, alpha_{i+1}); angles are taken above alpha_0
            a = alpha[0] + (angles - alpha[0]) % (2 * math.pi)
            return np.asarray(np.searchsorted(alpha, a) % len(poly))
    u = np.stack((np.cos(angles), np.sin(angles)), axis=1)
    return np.asarray(np.argmax(u @ poly.T, axis=1))


def hausdorff(a: FloatArray, b: FloatArray) -> tuple[float, FloatArray]:
    r"""Hausdorff distance of two convex polygons, :math:`\max_d |h_A(d) - h_B(d)|`, and its direction.

    Examples
    --------
    >>> sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    >>> round(hausdorff(sq, sq * 0.5)[0], 12)
    0.707106781187
    >>> hausdorff(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0]]))[0]
    5.0
    """
    hi, u_hi, lo, u_lo = support_difference(a, b)
    return (hi, u_hi) if hi >= -lo else (-lo, u_lo)


def nearest_on_segments(points: FloatArray, starts: FloatArray, ends: FloatArray) -> tuple[
        NDArray[np.intp], FloatArray, FloatArray]:
    """For each point, the nearest of the segments ``starts[s] -> ends[s]`` (vectorised).

    Returns
    -------
    tuple
        The segment index, the distance, and the parameter along it (0 at its start, its
        length at its end, in length units).

    Examples
    --------
    >>> s, d, t = nearest_on_segments(np.array([[0.5, 1.0]]), np.array([[0, 0], [0, 2.0]]), np.array([[1, 0], [1, 2.0]]))
    >>> s.tolist(), d.tolist(), t.tolist()
    ([0], [1.0], [0.5])
    """
    p = np.asarray(points, dtype=np.float64)
    a, e = np.asarray(starts, dtype=np.float64), np.asarray(ends, dtype=np.float64) - np.asarray(starts)
    if len(p) * len(a) > _DENSE_LIMIT:
        return _nearest_sparse(p, a, e)
    ee = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
    rel = p[:, None, :] - a[None, :, :]  # (points, segments, 2)
    t = np.clip(np.einsum("psj,sj->ps", rel, e) / ee, 0.0, 1.0)
    diff = rel - t[..., None] * e[None]
    dist2 = np.einsum("psj,psj->ps", diff, diff)
    seg = np.argmin(dist2, axis=1)
    rows = np.arange(len(p))
    return seg, np.sqrt(dist2[rows, seg]), t[rows, seg] * np.sqrt(ee[seg])


#: Above this many point-segment pairs the nearest segments are found through a k-d tree.
_DENSE_LIMIT = 200_000


def _nearest_sparse(p: FloatArray, a: FloatArray, e: FloatArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    """:func:`nearest_on_segments` for many segments: candidates from a k-d tree, then exact distances.

    Each point is compared with the 16 segments whose midpoints are nearest to it and with every
    segment longer than the median segment's 16-fold (a long segment's midpoint can be far from
    the nearest point on it); the nearest of those is exact where it is among them.
    """
    from scipy.spatial import cKDTree

    length = np.hypot(e[:, 0], e[:, 1])
    mids = a + 0.5 * e
    k = min(16, len(a))
    _, near = cKDTree(mids).query(p, k=k)
    near = np.asarray(near).reshape(len(p), k)
    long = np.flatnonzero(length > 16 * np.median(length))
    cand = np.concatenate([near, np.broadcast_to(long, (len(p), len(long)))], axis=1)
    ac, ec = a[cand], e[cand]  # (points, candidates, 2)
    ee = np.maximum((ec * ec).sum(axis=2), 1e-300)
    rel = p[:, None, :] - ac
    t = np.clip((rel * ec).sum(axis=2) / ee, 0.0, 1.0)
    diff = rel - t[..., None] * ec
    dist2 = (diff * diff).sum(axis=2)
    j = np.argmin(dist2, axis=1)
    rows = np.arange(len(p))
    seg = cand[rows, j]
    return seg, np.sqrt(dist2[rows, j]), t[rows, j] * np.sqrt(ee[rows, j])
