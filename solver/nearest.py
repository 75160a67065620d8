r"""Nearest boundary points: vectorised point-to-segment projection for the cross-check's labels.

A boundary is a run of segments ``starts[j] -> ends[j]``; for every query point the nearest
segment, the distance and the arc length along that segment are found in whole-array numpy
(:func:`nearest_on_segments`), with a k-d tree or an angular window when the segments are many
(:func:`nearest_on_boundaries`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["ComplexArray", "nearest_on_boundaries", "nearest_on_segments"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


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
    inv = np.divide(1.0, ze, out=np.zeros(ze.shape, np.complex128), where=ze != 0)  # conj(e) / |e|^2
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
    widest angle any point needs, widened by 1e-9 for rounding). A segment may turn back by up to
    :data:`_BACK` (solver noise where several support points sit at one corner): the search then
    runs on the starts' running maximum, every window widened by the most a segment's angles lie
    behind it, which keeps every segment the angle meets in the run. When a boundary does not wind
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
    if n == 0:
        return np.zeros(0, np.intp), np.zeros(0), np.zeros(0)
    two_pi = 2 * math.pi
    ze = zb - za
    # one arctan2 for the segment starts, the points and each segment's turn round the centre
    z = np.concatenate((za, zp, zb * za.conj()))
    ang = np.arctan2(z.imag, z.real)
    owner = np.arange(len(count)).repeat(count)
    ref = ang[first[:-1]]  # each boundary's angles are measured from its first start
    a0 = ang[:n_seg] - ref[owner]
    a0 %= two_pi
    turn = ang[n_seg + n :]  # counter-clockwise, under half a turn, when the boundary winds
    m = count[which]
    base = first[which]
    rho = float(np.abs(zp).min())
    if rho > 2 * reach:  # (false for a nan reach)
        a1 = a0 + turn
        nxt = np.concatenate((a0[1:], a0[:1]))
        nxt[first[1:] - 1] = two_pi
        if turn.min() > -_BACK and turn.max() < math.pi - 1e-9 and (a1 <= nxt + 1e-12).all() and za.all():
            # A segment that turns back a little (solver noise at a corner) leaves the starts out of
            # order there: search their running maximum instead, with every window widened by the
            # most any segment lies behind it. Boundary r's angles are shifted by 8 pi r, so one
            # running maximum and one sorted search serve all boundaries.
            off = (4 * two_pi) * owner
            env = a0 + off
            np.maximum.accumulate(env, out=env)
            behind = float((env - (np.minimum(a0, a1) + off)).max(initial=0.0))
            half = math.asin(reach / rho) + behind + 1e-9  # the widest angle any point needs, and a margin for rounding
            q = (ang[n_seg : n_seg + n] - ref[which]) + np.array([[-half], [half]])
            q %= two_pi
            q += (4 * two_pi) * which
            k = env.searchsorted(q, side="right")
            # k[0] - base - 1: the segment where each point's angle starts, in [0, m); a window wraps
            # round when k[1] < k[0]
            w = int(((k[1] - k[0]) % m).max()) + 1  # segments in the widest window
            if w < count.min():  # one wrap at most
                cand = ((k[0] - base)[:, None] + np.arange(-1, w - 1)) % m[:, None] + base[:, None]
                return _nearest_complex(zp, cand, za, ze)
    w = int(count.max())  # every segment of the boundary, repeated round to the longest boundary
    if n * w > _DENSE_LIMIT:
        return _nearest_each(zp, which, za, ze, first)
    return _nearest_complex(zp, np.arange(w) % m[:, None] + base[:, None], za, ze)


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
#: How far a segment may turn back round the centre (radians) and the sector search still apply.
_BACK = 1e-3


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
