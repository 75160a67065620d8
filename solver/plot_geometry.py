r"""The geometry drawn on the top view: projected friction cones and the COM's margin.

The horizontal projection of a contact's cone :math:`\mathcal C_i` is the whole plane for a
quasi-flat contact and otherwise a planar sector about the projected normal; the margin of a
centre of mass is its signed distance to the region's boundary. Both are plain numbers, drawn by
:mod:`solver.plot_layers` and given to the web page.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["com_margin", "projected_cone"]


def projected_cone(normal: Sequence[float], mu: float) -> tuple[float, float] | None:
    r"""The horizontal projection of the friction cone :math:`\{f : \|f_t\| \le \mu\, f\cdot n\}`.

    A cone of half-angle :math:`\alpha = \arctan\mu` about a unit axis at angle :math:`\gamma`
    from the vertical projects onto the whole plane when it contains :math:`\pm e`
    (:math:`\alpha \ge \gamma` or :math:`\alpha \ge \pi - \gamma`); otherwise onto the sector about
    the projected normal whose half-angle :math:`\beta` comes from the vertical planes tangent to
    the cone: :math:`\sin\beta = \sin\alpha / \sin\gamma`.

    Parameters
    ----------
    normal
        Contact normal (any non-zero length).
    mu
        Friction coefficient.

    Returns
    -------
    tuple of float or None
        ``(centre, half_angle)`` in radians, or ``None`` when the projection is the whole plane.

    Examples
    --------
    >>> projected_cone([0, 0, 1], 0.5) is None
    True
    >>> c, b = projected_cone([1, 0, 0], 1.0)   # vertical wall, mu = 1: a 90-degree sector
    >>> round(math.degrees(c), 6), round(math.degrees(b), 6)
    (0.0, 45.0)
    """
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    alpha = math.atan(float(mu))
    gamma = math.acos(max(-1.0, min(1.0, float(n[2]))))
    horiz = math.hypot(float(n[0]), float(n[1]))
    if alpha >= gamma - 1e-12 or alpha >= math.pi - gamma - 1e-12 or horiz <= 1e-12:
        return None
    beta = math.asin(min(1.0, math.sin(alpha) / math.sin(gamma)))
    return math.atan2(float(n[1]), float(n[0])), beta


def com_margin(polygon: Any, com: Any) -> float:
    """Signed distance (m) from a COM to the boundary of a convex polygon: positive inside.

    Examples
    --------
    >>> square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    >>> com_margin(square, [0.25, 0.5]), com_margin(square, [2, 0.5])
    (0.25, -1.0)
    """
    from shapely.geometry import Point, Polygon

    p = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    pt = Point(float(com[0]), float(com[1]))
    if len(p) < 3:
        return -float(min(math.hypot(*(q - np.asarray(com[:2], dtype=float))) for q in p)) if len(p) else -math.inf
    poly = Polygon(p)
    d = float(poly.exterior.distance(pt))
    return d if poly.contains(pt) else -d
