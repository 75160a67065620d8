r"""Where a straight piece's contact lets go: the state rule read along the piece's affine forces.

Equilibrium is linear in the COM and the forces together, and the cones are convex, so between two
points *A*, *B* of a straight piece the forces :math:`(1 - t) F_A + t F_B` hold the body at
:math:`(1 - t) A + t B`: whatever forces a method found at the ends, these are valid ones along the
edge. A type-2 face that ends at a contact's own point (there the other contacts carry nothing)
has a sliding contact whose force grows from zero along it, and on a face of a stance whose third
contact carries little (random tame stances: 1.4e-5 to 4e-5 of the weight at the face's far end), the state rule
(:data:`~solver.contact_state.LIFT_TOL`: lifted at most 1e-5 of the weight) reads that contact
lifted over a stretch of the face (12-1153 tolerances on six random tame stances at the default
tolerance): there the face is a tipping segment, type 1. Each method splits its own exact type-2
edges where its own forces cross the level, so both place that junction from their own answers,
at the same point when their forces agree.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.contact_state import LIFTED, point_type
from solver.ring_edit import Ring

__all__ = ["split_at_lift"]

FloatArray = NDArray[np.float64]
Codes = NDArray[np.int8]
#: A junction goes where the force is this factor above the level, so that its own reading (not lifted)
#: survives the rounding of the reported forces (12 decimals: 1e-7 of a force at the level of 1e-5).
_PAST = 1 + 1e-6
_NONE = np.zeros(0, np.intp)


def split_at_lift(ring: Ring, level: float, shortest: float) -> tuple[Ring, NDArray[np.intp]]:
    r"""Split each exact type-2 edge where a contact's force crosses ``level``; relabel the lifted stretches.

    Parameters
    ----------
    ring
        ``(points, normals, values, forces (n, k, 3), states, edge_type, edge_states, edge_exact)``.
    level
        The lift level in the forces' unit (:data:`~solver.contact_state.LIFT_TOL` times the weight).
    shortest
        A crossing nearer than this (m) to an edge's end is not inserted: that end's reading stands.

    Returns
    -------
    Ring, ndarray
        The ring with a junction inserted at each crossing (on the edge's line, with the
        normal and value of the end whose line carries the other, and interpolated forces),
        and each stretch of an edge where a contact's force is at most ``level`` labelled with
        that contact lifted (type 1 where two contacts remain). :math:`\|F_A + t (F_B - F_A)\|`
        is convex in *t*, so each contact is below the level on one interval of the edge: the
        whole edge when it is below at both ends. Then where the junctions went, as
        :func:`numpy.insert`'s indices into the given ring (each after the start of its edge).

    Examples
    --------
    A face from a contact's own point (the others carry nothing) along which contact 2's
    force grows to 2e-5 of the weight: it is lifted on the first half (contact 1's force
    crosses the level 2e-5 of the way along, nearer its end than ``shortest``).

    >>> f = np.array([[[0, 0, 1.0], [0, 0, 0], [0, 0, 0]], [[0, 0, 0.5], [0, 0, 0.5], [0, 0, 2e-5]]])
    >>> ring = (np.array([[0.0, 0], [1, 0]]), np.array([[0.0, -1], [0, -1]]), np.zeros(2), f,
    ...         np.array([[2, 0, 0], [2, 1, 1]], np.int8), np.array([2, 0], np.int8),
    ...         np.array([[2, 1, 1], [-1, -1, -1]], np.int8), np.array([True, False]))
    >>> (p, _, _, _, s, et, es, ex), at = split_at_lift(ring, 1e-5, 1e-3)
    >>> p[:, 0].round(6).tolist(), et.tolist(), es[:2].tolist(), at.tolist()
    ([0.0, 0.5, 1.0], [1, 2, 0], [[2, 1, 0], [2, 1, 1]], [1])
    """
    points, normals, values, forces, states, edge_type, edge_states, exact = ring
    n = len(points)
    if n < 2:
        return ring, _NONE
    face = np.flatnonzero(exact & (edge_type == 2) & np.all(edge_states >= 0, axis=1))
    if len(face) == 0:
        return ring, _NONE
    nxt = (face + 1) % n
    fa = forces[face]
    d = forces[nxt] - fa
    # Every face and contact at once (faces are few, but a loop over them costs more than the sums):
    # |fa + t d|^2 = qa t^2 + qb t + qc, convex in t.
    qa, qb, qc = np.einsum("fkc,fkc->fk", d, d), 2 * np.einsum("fkc,fkc->fk", fa, d), np.einsum("fkc,fkc->fk", fa, fa)
    level2 = level * level
    live = edge_states[face] != LIFTED  # a contact the face's states already lift has nothing to cut
    low_a, low_b = qc <= level2, qa + qb + qc <= level2
    mid_low = (0.25 * qa + 0.5 * qb + qc <= level2) & live  # at the edge's middle: its label with no cut
    one = (low_a ^ low_b) & live
    if not np.any(one | mid_low):
        return ring, _NONE
    # below the level at one end only: one root in (0, 1], where the force passes _PAST times the level
    c0 = qc - (_PAST * level) ** 2
    root = np.sqrt(np.maximum(qb * qb - 4 * qa * c0, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(low_a, -qb + root, -qb - root) / (2 * qa)
    length = np.hypot(*(points[nxt] - points[face]).T)[:, None]
    cut = one & (shortest < t * length) & (t * length < length - shortest)
    work = np.flatnonzero(np.any(cut, axis=1) | np.any(mid_low, axis=1))
    if len(work) == 0:
        return ring, _NONE
    own = edge_states  # each face's own states, before any contact is read lifted
    edge_type, edge_states = edge_type.copy(), edge_states.copy()
    at: list[int] = []  # the ring index each junction goes before
    rows: list[tuple[FloatArray, FloatArray, Codes, Codes]] = []  # its point, forces, states and edge's states
    for q in work.tolist():
        i = int(face[q])
        a, dq = fa[q], d[q]
        cuts = t[q][cut[q]].tolist()
        bounds = [0.0, *sorted(cuts), 1.0]
        for r, (t0, t1) in enumerate(zip(bounds, bounds[1:], strict=False)):
            mid = a + 0.5 * (t0 + t1) * dq
            label = np.where(np.sqrt(np.einsum("kc,kc->k", mid, mid)) <= level, LIFTED, own[i]).astype(np.int8)
            if r == 0:
                edge_states[i] = label
                edge_type[i] = _type(label, own[i])
                continue
            f = a + t0 * dq
            at.append(i + 1)
            point_states = np.where(np.sqrt(np.einsum("kc,kc->k", f, f)) <= level, LIFTED, own[i])
            rows.append((points[i] + t0 * (points[nxt[q]] - points[i]), f, point_states.astype(np.int8), label))
    if not at:
        return (points, normals, values, forces, states, edge_type, edge_states, exact), _NONE
    where = np.array(at, np.intp)
    src = where - 1  # the face each junction lies on
    # The face's line is the end's whose line carries the other end: an SOCP face may start at a
    # corner whose own line is the piece before it (the analytic ring gives both ends the face's).
    far = (src + 1) % n
    off_src = np.abs(np.einsum("ij,ij->i", normals[src], points[far]) - values[src])
    off_far = np.abs(np.einsum("ij,ij->i", normals[far], points[src]) - values[far])
    line = np.where(off_src <= off_far, src, far)
    labels = np.array([r[3] for r in rows], np.int8)
    types = [_type(lab, own[i]) for lab, i in zip(labels, src.tolist(), strict=True)]
    # One index for all eight fields (np.insert costs some forty array operations a call).
    order = np.insert(np.arange(n), where, np.arange(n, n + len(where)))
    old: tuple[NDArray[Any], ...] = (points, normals, values, forces, states, edge_type, edge_states, exact)
    new: tuple[NDArray[Any], ...] = (
        np.array([r[0] for r in rows]), normals[line], values[line], np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows], np.int8), np.array(types, np.int8), labels, np.ones(len(where), bool))
    p, nrm, h, f, c, et, es, ex = (np.concatenate((a, b))[order] for a, b in zip(old, new, strict=True))
    return (p, nrm, h, f, c, et, es, ex), where


def _type(label: Codes, own: Codes) -> int:
    """A stretch's type: the face's own (2) where no contact of it reads lifted, else what its states give."""
    states = tuple(label.tolist())
    return 2 if states == tuple(own.tolist()) else point_type(states)
