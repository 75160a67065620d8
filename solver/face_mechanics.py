r"""A type-2 face's own mechanics: its affine forces along its line, and where they leave the cones.

On a type-2 face two contacts slide along fixed generators of their cones and the third sticks;
the COM moves along a line and every force is affine in the position along it,
:math:`f(\lambda) = f_F + \lambda (f_G - f_F)` between two points *F*, *G* of the face. The face
ends where the sticking contact's force reaches its cone, :math:`\mu\, n\cdot f = \|f_t\|`: a
quadratic in :math:`\lambda` (:func:`face_end`). The forces at *G* come from the face's own
equilibrium (:func:`face_model`: the sliding contacts' directions at *F*, the position along the
face), so one support point on the face is enough; :func:`balances` checks that a point's forces
hold the body as a support point's do. :mod:`solver.junction` places the ring's junctions with them.
:func:`face_margins` gives, for each face edge of a ring, how far its sticking contact gets from
sliding along it: how surely the face's label is resolved.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from solver.contact_state import SLIDING, STICKING, cone_margins

__all__ = ["FEASIBLE", "MAX_REACH", "balances", "face_end", "face_margins", "face_model"]

FloatArray = NDArray[np.float64]
Codes = NDArray[np.int8]
#: The junction is placed only within this many lengths ``|FG|`` of the face point *F*: the far
#: point *G* may itself lie just past the face's other end, on a curve, and the error of its
#: forces grows with the reach of the extrapolation.
MAX_REACH = 1.0
#: How far (in weights) a force of the placed point may lie outside its cone: the solver's
#: accuracy, not the state rule's, so that the point is in the region as surely as a support point.
FEASIBLE = 1e-7
#: Accuracy of a face point's forces at Clarabel's default tolerances, relative to the force. A face's
#: answers are optimal along a whole segment, where an interior-point solution is less accurate than its
#: 1e-8 tolerances: on two random tame stances at the default tolerance, junctions placed from them lay
#: 1.2 and 1.7 times :func:`end_spread`'s figure from the analytic ones.
FORCE_ACCURACY = 1e-4


def face_model(pf: FloatArray, nf: FloatArray, ff: FloatArray, pc: FloatArray, positions: FloatArray,
               states: Codes) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    r"""The face's forces at *F* and at *C*'s projection on the face's line, from the face's own mechanics.

    On a type-2 face the two sliding contacts push along fixed generators :math:`u_i` of their
    cones (the directions of their forces at *F*) and the sticking one with any force
    :math:`f_c`: five unknowns :math:`(a_1, a_2, f_c)`, :math:`f_i = a_i u_i`, in the six
    equations of equilibrium :math:`\sum f = e_z`, :math:`\sum r \times f = (y, -x, 0)` (weights,
    moments about *F*, the COM at :math:`(x, y)` from *F*). Along the face's line they have one
    solution, affine in the position. Returns the point *G*, the forces at *F* and at *G*; None when
    the states are not a type-2 face's, the system is singular, or *F*'s own forces or the line
    do not fit it (the point would not be on a face).
    """
    slide = np.flatnonzero(states == SLIDING)
    stick = np.flatnonzero(states == STICKING)
    if len(slide) != 2 or len(stick) != 1:
        return None
    t = np.array([-nf[1], nf[0]])  # along F's supporting line
    along = float(t @ (pc - pf))
    if along < 0:
        t, along = -t, -along
    if not along > 0:
        return None
    # the six equations' columns for the five unknowns, as plain floats (numpy's fixed cost per call
    # on arrays of five would be most of the work), moments about F and scaled by the arms
    ox, oy = float(pf[0]), float(pf[1])
    x = positions.tolist()
    arms = [(x[q][0] - ox, x[q][1] - oy, x[q][2]) for q in (int(slide[0]), int(slide[1]), int(stick[0]))]
    big = max(1.0, *(abs(v) for a in arms for v in a))
    forces = []
    for q in slide.tolist():
        fx, fy, fz = ff[q].tolist()
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        forces.append((fx / norm, fy / norm, fz / norm))
    forces += [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
    cols = []
    for (ax, ay, az), (ux, uy, uz) in zip([arms[0], arms[1]] + [arms[2]] * 3, forces, strict=True):
        cols.append((ux, uy, uz, (ay * uz - az * uy) / big, (az * ux - ax * uz) / big, (ax * uy - ay * ux) / big))
    m = np.array(cols).T  # (6, 5)
    rhs = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                    [0.0, 0.0, 1.0, along * float(t[1]) / big, -along * float(t[0]) / big, 0.0]]).T
    try:
        z = np.linalg.solve(m.T @ m, m.T @ rhs)  # the normal equations: the system has full column rank
    except np.linalg.LinAlgError:
        return None
    u = np.array(forces[:2])
    if not np.all(np.isfinite(z)) or np.abs(m @ z - rhs).max() > FEASIBLE or np.any(z[:2] < -FEASIBLE):
        return None
    out = np.zeros((2, *ff.shape))
    out[:, slide] = z[:2].T[:, :, None] * u
    out[:, stick[0]] = z[2:].T
    if np.abs(out[0] - ff).max() > 1e3 * FEASIBLE:
        return None
    return pf + along * t, out[0], out[1]


def face_end(pf: FloatArray, pg: FloatArray, ff: FloatArray, fg: FloatArray, pc: FloatArray, normals: FloatArray,
             mu: FloatArray, states: Codes, beyond: float = 1.0) -> tuple[FloatArray, FloatArray] | None:
    r"""The point between ``pc`` and ``pf`` where the sticking contact's affine force reaches its cone.

    With :math:`a = f_c(F)`, :math:`b = f_c(G) - f_c(F)`: :math:`\mu^2 (n\cdot(a + \lambda b))^2 =
    \|(a + \lambda b)_t\|^2`, a quadratic :math:`A\lambda^2 + B\lambda + C = 0` (:math:`C > 0` at
    the sticking point *F*). Returns the point and all forces there, or None. ``beyond`` > 1 looks
    past ``pc`` instead, from 1 to ``beyond`` times its projection's distance from ``pf``.
    """
    stick = np.flatnonzero(states == STICKING)
    if len(stick) != 1:
        return None
    c = int(stick[0])
    nc, m = normals[c], float(mu[c])
    a, b = ff[c], fg[c] - ff[c]
    na, nb = float(nc @ a), float(nc @ b)
    at, bt = a - na * nc, b - nb * nc
    qa = m * m * nb * nb - float(bt @ bt)
    qb = 2.0 * (m * m * na * nb - float(at @ bt))
    qc = m * m * na * na - float(at @ at)
    if not qc > 0:
        return None
    if abs(qa) <= 1e-15 * (abs(qb) + qc):
        roots = [-qc / qb] if qb != 0 else []
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0:
            return None
        r = math.sqrt(disc)
        q = -0.5 * (qb + math.copysign(r, qb))  # the stable pair of roots
        roots = [q / qa, qc / q] if q != 0 else []
    d = pg - pf
    toward = pc - pf
    span = float(toward @ toward)
    if not span > 0:
        return None
    for lam in roots:
        if abs(lam) > max(MAX_REACH, beyond):
            continue  # far beyond the two points: the affine model is only as good as G's forces
        x = pf + lam * d
        t = float((x - pf) @ toward) / span
        if not (0.0 < t < 1.0 if beyond <= 1.0 else 1.0 < t < beyond):
            continue  # the face's other end, or beyond the curve point (before it)
        forces = ff + lam * (fg - ff)
        margin, fn, _ = cone_margins(forces, normals, mu)
        if np.all(margin >= -FEASIBLE) and np.all(fn >= -FEASIBLE):
            return x, forces
    return None


def end_spread(pf: FloatArray, pg: FloatArray, ff: FloatArray, fg: FloatArray, fj: FloatArray, normals: FloatArray,
               mu: FloatArray, states: Codes) -> float:
    r"""How far (m) the root of :func:`face_end` moves for forces off by :data:`FORCE_ACCURACY` of the sticking one.

    With :math:`f_c(\lambda) = a + \lambda b` the sticking contact's force along the face (``ff``
    at *F*, ``fg`` at *G*) and :math:`m = \mu f_c\cdot n - \|f_{c,t}\|` its margin, a margin error
    :math:`\epsilon \|f_c\|` at the root (forces ``fj``) moves it by :math:`\epsilon \|f_c\| / |dm/d\lambda|`
    in :math:`\lambda`, times :math:`|FG|` in metres.
    """
    c = int(np.flatnonzero(states == STICKING)[0])
    # plain floats: a few 3-vectors, once per face
    (n0, n1, n2), (a0, a1, a2) = normals[c].tolist(), fj[c].tolist()
    (g0, g1, g2), (f0, f1, f2) = fg[c].tolist(), ff[c].tolist()
    b0, b1, b2 = g0 - f0, g1 - f1, g2 - f2
    an, bn = n0 * a0 + n1 * a1 + n2 * a2, n0 * b0 + n1 * b1 + n2 * b2
    t0, t1, t2 = a0 - an * n0, a1 - an * n1, a2 - an * n2  # the tangential parts
    u0, u1, u2 = b0 - bn * n0, b1 - bn * n1, b2 - bn * n2
    slope = abs(float(mu[c]) * bn - (t0 * u0 + t1 * u1 + t2 * u2) / max(math.sqrt(t0 * t0 + t1 * t1 + t2 * t2), 1e-300))
    (x0, y0), (x1, y1) = pf.tolist(), pg.tolist()
    reach = FORCE_ACCURACY * math.sqrt(a0 * a0 + a1 * a1 + a2 * a2) * math.hypot(x1 - x0, y1 - y0)
    return reach / slope if slope > 0 else math.inf


def balances(x: FloatArray, fj: FloatArray, positions: FloatArray) -> bool:
    """Whether forces ``fj`` (weights) hold the body at the point ``x`` (m) as a support point's do.

    The face's model balances the body to :data:`FEASIBLE` in metres (its
    moments' scale is at least 1 m): on a micrometre stance that is no balance at all. A junction
    must balance relative to the stance's size, as :func:`tests.stances.check_certificate` checks a
    support point in the stance's own frame: the moments are taken about the point of the COM's
    vertical line at the contacts' mean height (gravity has none there), so that the arms are the
    stance's own size, not its height above the origin. On a stance of 16 contacts within 1 um at a
    height of 1 m, a junction interpolated on a face held the body only to 1.5e-5 of its size.
    """
    # plain floats: a few contacts, where numpy's fixed cost per call would be most of the work
    pos, forces = positions.tolist(), fj.tolist()
    ox, oy, oz = float(x[0]), float(x[1]), sum(q[2] for q in pos) / len(pos)
    sx = sy = sz = mx = my = mz = size = big = 0.0
    for (px, py, pz), (fx, fy, fz) in zip(pos, forces, strict=True):
        ax, ay, az = px - ox, py - oy, pz - oz
        sx, sy, sz = sx + fx, sy + fy, sz + fz
        mx, my, mz = mx + (ay * fz - az * fy), my + (az * fx - ax * fz), mz + (ax * fy - ay * fx)
        size = max(size, abs(ax), abs(ay), abs(az))
        big = max(big, abs(fx), abs(fy), abs(fz))
    big = max(1.0, big)
    force_res = max(abs(sx), abs(sy), abs(sz - 1.0))
    moment_res = max(abs(mx), abs(my), abs(mz))
    return force_res <= FEASIBLE * big and moment_res <= FEASIBLE * big * size


#: Where along an edge its sticking contact's margin is evaluated: the margin of forces affine
#: along the edge is concave in the position, so 33 even samples find its top to within a
#: thousandth of its rise from the ends.
_ALONG = np.linspace(0.0, 1.0, 33)


def face_margins(forces: FloatArray, edge_type: NDArray[np.int8], edge_states: Codes, normals: FloatArray,
                 mu: FloatArray) -> FloatArray:
    r"""For each type-2 edge of a ring, the largest margin of its sticking contact along it, relative to its force.

    Edge *i* runs from ring point *i* to *i + 1*; on a face the forces are affine between its two
    ends' (``forces`` ``(n, k, 3)`` at the points), and the sticking contact *c* of the edge's
    states has margin :math:`(\mu_c n_c\cdot f_c - \|f_{c,t}\|) / \|f_c\|` along it. Near zero all
    along, the face's contact is as close to sliding as the state rule resolves
    (:data:`~solver.contact_state.SLIDE_TOL`): either label describes its forces.

    Returns
    -------
    numpy.ndarray
        ``(n,)``; NaN for every edge that is not type 2 with one sticking contact.

    Examples
    --------
    >>> n, mu = np.array([[0, 0, 1.0]] * 3), np.full(3, 0.5)
    >>> f = np.array([[[0.5, 0, 1], [0.5, 0, 1], [0, 0, 1]], [[0.5, 0, 1], [0.5, 0, 1], [0.5, 0, 1]]])
    >>> m = face_margins(f, np.array([2, 3], np.int8), np.array([[1, 1, 2], [1, 1, 1]], np.int8), n, mu)
    >>> round(float(m[0]), 12), bool(np.isnan(m[1]))
    (0.5, True)
    """
    n = len(edge_type)
    out = np.full(n, np.nan)
    stick = edge_states == STICKING
    edges = np.flatnonzero((edge_type == 2) & (stick.sum(axis=1) == 1))
    if len(edges) == 0:
        return out
    c = stick[edges].argmax(axis=1)
    f0 = forces[edges]  # (m, k, 3): every contact, read by the state rule's own cone_margins
    f = f0[:, None] + _ALONG[None, :, None, None] * (forces[(edges + 1) % n] - f0)[:, None]  # (m, samples, k, 3)
    margin, _, norm = cone_margins(f, normals, mu)
    at = np.arange(len(edges))
    out[edges] = (margin[at, :, c] / np.maximum(norm[at, :, c], 1e-300)).max(axis=1)
    return out
