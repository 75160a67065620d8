r"""No interior at the tolerance: the segment or point that stands for a thin region, and its distance.

A region whose polygon is no wider than the tolerance is answered as ``degenerate``: a segment, or a
point when that segment is no longer than the tolerance. The stand-in moves the answer away from
the polygon, so the certified bound grows by the exact Hausdorff distance between the two: the
stand-in lies within the polygon's distance plus that of R~.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solver.certified import CertifiedRegion
from solver.polygon import canonical_polygon, hausdorff, narrowest_strip, wider_than

__all__ = ["stand_in", "mark_degenerate"]

FloatArray = NDArray[np.float64]


def stand_in(poly: FloatArray, tol: float) -> tuple[FloatArray, float]:
    r"""The segment (or point) that stands for a convex polygon, and its Hausdorff distance from it.

    The segment runs along the centre line of the polygon's narrowest strip (width *w*, between
    its extreme projections along the strip): every point of the polygon lies within *w*/2 of
    it, and every point of it within *w*/2 of the polygon (the polygon crosses the strip there),
    so the distance is at most *w*/2. A segment no longer than ``tol`` gives its midpoint.

    Examples
    --------
    >>> seg, d = stand_in(np.array([[0, 0], [4, 0], [4, 0.2], [0, 0.2]]), 0.5)
    >>> seg.round(12).tolist(), round(d, 12)
    ([[0.0, 0.1], [4.0, 0.1]], 0.1)
    >>> stand_in(np.array([[0, 0], [0.2, 0], [0.1, 0.1]]), 0.5)[0].round(12).tolist()
    [[0.1, 0.05]]
    """
    pts = canonical_polygon(poly)
    if len(pts) >= 3:
        w, base, u = narrowest_strip(pts)
        centre = base + 0.5 * w * np.array((-u[1], u[0]))  # the polygon lies to the edge's left
        along = (pts - base) @ u
        ends = np.array([centre + along.min() * u, centre + along.max() * u])
    else:
        ends = pts
    if len(ends) == 2 and float(np.hypot(*(ends[1] - ends[0]))) <= tol:
        ends = ends.mean(axis=0, keepdims=True)
    ends = canonical_polygon(ends) if len(ends) == 2 else ends
    return ends, hausdorff(pts, ends)[0] if len(pts) else 0.0


def mark_degenerate(region: CertifiedRegion) -> bool:
    """Answer a bounded region no wider than its tolerance as ``degenerate``: its :func:`stand_in`, the bound grown.

    Returns whether it did. ``converged`` is set again from the grown bound, with a warning when
    the stand-in takes it past the tolerance.
    """
    tol = region.tolerance
    if region.status != "bounded" or wider_than(region.polygon, tol):
        return False
    ends, dist = stand_in(region.polygon, tol)
    region.status = "degenerate"
    region.polygon = np.asarray(ends)
    was = region.converged
    region.hausdorff_bound += dist
    region.converged = region.converged and region.hausdorff_bound <= tol
    if was and not region.converged:
        region.warnings.append(
            f"the region is thinner than the tolerance {tol:.3g} m; the {'point' if len(ends) == 1 else 'segment'} "
            f"that stands for it lies {dist:.3g} m from its polygon, which takes the bound to "
            f"{region.hausdorff_bound:.3g} m")
    return True
