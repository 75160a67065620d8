r"""The classification of a stance (Or & Rimon, sections III and VI), from its arrays.

* A contact is **quasi-flat** when the vertical :math:`e = (0, 0, 1)` lies in its cone
  :math:`\mathcal C_i`.
* The **base plane** of a 3-contact stance is the plane through its contacts, with normal
  :math:`n_o`, :math:`e \cdot n_o \ge 0`.
* The **support polygon** :math:`\tilde\Pi` is the convex hull of the contacts' horizontal
  projections.
* A stance is **tame** when about every edge of the support polygon every contact's forces give
  torques of the sign of an upward force inside the polygon (section III for *k* = 3: every force
  of every cone has :math:`f \cdot n_o > 0`; section VI for *k* > 3).

:class:`solver.stance.Stance` exposes these as properties and computes each once.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["GEOMETRY_TOL", "base_plane_of", "is_tame", "quasi_flat_mask", "support_hull", "support_polygon_of"]

FloatArray = NDArray[np.float64]

#: Relative tolerance for geometric classification (collinearity, cone/plane tests).
GEOMETRY_TOL = 1e-9


def quasi_flat_mask(normals: FloatArray, mu: FloatArray) -> NDArray[np.bool_]:
    r"""Per contact: quasi-flat, i.e. :math:`e = (0,0,1) \in \mathcal{C}_i` (section III).

    Equivalently :math:`n_{i,z} \ge 1/\sqrt{1+\mu_i^2}`.

    Examples
    --------
    >>> quasi_flat_mask(np.array([[0, 0, 1.0], [1.0, 0, 0]]), np.array([0.5, 0.5])).tolist()
    [True, False]
    """
    return np.asarray(normals[:, 2] >= 1.0 / np.sqrt(1.0 + mu**2) - GEOMETRY_TOL)


def base_plane_of(positions: FloatArray, centroid: FloatArray, scale: float) -> tuple[FloatArray, FloatArray] | None:
    r"""The base plane ``(point, n_o)`` of a 3-contact stance (section III).

    The plane through the contacts, with :math:`e \cdot n_o \ge 0`; ``None`` if the
    contacts are collinear or k != 3.

    Examples
    --------
    >>> x = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 1.0]])
    >>> base_plane_of(x, x.mean(axis=0), 1.0)[1].round(6).tolist()
    [0.0, -0.707107, 0.707107]
    """
    if positions.shape[0] != 3:
        return None
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = positions.tolist()  # plain floats: np.cross costs 10 us
    ux, uy, uz, vx, vy, vz = bx - ax, by - ay, bz - az, cx - ax, cy - ay, cz - az
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    length = math.sqrt(nx * nx + ny * ny + nz * nz)
    if length <= GEOMETRY_TOL * scale**2:
        return None
    sign = -1.0 if nz < 0 else 1.0
    return centroid, np.array((nx, ny, nz)) * (sign / length)


def is_tame(positions: FloatArray, normals: FloatArray, mu: FloatArray, scale: float,
            hull: NDArray[np.intp] | None) -> bool:
    r"""Tameness (section III for *k* = 3, its generalisation of section VI for *k* > 3).

    Parameters
    ----------
    positions, normals, mu
        The contacts, shapes ``(k, 3)``, ``(k, 3)`` (unit normals) and ``(k,)``.
    scale
        The stance's spread (m), for the collinearity test.
    hull
        :func:`support_hull` of the contacts; ``None`` (no interior) is not tame.

    Notes
    -----
    The torque of :math:`f` about the edge's axis *a* through :math:`x_i` is
    :math:`f \cdot w` with :math:`w = a \times (x_m - x_i)`, and every non-zero force of a cone
    gives :math:`f \cdot \sigma w > 0` iff :math:`n_m \cdot \hat w > \mu_m/\sqrt{1+\mu_m^2}`:
    one closed form for all edges and contacts at once.

    Examples
    --------
    >>> x = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    >>> n = np.array([[0, 0, 1.0]] * 3)
    >>> is_tame(x, n, np.full(3, 0.5), 1.0, support_hull(x, x.mean(axis=0), 1.0))
    True
    """
    if hull is None:
        return False
    if positions.shape[0] <= _FLOAT_CONTACTS:
        return _is_tame_floats(positions.tolist(), normals.tolist(), mu.tolist(), scale, hull.tolist())
    return _is_tame_arrays(positions, normals, mu, scale, hull)


def _is_tame_arrays(x: FloatArray, normals: FloatArray, mu: FloatArray, scale: float, hull: NDArray[np.intp]) -> bool:
    """:func:`is_tame` on arrays: every edge against every contact at once."""
    a, b = x[hull], x[np.concatenate((hull[1:], hull[:1]))]
    axis = b - a
    inside = x[hull, :2].mean(axis=0)
    # Sign of the torque of an upward force inside the polygon about each edge.
    sigma = np.sign(axis[:, 0] * (inside[1] - a[:, 1]) - axis[:, 1] * (inside[0] - a[:, 0]))
    if np.any(sigma == 0):
        return False
    r = x[None, :, :] - a[:, None, :]  # (edges, contacts, 3)
    ax = axis[:, None, :]
    w = np.stack((ax[..., 1] * r[..., 2] - ax[..., 2] * r[..., 1],
                  ax[..., 2] * r[..., 0] - ax[..., 0] * r[..., 2],
                  ax[..., 0] * r[..., 1] - ax[..., 1] * r[..., 0]), axis=-1)
    length = np.sqrt((w * w).sum(axis=-1))
    on_line = length <= GEOMETRY_TOL * scale**2  # no torque about the edge's own line
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = sigma[:, None] * (w * normals[None]).sum(axis=-1) / length
    bound = mu / np.sqrt(1.0 + mu**2) + GEOMETRY_TOL
    return bool(np.all(on_line | (cos > bound[None, :])))


#: Up to this many contacts :func:`is_tame` runs on plain floats: its two dozen array operations on
#: (edges, contacts, 3) arrays cost more than the nine edge-contact pairs of a 3-contact stance.
_FLOAT_CONTACTS = 4


def _is_tame_floats(x: list[list[float]], n: list[list[float]], mu: list[float], scale: float,
                    hull: list[int]) -> bool:
    """:func:`is_tame` on plain floats, every operation in the order the array version takes it.

    The same IEEE operations give the same decisions bit for bit: the vertex mean adds the rows in
    order, and numpy sums three products left to right as written here.
    """
    m = len(hull)
    ix = sum(x[h][0] for h in hull) / m  # numpy's mean over axis 0 adds the rows in order
    iy = sum(x[h][1] for h in hull) / m
    tol = GEOMETRY_TOL * scale**2
    bound = [v / math.sqrt(1.0 + v * v) + GEOMETRY_TOL for v in mu]
    for e in range(m):
        a, b = x[hull[e]], x[hull[(e + 1) % m]]
        a0, a1, a2 = a
        u0, u1, u2 = b[0] - a0, b[1] - a1, b[2] - a2
        turn = u0 * (iy - a1) - u1 * (ix - a0)
        if turn == 0 or turn != turn:
            return False  # sign 0 (or NaN): no side of the edge is the inside
        sigma = 1.0 if turn > 0 else -1.0
        for (p0, p1, p2), (n0, n1, n2), lim in zip(x, n, bound, strict=True):
            r0, r1, r2 = p0 - a0, p1 - a1, p2 - a2
            w0, w1, w2 = u1 * r2 - u2 * r1, u2 * r0 - u0 * r2, u0 * r1 - u1 * r0
            length = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            if length <= tol:
                continue  # no torque about the edge's own line
            if not sigma * (w0 * n0 + w1 * n1 + w2 * n2) / length > lim:
                return False
    return True


def support_hull(positions: FloatArray, centroid: FloatArray, scale: float) -> NDArray[np.intp] | None:
    """Indices of the support polygon's vertices, counter-clockwise; None if it has no interior.

    Examples
    --------
    >>> x = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0.5, 0.2, 0]])
    >>> support_hull(x, x.mean(axis=0), 1.0).tolist()
    [0, 2, 1]
    """
    k = positions.shape[0]
    if k < 3:
        return None
    p = ((positions[:, :2] - centroid[:2]) / scale).tolist()
    order = sorted(range(k), key=lambda i: (p[i][0], p[i][1]))

    def turn(o: int, a: int, b: int) -> float:
        return float((p[a][0] - p[o][0]) * (p[b][1] - p[o][1]) - (p[a][1] - p[o][1]) * (p[b][0] - p[o][0]))

    lower: list[int] = []
    upper: list[int] = []
    for i in order:  # Andrew's monotone chain: small k, plain floats beat Qhull's set-up
        while len(lower) >= 2 and turn(lower[-2], lower[-1], i) <= 1e-15:
            lower.pop()
        lower.append(i)
    for i in reversed(order):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], i) <= 1e-15:
            upper.pop()
        upper.append(i)
    ring = lower[:-1] + upper[:-1]
    if len(ring) < 3:
        return None
    area = 0.5 * sum(p[ring[m - 1]][0] * p[ring[m]][1] - p[ring[m]][0] * p[ring[m - 1]][1] for m in range(len(ring)))
    if area <= GEOMETRY_TOL:
        return None
    return np.array(ring, dtype=np.intp)


def support_polygon_of(positions: FloatArray, hull: NDArray[np.intp] | None) -> FloatArray:
    r"""The support polygon :math:`\tilde\Pi`: hull of the projected contacts, CCW, shape ``(m, 2)``.

    With fewer than three non-collinear projections (``hull`` is ``None``) it is the extreme
    points (a point or a segment's two end points).

    Examples
    --------
    >>> x = np.array([[0, 0, 0], [2, 0, 1], [1, 0, 0.0]])
    >>> support_polygon_of(x, None).tolist()
    [[0.0, 0.0], [2.0, 0.0]]
    """
    p = positions[:, :2]
    if hull is not None:
        return np.asarray(p[hull])
    d = p - p.mean(axis=0)
    if np.max(np.abs(d)) <= 1e-12 * max(1.0, float(np.max(np.abs(p)))):
        return np.asarray(p[:1])
    u = np.linalg.svd(d, full_matrices=False)[2][0]
    proj = d @ u
    return np.asarray(p[[int(np.argmin(proj)), int(np.argmax(proj))]])
