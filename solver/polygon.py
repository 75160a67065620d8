r"""Small convex-polygon geometry over numpy arrays: hulls, half-plane intersections, widths, support functions.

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
    "halfplane_polygon",
    "area",
    "canonical_polygon",
    "hausdorff",
    "narrowest_strip",
    "start_lexicographic",
    "support",
    "support_difference",
    "support_vertex",
    "width",
    "wider_than",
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


def halfplane_polygon(normals: FloatArray, values: FloatArray, inside: FloatArray) -> FloatArray:
    r"""The polygon :math:`\{x : n_i \cdot x \le h_i\}` (qhull), for ``inside`` strictly within it.

    The crossings of consecutive supporting lines are its vertices only where no line is
    redundant; a line that solver noise moves past its neighbours' crossing reverses its edge,
    and the ring of crossings folds. Counter-clockwise from the lexicographically smallest vertex.
    """
    from scipy.spatial import HalfspaceIntersection

    hs = np.column_stack((normals, -np.asarray(values, dtype=np.float64)))
    return canonical_polygon(HalfspaceIntersection(hs, np.asarray(inside, dtype=np.float64)).intersections)


def area(poly: FloatArray) -> float:
    """Area of a CCW polygon (0 for a point or a segment).

    The shoelace sum is taken from the first vertex: at absolute coordinates its terms cancel, and
    their rounding (about 1e-16 of the squared distance from the origin) would give a polygon a
    micrometre wide a kilometre away, or one of nanometres a metre away, an area of rounding.
    """
    if len(poly) < 3:
        return 0.0
    q = poly - poly[0]
    x, y = q[:, 0], q[:, 1]
    return float(0.5 * abs(x @ np.concatenate((y[1:], y[:1])) - y @ np.concatenate((x[1:], x[:1]))))


def width(poly: FloatArray) -> float:
    """Minimum width of a convex polygon over its edge directions (0 for a point or segment)."""
    if len(poly) < 3:
        return 0.0
    return narrowest_strip(poly)[0]


def narrowest_strip(poly: FloatArray) -> tuple[float, FloatArray, FloatArray]:
    """The narrowest strip along an edge of a convex CCW polygon (3 vertices or more): width, edge start, unit direction.

    The polygon lies to the left of the edge, within the width of its line.
    """
    e = np.concatenate((poly[1:], poly[:1])) - poly
    length = np.hypot(e[:, 0], e[:, 1])
    keep = length > 0
    e, length, base = e[keep], length[keep], poly[keep]
    rel = poly[None, :, :] - base[:, None, :]
    dist = np.abs(rel[:, :, 0] * e[:, None, 1] - rel[:, :, 1] * e[:, None, 0]) / length[:, None]
    far = dist.max(axis=1)
    j = int(far.argmin())
    return float(far[j]), base[j], e[j] / length[j]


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

    The edge normals of both polygons, merged in angle order, cut the circle into intervals
    :math:`[\phi_k, \phi_{k+1})` on each of which both support functions are attained at one
    vertex, so :math:`h_A - h_B = w_k \cdot u(\phi) = |w_k| \cos(\phi - \psi_k)` with
    :math:`w_k = v_a - v_b`. Its extremes over the interval are at the interval's start (the
    difference is continuous, so the end is the next start) or at :math:`\phi = \psi_k`
    (:math:`+|w_k|`) or :math:`\psi_k + \pi` (:math:`-|w_k|`) when those lie inside. The
    supporting vertices at each interval's middle direction come from one product with every
    vertex (up to :data:`_DENSE_VERTICES` in all), or from a sorted search on larger polygons.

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
    two_pi = 2 * math.pi
    both = np.concatenate((pa, pb))
    if len(pa) >= 3 and len(pb) >= 3:  # the usual case in one pass over both polygons' edges
        e = np.concatenate((pa[1:], pa[:1], pb[1:], pb[:1])) - both
        lo = np.arctan2(-e[:, 0], e[:, 1])
        lo %= two_pi
    else:
        lo = np.concatenate((_edge_normal_angles(pa), _edge_normal_angles(pb), [0.0])) % two_pi
    lo.sort()
    width = np.concatenate((lo[1:], lo[:1] + two_pi)) - lo
    n = len(lo)
    # each interval's middle direction and its start's conjugate, in one exp: exp(-i lo) = exp(i (-lo))
    rot = np.exp(1j * np.concatenate((lo + 0.5 * width, -lo)))
    mid = rot[:n]
    na = len(pa)
    if na + len(pb) > _DENSE_VERTICES:
        u = np.stack((mid.real, mid.imag), axis=1)
        ia, ib = support_vertex(pa, u, np.angle(mid)), support_vertex(pb, u, np.angle(mid))
    else:  # one product with both polygons' vertices
        h = mid.view(np.float64).reshape(-1, 2) @ both.T
        ia, ib = h[:, :na].argmax(axis=1), h[:, na:].argmax(axis=1)
    w = (pa[ia] - pb[ib]).view(np.complex128)[:, 0]
    at_lo = (w * rot[n:]).real
    psi = np.arctan2(w.imag, w.real)
    norm = np.abs(w)
    # +|w| at psi and -|w| at psi + pi, where they fall inside their interval
    off = (psi - lo) + _HALF_TURNS
    inside = off % two_pi < width
    top = np.where(inside[0], norm, -math.inf)
    bottom = np.where(inside[1], -norm, math.inf)
    i, j, k, m = int(at_lo.argmax()), int(top.argmax()), int(at_lo.argmin()), int(bottom.argmin())
    t_j, a_i, b_m, a_k = float(top[j]), float(at_lo[i]), float(bottom[m]), float(at_lo[k])
    hi_val, hi_phi = (t_j, float(psi[j])) if t_j > a_i else (a_i, float(lo[i]))
    lo_val, lo_phi = (b_m, float(psi[m]) + math.pi) if b_m < a_k else (a_k, float(lo[k]))
    return (hi_val, np.array([math.cos(hi_phi), math.sin(hi_phi)]),
            lo_val, np.array([math.cos(lo_phi), math.sin(lo_phi)]))


_HALF_TURNS = np.array([[0.0], [math.pi]])
#: Up to this many vertices in all, the supporting vertices come from one product with every vertex
#: (a few array operations); above it from a sorted search on each polygon's edge normals, whose
#: fixed cost (``np.unwrap``, a dozen array operations a polygon) a product of this size does not reach.
_DENSE_VERTICES = 256


def support_vertex(poly: FloatArray, u: FloatArray, angles: FloatArray) -> NDArray[np.intp]:
    """Index of the vertex where each direction (unit vectors ``u``, their ``angles``) is supported (ties: any).

    A convex CCW polygon's vertex *i* supports the directions between the normals of the edges
    before and after it, so a sorted search finds it; irregular polygons are scanned.
    """
    if len(poly) > 3:
        e = np.concatenate((poly[1:], poly[:1])) - poly
        alpha = np.unwrap(np.arctan2(-e[:, 0], e[:, 1]))
        if np.all(np.diff(alpha) >= 0) and alpha[-1] - alpha[0] < 2 * math.pi:
            # vertex i + 1 supports (alpha_i, alpha_{i+1}); angles are taken above alpha_0
            a = alpha[0] + (angles - alpha[0]) % (2 * math.pi)
            return np.asarray(np.searchsorted(alpha, a) % len(poly))
    return np.asarray((u @ poly.T).argmax(axis=1))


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
