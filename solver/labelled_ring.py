"""The labelled, certified ring of an adaptive loop's support results.

:func:`certified_ring` turns a :class:`~solver.support_ring.SupportRing` into the
:class:`~solver.certified.BoundaryRing` the region reports: each edge's label from its ends or its
face point (checked against the edge's middle, :func:`_carried`), the tipping segments between two
contacts' own points (:func:`_tipping_runs`), the edges on the clip box of an unbounded region,
and the junctions of faces with curves (:func:`~solver.junction.place_junctions`), with the
certificate (gaps, outer polygon) kept from the ring where its edges are unchanged
(:func:`_spliced`).
"""

from __future__ import annotations

import math
import struct
from itertools import chain

import numpy as np
from numpy.typing import NDArray

from solver.certified import CLIP, LIFTED, BoundaryRing
from solver.contact_state import LIFT_TOL, point_type, state_codes
from solver.face_ends import Precise
from solver.face_lift import split_at_lift
from solver.face_mechanics import face_margins
from solver.junction import place_junctions
from solver.stance import Stance
from solver.support_ring import SupportRing, chord_gaps

__all__ = ["certified_ring"]

FloatArray = NDArray[np.float64]


def certified_ring(stance: Stance, ring: SupportRing, clip_box: tuple[float, float, float, float] | None,
                   precise: Precise | None = None, doubtful: float = math.inf, spread: float | None = None,
                   shortest: float = 0.0) -> tuple[BoundaryRing, FloatArray, FloatArray]:
    """The certified ring of the support results (rows of :class:`SupportRing`), with edge labels, and its certificate.

    An exact edge takes the states of a face point (a support point whose line carries both
    its neighbours: the answer to a query along that face's normal); otherwise it is straight
    but unlabelled, since its ends are junctions that carry the states of the pieces beyond. A
    sampled edge takes the states of its two ends when they agree, else it is a transition
    (unlabelled). Where a curve meets a type-2 face smoothly, the junction is placed from the
    face's forces (:func:`~solver.junction.place_junctions`). An all-sliding chord longer than
    ``doubtful`` (m) across which a contact's slip still turns
    (:meth:`~solver.support_ring.SupportRing.slip_turns`) is left unlabelled too: the hunt for
    a face hidden there ended without finding it, and a type-3 label would be a guess. A face
    point's ``lifted`` reading of a contact that the edge's middle carries gives way to the
    middle's (:func:`_carried`). A face whose contact's force crosses the lift level along it is
    split there (:func:`~solver.face_lift.split_at_lift`, no nearer than ``shortest`` (m) to its ends).

    Returns the ring and what :func:`~solver.certified.certify` would give for it (gaps, outer
    polygon), to the bit: the gaps and outer vertices of the ring's edges are those :func:`chord_gaps` kept for them;
    only the edges on either side of a placed junction are computed again.
    """
    order, n, k = ring.order, len(ring.order), stance.k
    rows = [ring.rows[s] for s in order]
    width = len(rows[0]) if rows else 5 + 4 * k + 2
    # Packed, not np.array(rows): numpy's discovery of a nested list's shape costs more than the floats.
    a = np.frombuffer(struct.pack(f"{n * width}d", *chain.from_iterable(rows))).reshape(n, width)
    states = [ring.states[s] for s in order]
    kinds = [ring.kinds[s] for s in order]
    codes = np.frombuffer(bytearray(chain.from_iterable(states)), np.int8).reshape(n, k)
    types = np.frombuffer(bytearray(kinds), np.int8)
    nxt, back, same = ring.carry_next, ring.carried_back, ring.same
    exact = [nxt[s] or back[s] for s in order]
    src = [ring.face_source(i) if exact[i] else i if same[s] else -1 for i, s in enumerate(order)]
    length, curved = ring.length, ring.curved
    for i, s in enumerate(order):
        if src[i] == i and curved[s] and length[s] > doubtful and ring.slip_turns(s, order[(i + 1) % n]):
            src[i] = -1
    unknown = (255,) * k  # -1 as a byte
    edge_states = np.frombuffer(bytearray(chain.from_iterable(states[x] if x >= 0 else unknown for x in src)),
                                np.int8).reshape(n, k)
    edge_type = np.frombuffer(bytearray(kinds[x] if x >= 0 else 0 for x in src), np.int8)
    _carried(rows, a, states, exact, src, edge_type, edge_states, stance)
    _tipping_runs(states, exact, edge_type, edge_states, a[:, 3:5].tolist(), ring.etol)
    if clip_box is not None:
        j = np.arange(1, n + 1) % n
        p, q = a[:, 3:5], a[j, 3:5]
        tol = 1e-9 * max(1.0, abs(clip_box[2] - clip_box[0]))
        on = np.zeros(n, bool)
        for axis, value in ((0, clip_box[0]), (0, clip_box[2]), (1, clip_box[1]), (1, clip_box[3])):
            on |= (np.abs(p[:, axis] - value) <= tol) & (np.abs(q[:, axis] - value) <= tol)
        edge_type = np.where(on, CLIP, edge_type).astype(np.int8)
        edge_states[on] = -1
    forces = a[:, 5 : 5 + 3 * k].reshape(n, k, 3)
    arrays = place_junctions((a[:, 3:5].copy(), a[:, 0:2].copy(), a[:, 2].copy(), forces, codes, edge_type,
                              edge_states, np.frombuffer(bytearray(exact), np.bool_)), stance.normals, stance.mu,
                             ring.etol, stance.positions, types, precise, spread)
    (p, nrm, h, f, c, et, es, ex), _ = split_at_lift(arrays, LIFT_TOL, shortest)  # _spliced certifies them
    out = BoundaryRing(p, nrm, h, f * stance.weight, c, et, es, ex, face_margins(f, et, es, stance.normals, stance.mu))
    if len(p) == n:
        gaps, corners = [ring.gap[s] for s in order], [ring.corner[s] for s in order]
    else:
        gaps, corners = _spliced(ring, rows, np.column_stack((nrm, h, p)).tolist())
    outer = [c for c in corners if c is not None]
    return out, np.array(gaps, np.float64), np.frombuffer(struct.pack(f"{2 * len(outer)}d", *chain.from_iterable(outer))
                                                         ).reshape(-1, 2)


