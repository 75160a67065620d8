"""A ring of boundary points as a convex polygon: the stack walk that keeps its corners.

Both methods' support points, in direction order, form a convex counter-clockwise ring up to
their numerical noise ``eps``; :func:`ring_polygon` drops the repeats and the points within
``eps`` of the segment between their neighbours, and the polygon it keeps lies within ``eps`` of
every point it drops (the bound adds ``eps`` for them).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from solver.polygon import canonical_polygon, start_lexicographic

__all__ = ["ring_polygon"]

FloatArray = NDArray[np.float64]

#: Rings this long (with the wrap-around) or longer try the whole-array path: shorter, the walk costs less
#: than the tests (about 12k instructions a point against 0.2-0.4 M for the tests).
_WHOLE = 64


def ring_polygon(points: FloatArray, eps: float) -> FloatArray:
    """The polygon of a convex CCW ring of points: repeats and collinear points dropped.

    Boundary points in direction order already form a convex CCW ring, so a stack walk that
    pops any point lying on the segment from its predecessor to its successor keeps exactly
    the corners. Fewer than three corners: :func:`canonical_polygon` (a point or a segment).

    The walk is sequential (a chain of dropped points is judged from the last corner kept), but a
    point equal to the one before it (bit for bit) changes no state of it, and once those are gone
    on most long rings of the analytic method no two points in a row are dropped: :func:`_one_lap`
    decides those with whole-array tests, the walk runs on short rings and the others.

    Examples
    --------
    >>> ring_polygon(np.array([[0, 0], [1, 0], [2, 0], [2, 2], [2, 2], [0, 2.0]]), 1e-9).tolist()
    [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) < 3:
        return canonical_polygon(p) if len(p) else p
    e2 = eps * eps
    seq = np.concatenate((p, p[:2]))  # wrap round so the first points are judged against the last
    copies = 2
    ring = None
    if len(seq) >= _WHOLE and np.all(np.isfinite(p)):
        bits = seq.view(np.int64)
        keep = np.append(True, np.any(bits[1:] != bits[:-1], axis=1))
        seq, copies = seq[keep], int(keep[-2:].sum())
        ring = _one_lap(seq, eps)
    if ring is None:
        pts = seq.tolist()
        ring, slack = _walk(pts, eps)
        # The wrap-around's copies of the first two points judge the last ones; they are pushed last,
        # so they sit at the end of the stack. Drop them: a copy that was itself popped (the first
        # point lies between the last corner and the second point) leaves no copy to cut at below,
        # and the second point's copy would come back after the last corner, folding the ring.
        tail = pts[len(pts) - copies :]
        while ring and any(ring[-1] is c for c in tail):
            ring.pop()
            slack.pop()
        first = ring[0]  # keep one lap: up to a later corner that repeats the first
        for i in range(1, len(ring)):
            if (ring[i][0] - first[0]) ** 2 + (ring[i][1] - first[1]) ** 2 <= e2:
                ring, slack = ring[:i], slack[:i]
                break
    else:
        slack = [0.0] * len(ring)  # one lap of single drops: each within eps of its neighbours' segment
    # the walk's start is judged last, its drops carried as in the walk
    while len(ring) >= 3 and max(slack[0], slack[1]) + _drop(ring[-1], ring[0], ring[1], eps) <= eps:
        ring, slack = ring[1:], slack[1:]
    out = np.array(ring, dtype=np.float64)
    if len(out) < 3:
        return canonical_polygon(p)
    return start_lexicographic(out, eps)


def _drop(a: list[float], m: list[float], c: list[float], eps: float) -> float:
    """How far dropping ``m`` from between ``a`` and ``c`` moves it: ``inf`` where it may not be dropped.

    ``m`` may be dropped when it repeats ``a`` (within ``eps``; it moves by ``|m - a|`` at most) or
    lies within ``eps`` of the segment ``a c`` (its distance from it). :func:`_walk` writes the same
    tests out in its inner loop.
    """
    ex, ey, rx, ry = c[0] - a[0], c[1] - a[1], m[0] - a[0], m[1] - a[1]
    ee, rr = ex * ex + ey * ey, rx * rx + ry * ry
    if rr <= eps * eps:
        return math.sqrt(rr)
    if abs(ex * ry - ey * rx) <= eps * math.sqrt(ee) and 0 <= rx * ex + ry * ey <= ee:
        return abs(ex * ry - ey * rx) / math.sqrt(ee) if ee > 0 else math.sqrt(rr)
    return math.inf


