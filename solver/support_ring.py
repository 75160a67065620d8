"""The support results of the adaptive loop so far, in direction order, and the state of each edge.

:class:`SupportRing` keeps what the next round of :mod:`solver.refine` needs of every edge (its
gap, chord normal, exactness, end states) and recomputes only the edges a round changes;
:func:`boundary_ring` turns it into the labelled :class:`~solver.certified.BoundaryRing`.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import NDArray

from solver.certified import CLIP, SLIDING, BoundaryRing, point_types, state_codes
from solver.junction import place_junctions
from solver.stance import Stance

__all__ = ["SupportRing", "boundary_ring", "chord_gaps"]

FloatArray = NDArray[np.float64]
_TWO_PI = 2 * math.pi


def chord_gaps(a: list[list[float]], b: list[list[float]], noise: float
               ) -> tuple[list[float], list[float], list[float], list[float]]:
    """:func:`~solver.certified.gaps_of` of the edges from rows ``a[i]`` to ``b[i]`` (``(dx, dy, h, px, py)``).

    Also each chord's normal angle in ``[0, 2 pi)``, its length, and where the two lines cross
    along it (the crossing's projection as a fraction of the chord from ``a``; nan where the
    lines are parallel or span half a turn). The same formula step by step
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
    >>> gaps, normals, lengths, _ = chord_gaps(rows, rows[1:] + rows[:1], 1e-7)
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
    along = [math.nan] * m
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
        along[i] = t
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
    return gaps, angles[:m], norms[:m], along


class SupportRing:
    """The support results so far, in direction order, with what the next round needs of each edge.

    Rows ``(dx, dy, h, px, py, *z, *w)`` (direction, support value and point (m), then the raw
    solution: forces in weights, the normalised COM, then the cone multipliers) are stored in
    the order they arrive (``a``, ``codes``); ``order`` lists them by direction angle. An edge is
    kept under the store index of its first point: it changes only when a point lands between its
    ends, so a round recomputes just the edges on either side of its new points, in plain floats
    (numpy's fixed cost per call on a few edges would cost as much as the solves).
    """

    def __init__(self, stance: Stance, noise: float, etol: float) -> None:
        self.stance, self.noise, self.etol = stance, noise, etol
        self.a = np.zeros((0, 5 + stance.k * 4 + 2))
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
        self.crossing: list[float] = []  # where the ends' lines cross along the chord, a fraction of it
        self.carry_next: list[bool] = []  # this point's line carries the next point
        self.carried_back: list[bool] = []  # the next point's line carries this one
        self.same: list[bool] = []
        self.curved: list[bool] = []  # both ends all-sliding, in the same states

    def add(self, rows: list[list[float]]) -> None:
        """Insert new rows in direction order and recompute the edges they touch."""
        if not rows:
            return
        st = self.stance
        new = np.array(rows)
        k = st.k
        codes = state_codes(new[:, 5 : 5 + 3 * k].reshape(len(new), k, 3), st.normals, st.mu, new[:, 7 + 3 * k :])
        base = len(self.rows)
        self.a, self.codes = np.concatenate((self.a, new)), np.concatenate((self.codes, codes))
        ang = (np.arctan2(new[:, 1], new[:, 0]) % _TWO_PI).tolist()
        self.rows += new[:, :5].tolist()
        self.ang += ang
        states = [tuple(c) for c in codes.tolist()]
        self.states += states
        self.sliding += [s.count(SLIDING) == st.k for s in states]
        pad = len(rows)
        for col in (self.gap, self.normal, self.span, self.length, self.crossing):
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
        gaps, normals, lengths, along = chord_gaps(a, b, self.noise)
        etol = self.etol
        for (s, t), p, q, gap, normal, length, u in zip(pairs, a, b, gaps, normals, lengths, along, strict=True):
            self.crossing[s] = u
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

    def face_sources(self) -> list[int]:
        """Per exact edge in direction order: the position of the face point that labels it, or -1.

        A face point at either end labels the edge. So does one a step further along the same
        face: when the edge's end and that face point share their states, the edge between them
        is exact and the edge's far end lies on the face point's line, all three points are on
        one straight piece (a curve holds no straight stretch), so the edge is that piece too.
        """
        order, n, rows, etol = self.order, len(self.order), self.rows, self.etol
        nxt, back, states = self.carry_next, self.carried_back, self.states
        face = self.faces()

        def on_line(f: int, y: int) -> bool:
            p, q = rows[f], rows[y]
            return p[2] - (p[0] * q[3] + p[1] * q[4]) <= etol

        out = []
        for i, s in enumerate(order):
            j, t = (i + 1) % n, order[(i + 1) % n]
            if not (nxt[s] or back[s]):
                out.append(-1)
            elif face[i] or face[j]:
                out.append(i if face[i] else j)
            else:
                h, r = (i - 1) % n, order[i - 1]
                k, u = (i + 2) % n, order[(i + 2) % n]
                if face[h] and (nxt[r] or back[r]) and states[r] == states[s] and on_line(r, t):
                    out.append(h)
                elif face[k] and (nxt[t] or back[t]) and states[t] == states[u] and on_line(u, s):
                    out.append(k)
                else:
                    out.append(-1)
        return out

    def types(self) -> list[int]:
        """The boundary type of every stored row (computed once per row, only when asked)."""
        if len(self.kinds) < len(self.rows):
            self.kinds += point_types(self.codes[len(self.kinds) :]).tolist()
        return self.kinds

    def arrays(self) -> tuple[FloatArray, NDArray[np.int8], NDArray[np.int8]]:
        """Rows, state codes and boundary types in direction order."""
        idx = np.array(self.order, dtype=np.intp)
        return self.a[idx], self.codes[idx], np.array(self.types(), np.int8)[idx]


def boundary_ring(stance: Stance, ring: SupportRing, clip_box: tuple[float, float, float, float] | None) -> BoundaryRing:
    """The certified ring of support results ``a`` (rows of :class:`SupportRing`), with edge labels.

    An exact edge takes the states of a face point (a support point whose line carries both
    its neighbours: the answer to a query along that face's normal); otherwise it is straight
    but unlabelled, since its ends are junctions that carry the states of the pieces beyond. A
    sampled edge takes the states of its two ends when they agree, else it is a transition
    (unlabelled). Where a curve meets a type-2 face smoothly, the junction is placed from the
    face's forces (:func:`~solver.junction.place_junctions`).
    """
    a, codes, types = ring.arrays()
    k, n = stance.k, len(a)
    j = np.arange(1, n + 1) % n
    exact = np.array([ring.carry_next[s] or ring.carried_back[s] for s in ring.order], bool)
    same = np.array([ring.same[s] for s in ring.order], bool)
    src = np.where(exact, np.array(ring.face_sources(), np.intp), np.where(same, np.arange(n), -1))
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
    forces = a[:, 5 : 5 + 3 * k].reshape(n, k, 3)
    arrays = place_junctions((a[:, 3:5].copy(), a[:, 0:2].copy(), a[:, 2].copy(), forces, codes, edge_type,
                              edge_states, exact), stance.normals, stance.mu, ring.etol, types)
    p, nrm, h, f, c, et, es, ex = arrays
    return BoundaryRing(p, nrm, h, f * stance.weight, c, et, es, ex)