def _tipping_runs(states: list[tuple[int, ...]], exact: list[bool], edge_type: NDArray[np.int8],
                  edge_states: NDArray[np.int8], points: list[list[float]], etol: float) -> None:
    r"""Label each run of exact edges between two contacts' own points as those contacts' tipping segment (type 1).

    At contact *a*'s own point it holds the body alone (:math:`f_a = e`, the others lifted), and so
    does *b* at its own. Every COM between them is held by :math:`\lambda e` at *a* and
    :math:`(1 - \lambda) e` at *b*, the others lifted: type 1, whatever other forces hold it too.
    Where several do, the interior-point solver returns a central one, not this: on a random tame
    stance a face point between two own points had the third contact carrying 7e-5 of the weight
    and a second one sliding, and read type 2 where the analytic method (and the paper's
    classification, whose candidates these are) reads type 1. The states are each contact's at
    its own point (sticking, or sliding where ``e`` is on its cone), the others lifted.

    Only a run along the segment between the two points is that segment: every point of it within
    ``etol`` (m) of the segment's line. Round the rest of the ring the run between the same two points
    is the other pieces, straight ones too where the region is a polygon: on a random tame stance
    whose region is a hexagon, four of its edges took the tipping label of the contacts of a fifth.
    """
    n = len(states)
    own = [(i, row) for i, row in enumerate(states) if len(row) - row.count(LIFTED) == 1]
    if len(own) < 2:
        return
    for (i, row_a), (j, row_b) in zip(own, own[1:] + own[:1], strict=True):
        a = next(c for c, v in enumerate(row_a) if v != LIFTED)
        b = next(c for c, v in enumerate(row_b) if v != LIFTED)
        run = range(i, j if j > i else j + n)
        if a == b or not all(exact[q % n] for q in run) or not _along(points, i, j, run, etol):
            continue  # one contact's point twice, or a curve or a corner between
        label = [LIFTED] * len(row_a)
        label[a], label[b] = row_a[a], row_b[b]
        for q in run:
            edge_type[q % n] = 1
            edge_states[q % n] = label