def _walk(pts: list[list[float]], eps: float) -> tuple[list[list[float]], list[float]]:
    """The stack walk: each point pops the points before it that lie between it and the corner before them.

    Also how far each kept point's dropped points may lie from the polygon: a point ``m``
    dropped from between ``a`` and ``q`` at distance ``d`` carries the points dropped before it
    (within ``s_m`` of the segment ``a m``, or within ``c`` of ``m q`` for those ``q`` dropped
    already) to within ``max(s_m, c) + d`` of ``a q`` (a point of ``a m`` or ``m q`` lies within
    ``d`` of ``a q``), so a chain of drops is allowed only while that stays within ``eps``: the
    polygon then lies within ``eps`` of every point it drops, which the bound adds.
    """
    e2 = eps * eps
    stack: list[list[float]] = []
    slack: list[float] = []
    for q in pts:
        qx, qy = q
        carried = 0.0
        while len(stack) >= 2:  # _drop(stack[-2], stack[-1], q), written out (the walk's inner loop)
            (ax, ay), (mx, my) = stack[-2], stack[-1]
            ex, ey, rx, ry = qx - ax, qy - ay, mx - ax, my - ay
            ee = ex * ex + ey * ey
            rr = rx * rx + ry * ry
            if rr <= e2:  # a repeat of a
                d = math.sqrt(rr)
            elif abs(ex * ry - ey * rx) <= eps * math.sqrt(ee) and 0 <= rx * ex + ry * ey <= ee:
                d = abs(ex * ry - ey * rx) / math.sqrt(ee) if ee > 0 else math.sqrt(rr)  # q repeats a: m's distance
            else:
                break
            d += max(slack[-1], carried)  # m's drops, and those q has dropped already, move by d too
            if d > eps:  # the chain would carry earlier drops too far from the polygon
                break
            stack.pop()
            slack.pop()
            carried = d
        if stack and (stack[-1][0] - qx) ** 2 + (stack[-1][1] - qy) ** 2 <= e2:
            # q repeats the top: its drops, within ``carried`` of the segment to q, are within
            # ``carried + |q - top|`` of the top
            far = carried + math.hypot(stack[-1][0] - qx, stack[-1][1] - qy)
            if max(slack[-1], far) <= eps:
                slack[-1] = max(slack[-1], far)
                continue
        stack.append(q)
        slack.append(carried)
    return stack, slack


def _on(a: FloatArray, m: FloatArray, c: FloatArray, eps: float) -> NDArray[np.bool_]:
    """Whether :func:`_drop` of rows ``a[i], m[i], c[i]`` allows the drop: the same float operations, vectorised."""
    ex, ey = c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]
    rx, ry = m[:, 0] - a[:, 0], m[:, 1] - a[:, 1]
    ee = ex * ex + ey * ey
    along = rx * ex + ry * ey
    on = (np.abs(ex * ry - ey * rx) <= eps * np.sqrt(ee)) & (along >= 0) & (along <= ee)
    return np.asarray(on | (rx * rx + ry * ry <= eps * eps))


def _one_lap(seq: FloatArray, eps: float) -> list[list[float]] | None:
    """One lap of the walk's stack over ``seq``, decided with whole-array tests, or ``None``.

    Let *D* be the points between their neighbours and *R* the rest. When no two points of *D*
    are neighbours, the walk pops exactly *D* if no point of *D* pops the corner *a* before it on
    arrival (is not on the segment from the corner before *a*: it is pushed, or skipped as a
    repeat, and popped by the next point) and, in *R*, no point is between its neighbours and no
    two neighbours repeat: those are all the tests the walk makes. A run of *D* (judged from the
    corner before it) goes to the walk, as does a near tie: squared distances against
    ``eps**2`` (``**`` in the walk) must pass by a margin.
    """
    e2 = eps * eps
    t = np.flatnonzero(_on(seq[:-2], seq[1:-1], seq[2:], eps)) + 1
    if len(t) > 1 and np.any(t[1:] == t[:-1] + 1):
        return None  # a run: the walk judges it from the corner before it (cheaper than rounds of tests here)
    keep = np.ones(len(seq), bool)
    keep[t] = False
    r = seq[keep]
    d = np.diff(r, axis=0)
    if len(r) < 3 or np.any(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= e2 * 1.0001) \
            or np.any(_on(r[:-2], r[1:-1], r[2:], eps)):
        return None
    if len(t):
        j = (np.cumsum(keep) - 1)[t - 1]  # the corner before each dropped point, as an index of r
        j, dt = j[j >= 1], t[j >= 1]
        if np.any(_on(r[j - 1], seq[dt - 1], seq[dt], eps)):
            return None
    # One lap: up to the first later corner within eps of the first (the walk's copy of it).
    v = r[1:] - r[0]
    back = v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]
    close = np.flatnonzero(back <= e2 * 1.0001)
    if len(close) == 0 or back[close[0]] > e2 / 1.0001:
        return None
    out: list[list[float]] = r[:close[0] + 1].tolist()
    return out
