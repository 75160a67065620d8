r"""Balancing forces anywhere in a certified polygon, from the forces at its corners: no solve.

The equilibrium conditions are linear in the forces and the COM together:
:math:`\sum_i f_i = (0, 0, w)` and :math:`\sum_i x_i \times f_i = w\,(\tilde x_y, -\tilde x_x, 0)`.
So if forces :math:`F^j` hold the body with its COM at :math:`p_j` and
:math:`\tilde x = \sum_j \lambda_j p_j` with :math:`\lambda_j \ge 0`, :math:`\sum_j \lambda_j = 1`,
then :math:`\sum_j \lambda_j F^j` holds it at :math:`\tilde x`; and each contact's force stays in
its cone, since the cone is convex. The corners of a region's inner polygon are support points,
each with the forces its support query found, so every COM inside the polygon has balancing forces
by a convex combination of at most three of them (the triangle of a fan from the first corner).

The residuals of a convex combination are at most the largest of its corners' (both the equilibrium
residual and the cone violation :math:`\|f_t\| - \mu f\cdot n` are convex in the forces), so the
corners' forces are checked once, when the table is built (:meth:`CornerForces.of`), and a table
with any corner over :data:`CHECK_TOL` is not built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solver.certified import CertifiedRegion
from solver.contact_state import STATE_NAMES, row_states
from solver.stance import Stance

__all__ = ["CHECK_TOL", "CornerForces"]

FloatArray = NDArray[np.float64]

#: Largest residual a corner's forces may have, in weights (force balance, cone violation) and
#: weight x stance scale (moments): Clarabel's answers are feasible to ~1e-8 of those units.
CHECK_TOL = 1e-7
#: A COM whose barycentric weights fall below this is treated as outside the fan (rounding only).
_LAMBDA_TOL = 1e-9


def _residuals(stance: Stance, points: FloatArray, forces: FloatArray) -> FloatArray:
    """Per corner, the largest equilibrium residual and cone violation, in weights (and stance scales)."""
    w, x, n, mu = stance.weight, stance.positions, stance.normals, stance.mu
    f = forces / w  # (m, k, 3) in weights
    balance = np.abs(f.sum(axis=1) - (0.0, 0.0, 1.0)).max(axis=1)
    moment = np.cross(x[None], f).sum(axis=1)  # sum x_i x f_i = (y, -x, 0) of the COM, in weights
    target = np.stack((points[:, 1], -points[:, 0], np.zeros(len(points))), axis=1)
    moments = np.abs(moment - target).max(axis=1) / stance.scale
    fn = np.einsum("mkj,kj->mk", f, n)
    ft = np.linalg.norm(f - fn[..., None] * n, axis=2)
    cone = np.maximum(ft - mu * fn, -fn).max(axis=1)
    return np.asarray(np.maximum(np.maximum(balance, moments), cone))


@dataclass(frozen=True)
class CornerForces:
    r"""The corners of a convex polygon with checked balancing forces at each.

    Attributes
    ----------
    corners
        ``(m, 2)`` corners (m), counter-clockwise.
    forces
        ``(m, k, 3)`` forces (N) that hold the body with its COM at each corner.

    Examples
    --------
    >>> from solver.refine import support_region
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5, weight=10.0)
    >>> table = CornerForces.of(support_region(st), st)
    >>> f, states = table.at(0.25, 0.25)
    >>> f.sum(axis=0).round(9).tolist(), f[:, 2].round(9).tolist(), states
    ([0.0, 0.0, 10.0], [5.0, 2.5, 2.5], ['sticking', 'sticking', 'sticking'])
    >>> table.at(0.8, 0.8) is None  # outside the polygon
    True
    """

    corners: FloatArray
    forces: FloatArray
    # read by at(): corners less the first and forces flat as plain floats, then normals, mu, the weight
    # and the stance's scale
    _w: tuple[list[float], list[float], list[list[float]], FloatArray, FloatArray, float, float]

    @classmethod
    def of(cls, region: CertifiedRegion, stance: Stance) -> CornerForces | None:
        """The table of a region's inner polygon, or ``None`` (no interior, a corner without checked forces).

        Each corner of :attr:`~solver.certified.CertifiedRegion.polygon` is a ring point; its forces are
        the ring's (bit-identical points).
        """
        ring, poly = region.ring, region.polygon
        if ring is None or region.status not in ("bounded", "unbounded") or len(poly) < 3:
            return None
        index = {(x, y): i for i, (x, y) in reversed(list(enumerate(ring.points.tolist())))}
        rows = [index.get((x, y)) for x, y in poly.tolist()]
        if any(r is None for r in rows):
            return None
        forces = ring.forces[np.array(rows, dtype=np.intp)]
        if not np.all(np.isfinite(forces)) or float(_residuals(stance, poly, forces).max()) > CHECK_TOL:
            return None
        flat = forces.reshape(len(poly), -1).tolist()
        wx, wy = (poly[1:] - poly[0]).T.tolist()
        return cls(poly.copy(), forces.copy(), (wx, wy, flat, stance.normals, stance.mu, stance.weight, stance.scale))

    @property
    def nbytes(self) -> int:
        """Approximate memory held (the arrays and their plain-float copies)."""
        return int(self.corners.nbytes + self.forces.nbytes) * 4

    def at(self, x: float, y: float) -> tuple[FloatArray, list[str]] | None:
        r"""Forces (N), ``(k, 3)``, that hold the body with its COM at ``(x, y)``, and each contact's state; ``None`` outside.

        The triangle of the fan from the first corner that holds the point is found by bisection
        on the corners' angles about it (the polygon is convex); the forces are the barycentric
        combination of its three corners' forces. The states are
        :func:`~solver.contact_state.row_states` of them (plain floats for one row, as
        :func:`~solver.contact_state.contact_states` would give them).
        """
        wx, wy, flat, normals, mu, weight, scale = self._w
        cx, cy = x - float(self.corners[0, 0]), y - float(self.corners[0, 1])
        lo, hi = 0, len(wx) - 1  # the point lies between fan edges lo and hi: cross(w_lo, c) >= 0 >= cross(w_hi, c)
        if wx[lo] * cy - wy[lo] * cx < 0 or wx[hi] * cy - wy[hi] * cx > 0:
            return None
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if wx[mid] * cy - wy[mid] * cx >= 0:
                lo = mid
            else:
                hi = mid
        ax, ay, bx, by = wx[lo], wy[lo], wx[hi], wy[hi]
        det = ax * by - ay * bx
        if not det > 0:
            return None
        a = (cx * by - cy * bx) / det
        b = (ax * cy - ay * cx) / det
        c = 1.0 - a - b
        if min(a, b, c) < -_LAMBDA_TOL or not math.isfinite(c):
            return None
        a, b, c = max(a, 0.0), max(b, 0.0), max(c, 0.0)
        s = a + b + c
        # The blend holds the body at the blend of the corners, which is (x, y) only when the weights
        # are accurate: in a sliver of a fan (det near zero) rounding moves it along the sliver.
        if math.hypot((a * ax + b * bx) / s - cx, (a * ay + b * by) / s - cy) > CHECK_TOL * scale:
            return None
        f0, fa, fb = flat[0], flat[lo + 1], flat[hi + 1]
        mix = [(c * u + a * v + b * t) / s for u, v, t in zip(f0, fa, fb, strict=True)]
        codes = row_states([[v / weight for v in mix]], normals, mu, 0)[0]
        states = [STATE_NAMES[c] for c in codes]
        return np.array(mix).reshape(-1, 3), states