def _along(points: list[list[float]], i: int, j: int, run: range, etol: float) -> bool:
    """Whether the ring's points from ``i`` to ``j`` (``run``, wrapping) lie within ``etol`` of the line through both."""
    (ax, ay), (bx, by) = points[i], points[j]
    ex, ey = bx - ax, by - ay
    length = math.hypot(ex, ey)
    if length == 0.0:
        return False
    n = len(points)
    return all(abs(ex * (points[q % n][1] - ay) - ey * (points[q % n][0] - ax)) <= etol * length for q in run)


def _spliced(ring: SupportRing, old: list[list[float]], rows: list[list[float]]
             ) -> tuple[list[float], list[tuple[float, float] | None]]:
    """Gaps and outer vertices of the ring ``rows`` (``(dx, dy, h, px, py)``): the ring's ``old`` with points inserted or changed.

    An edge between two of the ring's points that were neighbours keeps what :func:`chord_gaps`
    gave it (the rows are the same to the bit); the others, on either side of an inserted point,
    are computed again.
    """
    order, n, m = ring.order, len(ring.order), len(rows)
    src, i = [], 0
    for r in rows:  # the ring's points come in order, the inserted ones between them
        if i < n and r == old[i][:5]:
            src.append(i)
            i += 1
        elif i + 1 < n and r == old[i + 1][:5]:  # the ring's point i has changed (taken a face's line)
            src.append(i + 1)
            i += 2
        else:
            src.append(-1)
    redo = [j for j in range(m) if src[j] < 0 or src[(j + 1) % m] != (src[j] + 1) % n]
    fresh = chord_gaps([rows[j] for j in redo], [rows[(j + 1) % m] for j in redo], ring.noise)
    gaps = [ring.gap[order[x]] if x >= 0 else math.nan for x in src]
    corners = [ring.corner[order[x]] if x >= 0 else None for x in src]
    for j, g, c in zip(redo, fresh[0], fresh[4], strict=True):
        gaps[j], corners[j] = g, c
    return gaps, corners


def _carried(rows: list[list[float]], a: FloatArray, states: list[tuple[int, ...]], exact: list[bool],
             src: list[int], edge_type: NDArray[np.int8], edge_states: NDArray[np.int8], stance: Stance) -> None:
    r"""Relabel the exact edges whose face point reads a contact lifted that the mean of the edge's ends' forces carries.

    A straight piece's forces are affine along it, so the mean of an exact edge's two ends'
    forces holds its middle. The face point that labels the edge may lie anywhere on the piece:
    near a contact's own point a sliding force that falls to zero there reads ``lifted`` (below
    :data:`~solver.contact_state.LIFT_TOL`), and the whole piece took type 1 (a 0.066 m type-2
    face whose face point lay 4e-5 m from its end, where the force was 4e-6 of the weight; 0.7%
    at the other end). Such a contact takes the state the mean reads instead. Only a lifted
    reading is overruled: a face point's sliding and sticking readings come from its cone
    multipliers too, which a mean does not have.
    """
    n, k = len(states), stance.k
    for i in range(n):
        x = src[i]
        if not exact[i] or x < 0 or LIFTED not in states[x]:
            continue
        j = (i + 1) % n
        ri, rj = rows[i], rows[j]
        # plain floats first: a tipping segment's lifted contact is lifted at both ends, the usual case
        if not any(sum((0.5 * (ri[q] + rj[q])) ** 2 for q in range(5 + 3 * c, 8 + 3 * c)) > LIFT_TOL**2
                   for c in range(k) if states[x][c] == LIFTED):
            continue
        mean = 0.5 * (a[i, 5 : 5 + 3 * k] + a[j, 5 : 5 + 3 * k]).reshape(k, 3)
        read = state_codes(mean, stance.normals, stance.mu)
        label = list(states[x])
        for c in range(k):
            if label[c] == LIFTED and read[c] != LIFTED:
                label[c] = int(read[c])
        if tuple(label) != states[x]:
            edge_states[i] = label
            edge_type[i] = point_type(tuple(label))
