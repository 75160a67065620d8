"""The support results of the adaptive loop so far, in direction order, and the state of each edge.

:class:`SupportRing` keeps what the next round of :mod:`solver.refine` needs of every edge (its
gap, chord normal, exactness, end states) and recomputes only the edges a round changes;
:func:`solver.labelled_ring.certified_ring` turns it into the labelled
:class:`~solver.certified.BoundaryRing`.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import NDArray

from solver.certified import LIFTED, SLIDING
from solver.contact_state import point_type, row_states
from solver.stance import Stance
from solver.support_problem import FRICTIONLESS_MU

__all__ = ["SupportRing", "chord_gaps"]

FloatArray = NDArray[np.float64]
_TWO_PI = 2 * math.pi
#: The squared tangential force (weights squared) below which :meth:`SupportRing.slip_turns` gives it no direction.
_SLIP_MIN = 1e-8
#: A contact's force (weights) at both ends of a chord below which, rising beyond them, it may lift
#: between them (:meth:`SupportRing.dips`).
FADE = 0.01
#: The turn (degrees) of a contact's slip direction across an all-sliding chord at which the chord
#: may hide a face where that contact sticks (:meth:`SupportRing.slip_turns`).
SLIP_TURN = 25.0
_SLIP_COS2 = math.cos(math.radians(SLIP_TURN)) ** 2


def chord_gaps(a: list[list[float]], b: list[list[float]], noise: float
               ) -> tuple[list[float], list[float], list[float], list[float], list[tuple[float, float] | None]]:
    """:func:`~solver.certified.gaps_of` of the edges from rows ``a[i]`` to ``b[i]`` (``(dx, dy, h, px, py, ...)``).

    Also each chord's normal angle in ``[0, 2 pi)``, its length, where the two lines cross
    along it (the crossing's projection as a fraction of the chord from ``a``; nan where the
    lines are parallel or span half a turn), and the edge's vertex of the outer polygon (the
    crossing, or ``b``'s point where :func:`~solver.certified.gaps_of` takes it; ``None`` for an
    edge of half a turn or more, which :func:`~solver.certified.certify` leaves out). The same
    formula step by step on plain floats, since numpy's fixed cost per call would outweigh the
    arithmetic of the few edges a round changes; the transcendental functions are numpy's, one
    call for all edges (its ``arctan2``, ``tan`` and ``hypot`` differ from :mod:`math` in the
    last bit), so the numbers are the same to the bit.

    Examples
    --------
    >>> from solver.certified import gaps_of
    >>> rng = np.random.default_rng(0)
    >>> p, d = rng.normal(size=(40, 2)), rng.normal(size=(40, 2))
    >>> d[5], p[7], d[9], d[11], p[13] = d[4], p[6], -d[8], d[10] * 1.0000000001, p[12] + 1e-9
    >>> d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    >>> h = np.einsum("ij,ij->i", d, p) + rng.uniform(0, 1e-6, 40)
    >>> rows = np.column_stack((d, h, p)).tolist()
    >>> gaps, normals, lengths, _, corners = chord_gaps(rows, rows[1:] + rows[:1], 1e-7)
    >>> e = np.roll(p, -1, axis=0) - p
    >>> want, outer, wide = gaps_of(p, d, h, 1e-7)
    >>> gaps == want.tolist(), normals == (np.arctan2(-e[:, 0], e[:, 1]) % _TWO_PI).tolist()
    (True, True)
    >>> lengths == np.hypot(e[:, 0], e[:, 1]).tolist(), [list(c) for c in corners if c] == outer[~wide].tolist()
    (True, True)
    """
    m = len(a)
    ex, ey, cross, dot, back = [0.0] * m, [0.0] * m, [0.0] * m, [0.0] * m, [0.0] * m
    gx, gy = [0.0] * m, [0.0] * m  # the point-to-crossing offsets
    raw: list[tuple[float, float, float] | None] = [None] * m  # the crossing and where it projects on the chord
    for i, (p, q) in enumerate(zip(a, b, strict=True)):
        px, py, qx, qy = p[3], p[4], q[3], q[4]
        ex_i, ey_i = qx - px, qy - py
        c = p[0] * q[1] - p[1] * q[0]
        ex[i], ey[i], cross[i], dot[i] = ex_i, ey_i, c, p[0] * q[0] + p[1] * q[1]
        back[i] = px - qx  # -ex, exactly
        if c != 0.0:
            ox = (p[2] * q[1] - q[2] * p[1]) / c
            oy = (p[0] * q[2] - q[0] * p[2]) / c
            rx, ry = ox - px, oy - py
            ee = ex_i * ex_i + ey_i * ey_i
            t = (rx * ex_i + ry * ey_i) / ee if ee > 0 else 0.0
            raw[i] = ox, oy, t
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t  # as np.clip, nan stays nan
            gx[i], gy[i] = rx - t * ex_i, ry - t * ey_i
        else:  # cannot happen strictly inside a span; numpy's division would give inf
            gx[i] = gy[i] = math.inf
    turn = np.arctan2(np.array(back + cross), np.array(ey + dot)) % _TWO_PI
    angles = turn.tolist()
    tans = np.tan(turn[m:] * 0.5).tolist()  # of the half spans (those outside the spans that need it unused)
    norms = np.hypot(np.array(ex + gx), np.array(ey + gy)).tolist()
    along = [math.nan] * m
    corners: list[tuple[float, float] | None] = []
    gaps = []
    for i, q in enumerate(b):
        span, ex_i, ey_i = angles[m + i], ex[i], ey[i]
        ee = ex_i * ex_i + ey_i * ey_i
        if span > _TWO_PI - 1e-12:  # the same direction, up to rounding
            span = angles[m + i] = 0.0
        if 1e-12 < span < math.pi - 1e-12:
            r = raw[i]
            if r is None:
                corners.append((q[3], q[4]))
            else:
                along[i] = r[2]
                corners.append((r[0], r[1]) if ee > 0 and math.isfinite(r[0]) and math.isfinite(r[1]) else (q[3], q[4]))
        else:  # parallel or half a turn: no crossing needed
            corners.append(None if span > 1e-12 and ee > 0.0 else (q[3], q[4]))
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
    return gaps, angles[:m], norms[:m], along, corners


class SupportRing:
    """The support results so far, in direction order, with what the next round needs of each edge.

    Rows ``(dx, dy, h, px, py, *z, *w)`` (direction, support value and point (m), then the raw
    solution: forces in weights, the normalised COM, then the cone multipliers) are stored as
    the lists :meth:`~solver.socp.SupportSolver.solve_angle` returns, in the order they arrive
    (``rows``); ``order`` lists them by direction angle. An edge is kept under the store index
    of its first point: it changes only when a point lands between its ends, so a round
    recomputes just the edges on either side of its new points, in plain floats (numpy's fixed
    cost per call on a few edges would cost as much as the solves). Arrays are made once, by
    :meth:`arrays`, for the final ring.
    """

    def __init__(self, stance: Stance, noise: float, etol: float) -> None:
        self.stance, self.noise, self.etol = stance, noise, etol
        # Contacts with friction: a frictionless one slides wherever it pushes, inside a piece too.
        self._rubbing = (stance.mu > FRICTIONLESS_MU).tolist()
        self._frames = [(5 + 3 * c, nx, ny, nz) for c, ((nx, ny, nz), r) in
                        enumerate(zip(stance.normals.tolist(), self._rubbing, strict=True)) if r]
        self._slip: dict[tuple[int, int], bool] = {}  # slip_turns by pair of store rows (rows never change)
        self.order: list[int] = []  # store indices by angle
        self.sorted_ang: list[float] = []  # their angles, for bisection
        # By store index: of the point,
        self.rows: list[list[float]] = []
        self.ang: list[float] = []
        self.states: list[tuple[int, ...]] = []
        self.sliding: list[bool] = []  # every contact sliding
        self._faint: dict[int, tuple[int, ...]] = {}  # by store row, once asked: contacts carrying under FADE weights
        self.kinds: list[int] = []  # boundary types
        # and of the edge from it to the next point.
        self.gap: list[float] = []
        self.normal: list[float] = []  # the chord's outward normal, nan unless strictly inside the span
        self.span: list[float] = []
        self.length: list[float] = []
        self.crossing: list[float] = []  # where the ends' lines cross along the chord, a fraction of it
        self.corner: list[tuple[float, float] | None] = []  # its outer polygon's vertex (:func:`chord_gaps`)
        self.carry_next: list[bool] = []  # this point's line carries the next point
        self.carried_back: list[bool] = []  # the next point's line carries this one
        self.same: list[bool] = []
        self.curved: list[bool] = []  # both ends all-sliding, in the same states

    def add(self, rows: list[list[float]]) -> None:
        """Insert new rows in direction order and recompute the edges they touch."""
        if not rows:
            return
        st = self.stance
        k = st.k
        states = row_states(rows, st.normals, st.mu, 5, 7 + 3 * k)
        ang = (np.arctan2(np.array([r[1] for r in rows]), np.array([r[0] for r in rows])) % _TWO_PI).tolist()
        base = len(self.rows)
        self.rows += rows
        self.ang += ang
        self.states += states
        self.sliding += [s.count(SLIDING) == k for s in states]
        self.kinds += [point_type(s) for s in states]
        pad = len(rows)
        for col in (self.gap, self.normal, self.span, self.length, self.crossing):
            col += [math.nan] * pad
        self.corner += [None] * pad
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
        self._edges([(order[i], order[(i + 1) % n]) for i in sorted(set(at).union([(i - 1) % n for i in at]))])

    def _edges(self, pairs: list[tuple[int, int]]) -> None:
        """The state of the edges from store row ``s`` to ``t`` for ``(s, t)`` in ``pairs``."""
        rows, ang, states, sliding = self.rows, self.ang, self.states, self.sliding
        a, b = [rows[s] for s, _ in pairs], [rows[t] for _, t in pairs]
        gaps, normals, lengths, along, corners = chord_gaps(a, b, self.noise)
        etol = self.etol
        crossing, nrm, span_of, length_of, gap_of, corner = (self.crossing, self.normal, self.span, self.length,
                                                             self.gap, self.corner)
        nxt, back, same_of, curved = self.carry_next, self.carried_back, self.same, self.curved
        for (s, t), p, q, gap, normal, length, u, c in zip(pairs, a, b, gaps, normals, lengths, along, corners,
                                                          strict=True):
            crossing[s], corner[s] = u, c
            a_s = ang[s]
            span = (ang[t] - a_s) % _TWO_PI
            off = (normal - a_s) % _TWO_PI
            nrm[s] = normal if length > 0 and 1e-9 < off < span - 1e-9 else math.nan
            span_of[s], length_of[s], gap_of[s] = span, length, gap
            nxt[s] = p[2] - (p[0] * q[3] + p[1] * q[4]) <= etol
            back[s] = q[2] - (q[0] * p[3] + q[1] * p[4]) <= etol
            same_of[s] = same = states[s] == states[t]
            curved[s] = same and sliding[s]

    def face(self, i: int) -> bool:
        """Whether the point at position ``i`` in direction order is a face point.

        Its line carries both its neighbours and its states are a straight type's (1 or 2); at a
        smooth junction a curve's end point also carries its neighbours, with type 3. So does a
        point where a tipping segment meets a curve or a type-2 face, with type 1 and both its
        forces sliding (inside a tipping segment at most one force slides, the two sliding are
        its end): not a face point either. At a tight tolerance the curve's points next to such
        a junction lie within the exactness tolerance of each other's lines, and that point
        labelled 0.3-0.7 mm of curve as a tipping segment (random stances at 3e-7 to 1e-6 of the
        stance diameter).
        """
        order = self.order
        s = order[i]
        return (self.carry_next[s] and self.carried_back[order[i - 1]] and self.kinds[s] in (1, 2)
                and not self.junction(s))

    def junction(self, s: int) -> bool:
        """Whether store row ``s`` has type 1 with both its forces sliding: an end of pieces, never inside one."""
        return self.kinds[s] == 1 and all(c == LIFTED or (c == SLIDING and r)
                                          for c, r in zip(self.states[s], self._rubbing, strict=True))

    def face_source(self, i: int) -> int:
        """For the edge at position ``i`` in direction order, if exact: the position of the face point that labels it, or -1.

        A face point at either end labels the edge. So does one a step further along the same
        face: when the edge's end and that face point share their states, the edge between them
        is exact and the edge's far end lies on the face point's line, all three points are on
        one straight piece (a curve holds no straight stretch), so the edge is that piece too.
        """
        order, n = self.order, len(self.order)
        nxt, back, states = self.carry_next, self.carried_back, self.states
        s, j = order[i], (i + 1) % n
        if not (nxt[s] or back[s]):
            return -1
        if self.face(i):
            return i
        if self.face(j):
            return j
        t, h, r = order[j], (i - 1) % n, order[i - 1]
        if self.face(h) and (nxt[r] or back[r]) and states[r] == states[s] and self._on_line(r, t):
            return h
        k = (i + 2) % n
        u = order[k]
        if self.face(k) and (nxt[t] or back[t]) and states[t] == states[u] and self._on_line(u, s):
            return k
        return -1

    def slip_turns(self, a: int, b: int) -> bool:
        """Whether a contact's tangential force turns by more than :data:`SLIP_TURN` from store row ``a`` to ``b``.

        Along a type-3 curve every force stays on its cone's boundary and its slip direction
        turns with the boundary's normal, a little per sampled chord. A face where one contact
        sticks (type 2) between two all-sliding points takes that contact's force through its
        cone's inside, from one side of the boundary to another: three faces 16-29 tolerances
        long hid between two points whose normals differed by 3 degrees, that contact's slip
        direction by 150 (random stances, 1e-2 of the diameter); others, 6 to 220 tolerances
        long, between points where it turned by 29-89 degrees (1e-4 to 3e-2 of the diameter).
        Asking every chord whose slip turns by 25 degrees costs 0.3-0.5% more solves at the
        default tolerance and 2-7% at 1e-3 to 1e-2 of the diameter. Frictionless contacts, and
        tangential forces below 1e-4 of the weight, have no slip direction to turn: their
        rounding would turn every chord.
        """
        out = self._slip.get((a, b))
        if out is None:
            ra, rb = self.rows[a], self.rows[b]
            out = False
            for i, nx, ny, nz in self._frames:
                ax, ay, az, bx, by, bz = ra[i], ra[i + 1], ra[i + 2], rb[i], rb[i + 1], rb[i + 2]
                # (f_a - p_a n) . (f_b - p_b n) = f_a . f_b - p_a p_b for a unit normal; a tangential
                # force of rounding's size (a frictionless contact's, a lifting one's) has no direction
                pa, pb = ax * nx + ay * ny + az * nz, bx * nx + by * ny + bz * nz
                dot = ax * bx + ay * by + az * bz - pa * pb
                ta, tb = ax * ax + ay * ay + az * az - pa * pa, bx * bx + by * by + bz * bz - pb * pb
                if ta > _SLIP_MIN and tb > _SLIP_MIN and (dot < 0.0 or dot * dot < _SLIP_COS2 * ta * tb):
                    out = True
                    break
            self._slip[a, b] = out
        return out

    def dips(self, r: int, a: int, b: int, u: int) -> bool:
        """Whether a contact's force dips below :data:`FADE` weights at store rows ``a`` and ``b``, rising beyond both.

        ``r`` and ``u`` are the rows before ``a`` and after ``b``. Along a type-3 curve every force
        is :math:`c_i u_i` with :math:`c_i > 0`; where the curve leaves the region for a tipping
        segment on which contact *i* is lifted and comes back after it, :math:`c_i` falls to zero
        at both junctions. Two all-sliding points near them show that contact's force nearly gone
        at both, and larger at the points beyond (at 1e-2 of the diameter, a segment 13
        tolerances long hid between two points where it carried 0.2% and 0.4% of the weight). A
        force that falls towards one junction only (a curve meeting a segment) does not dip.
        """
        faint_a = self._faint.get(a)
        if faint_a is None:
            faint_a = self._faint_at(a)
        if not faint_a:  # the usual case, one dict lookup: no contact nearly unloaded
            return False
        faint_b = self._faint.get(b)
        if faint_b is None:
            faint_b = self._faint_at(b)
        rr, ra, rb, ru = self.rows[r], self.rows[a], self.rows[b], self.rows[u]
        for c in faint_a:
            if c not in faint_b:
                continue
            i = 5 + 3 * c
            fa = ra[i] * ra[i] + ra[i + 1] * ra[i + 1] + ra[i + 2] * ra[i + 2]
            fb = rb[i] * rb[i] + rb[i + 1] * rb[i + 1] + rb[i + 2] * rb[i + 2]
            fr = rr[i] * rr[i] + rr[i + 1] * rr[i + 1] + rr[i + 2] * rr[i + 2]
            fu = ru[i] * ru[i] + ru[i + 1] * ru[i + 1] + ru[i + 2] * ru[i + 2]
            if fr > fa and fu > fb:
                return True
        return False

    def _faint_at(self, a: int) -> tuple[int, ...]:
        """The contacts whose force at store row ``a`` is below :data:`FADE` weights, kept (callers look first)."""
        r, fade2 = self.rows[a], FADE * FADE
        faint = []
        for i in range(5, 5 + 3 * self.stance.k, 3):
            if r[i] * r[i] + r[i + 1] * r[i + 1] + r[i + 2] * r[i + 2] < fade2:
                faint.append((i - 5) // 3)
        out = self._faint[a] = tuple(faint)
        return out

    def _on_line(self, f: int, y: int) -> bool:
        p, q = self.rows[f], self.rows[y]
        return p[2] - (p[0] * q[3] + p[1] * q[4]) <= self.etol
