r"""Small convex-polygon geometry over numpy arrays: hulls, ring clean-up, widths, support functions, nearest points.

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
    "nearest_on_boundaries",
    "nearest_on_segments",
    "ring_polygon",
    "start_lexicographic",
    "support",
    "support_difference",
    "width",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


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

    The edge normals of both polygons, merged in angle order, cut the circle into intervals
    :math:`[\phi_k, \phi_{k+1})` on each of which both support functions are attained at one
    vertex, so :math:`h_A - h_B = w_k \cdot u(\phi) = |w_k| \cos(\phi - \psi_k)` with
    :math:`w_k = v_a - v_b`. Its extremes over the interval are at the interval's start (the
    difference is continuous, so the end is the next start) or at :math:`\phi = \psi_k`
    (:math:`+|w_k|`) or :math:`\psi_k + \pi` (:math:`-|w_k|`) when those lie inside.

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
    if len(pa) >= 3 and len(pb) >= 3:  # the usual case in one pass over both polygons' edges
        e = np.concatenate((pa[1:], pa[:1], pb[1:], pb[:1])) - np.concatenate((pa, pb))
        lo = np.arctan2(-e[:, 0], e[:, 1])
        lo %= two_pi
    else:
        lo = np.concatenate((_edge_normal_angles(pa), _edge_normal_angles(pb), [0.0])) % two_pi
    lo.sort()
    width = np.concatenate((lo[1:], lo[:1] + two_pi)) - lo
    mid = np.exp(1j * (lo + 0.5 * width))
    if len(pa) > 64 or len(pb) > 64:
        u = np.stack((mid.real, mid.imag), axis=1)
        ia, ib = _support_vertex(pa, u, np.angle(mid)), _support_vertex(pb, u, np.angle(mid))
    else:
        u = mid.view(np.float64).reshape(-1, 2)
        ia, ib = (u @ pa.T).argmax(axis=1), (u @ pb.T).argmax(axis=1)
    w = (pa[ia] - pb[ib]).view(np.complex128)[:, 0]
    at_lo = (w * np.exp(-1j * lo)).real
    psi = np.arctan2(w.imag, w.real)
    norm = np.abs(w)
    # +|w| at psi and -|w| at psi + pi, where they fall inside their interval
    off = psi - lo
    top = np.where(off % two_pi < width, norm, -math.inf)
    off += math.pi
    bottom = np.where(off % two_pi < width, -norm, math.inf)
    i, j, k, m = int(at_lo.argmax()), int(top.argmax()), int(at_lo.argmin()), int(bottom.argmin())
    hi_val, hi_phi = (float(top[j]), float(psi[j])) if top[j] > at_lo[i] else (float(at_lo[i]), float(lo[i]))
    lo_val, lo_phi = ((float(bottom[m]), float(psi[m]) + math.pi) if bottom[m] < at_lo[k]
                      else (float(at_lo[k]), float(lo[k])))
    return (hi_val, np.array([math.cos(hi_phi), math.sin(hi_phi)]),
            lo_val, np.array([math.cos(lo_phi), math.sin(lo_phi)]))


def _support_vertex(poly: FloatArray, u: FloatArray, angles: FloatArray) -> NDArray[np.intp]:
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
    cand = np.broadcast_to(np.arange(len(a)), (len(p), len(a)))
    return _nearest_complex(_complex(p), cand, _complex(a), _complex(e))


def _nearest_complex(zp: ComplexArray, cand: NDArray[np.intp], za: ComplexArray,
                     ze: ComplexArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    r"""The nearest to each point ``zp[i]`` of the segments ``za[c] -> za[c] + ze[c]``, ``c`` in ``cand[i]``.

    In complex numbers ``x + iy`` (one array operation a step for both coordinates) the foot of
    :math:`p` on a segment is at :math:`t = \mathrm{Re}((p - a) \bar e) / |e|^2`, clipped to [0, 1].
    Ties go to the first candidate.
    """
    inv = np.divide(1.0, ze, out=np.zeros_like(ze), where=ze != 0)  # conj(e) / |e|^2
    r = zp[:, None] - za[cand]
    t = (r * inv[cand]).real
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    dist = np.abs(r - t * ze[cand])
    flat = dist.argmin(axis=1) + np.arange(0, dist.size, max(dist.shape[1], 1))
    seg = cand.ravel()[flat]
    return seg, dist.ravel()[flat], t.ravel()[flat] * np.abs(ze[seg])


def _complex(p: FloatArray) -> ComplexArray:
    """Points ``(n, 2)`` as complex numbers ``x + iy`` (a view when ``p`` is contiguous)."""
    return np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 2).view(np.complex128)[:, 0]


def nearest_on_boundaries(points: ComplexArray, which: NDArray[np.intp], starts: ComplexArray, ends: ComplexArray,
                          first: NDArray[np.intp], centre: complex, reach: float) -> tuple[
        NDArray[np.intp], FloatArray, FloatArray]:
    r"""For each point, the nearest segment of its own closed boundary, exact within ``reach``.

    Points are complex numbers :math:`x + iy` (one array operation a step for both coordinates).
    Boundary *r* is the chain of segments ``starts[s] -> ends[s]``, ``s`` from ``first[r]`` to
    ``first[r + 1] - 1``, counter-clockwise round ``centre``; point *i* is projected on boundary
    ``which[i]`` (non-empty).

    A point :math:`p` within ``reach`` :math:`\rho` of a segment sees it from the centre
    :math:`c` inside the angle :math:`\angle(p - c) \pm \arcsin(\rho / |p - c|)`. A boundary that
    winds once round the centre, each segment turning counter-clockwise by less than half a turn
    and ending before the next one starts, meets that angle in one run of consecutive segments,
    found by a sorted search on the angles of the segment starts; only that run is measured (the
    widest angle any point needs, widened by 1e-9 for rounding). When a boundary does not wind
    so, a point lies within ``2 reach`` of the centre or a run would cover a whole boundary, every
    point is compared with every segment of its boundary.

    Returns
    -------
    tuple
        As :func:`nearest_on_segments`, with global segment indices. Where the nearest segment is
        within ``reach`` it is exact; otherwise the distance returned is also beyond ``reach``.

    Examples
    --------
    >>> sq = np.array([0, 1, 1 + 1j, 1j])
    >>> s, d, t = nearest_on_boundaries(np.array([0.5 - 0.01j, 1.02 + 0.5j]), np.array([0, 0]), sq,
    ...                                 np.roll(sq, -1), np.array([0, 4]), 0.5 + 0.5j, 0.1)
    >>> s.tolist(), np.round(d, 12).tolist(), np.round(t, 12).tolist()
    ([0, 1], [0.01, 0.02], [0.5, 0.5])
    """
    first = np.asarray(first, dtype=np.intp)
    which = np.asarray(which, dtype=np.intp)
    za, zb, zp = np.asarray(starts) - centre, np.asarray(ends) - centre, np.asarray(points) - centre
    n_seg, n, count = len(za), len(zp), first[1:] - first[:-1]
    two_pi = 2 * math.pi
    z = np.concatenate((za, zp))
    ang = np.arctan2(z.imag, z.real)
    owner = np.arange(len(count)).repeat(count)
    ref = ang[first[:-1]]  # each boundary's angles are measured from its first start
    a0 = ang[:n_seg] - ref[owner]
    a0 %= two_pi
    turn = zb * za.conj()  # how far each segment turns round the centre: counter-clockwise, under half a turn
    turn = np.arctan2(turn.imag, turn.real)
    nxt = np.concatenate((a0[1:], a0[:1]))
    nxt[first[1:] - 1] = two_pi
    winds = (turn >= 0.0) & (turn < math.pi - 1e-9) & (a0 + turn <= nxt + 1e-12) & (za != 0)
    star = np.bincount(owner, weights=~winds, minlength=len(count)) == 0
    m = count[which]
    base = first[which][:, None]
    rho = float(np.abs(zp).min(initial=math.inf))
    if rho > 2 * reach and star.all():  # (false for a nan reach)
        half = math.asin(reach / rho) + 1e-9  # the widest angle any point needs, and a margin for rounding
        phi = ang[n_seg:] - ref[which]
        q = np.concatenate((phi - half, phi + half))
        q %= two_pi
        shift = (4 * two_pi) * which  # boundary r's angles shifted by 8 pi r: one sorted array for all
        k = (a0 + (4 * two_pi) * owner).searchsorted(q + np.concatenate((shift, shift)), side="right")
        lo = k[:n] - base[:, 0] - 1  # the segment where each point's angle starts, in [0, m)
        width = k[n:] - k[:n]
        w = int(np.where(width < 0, width + m, width).max(initial=0)) + 1  # segments in the widest window
        if w < count.min():  # one wrap at most
            cand = lo[:, None] + np.arange(w)
            return _nearest_complex(zp, np.where(cand < m[:, None], cand, cand - m[:, None]) + base, za, zb - za)
    w = int(count.max())  # every segment of the boundary, repeated round to the longest boundary
    if n * w > _DENSE_LIMIT:
        return _nearest_each(zp, which, za, zb - za, first)
    return _nearest_complex(zp, np.arange(w) % m[:, None] + base, za, zb - za)


def _nearest_each(zp: ComplexArray, which: NDArray[np.intp], za: ComplexArray, ze: ComplexArray,
                  first: NDArray[np.intp]) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    """:func:`nearest_on_boundaries` the slow way: every point against all of its boundary."""
    seg, dist, t = np.zeros(len(zp), np.intp), np.zeros(len(zp)), np.zeros(len(zp))
    p, a, e = (np.stack((v.real, v.imag), axis=1) for v in (zp, za, ze))
    for r in range(len(first) - 1):
        rows = np.flatnonzero(which == r)
        if len(rows):
            lo, hi = first[r], first[r + 1]
            s, dist[rows], t[rows] = nearest_on_segments(p[rows], a[lo:hi], a[lo:hi] + e[lo:hi])
            seg[rows] = s + lo
    return seg, dist, t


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
