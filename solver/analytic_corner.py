r"""Corners of a triplet's region where its type-3 curve leaves a tipping segment: the curve's normal there.

At a type-1 segment's end the lifted contact's force vanishes; the triplet's type-3 curve (all three
sliding) reaches the same point in the limit :math:`c \to 0` of that contact's multiplier. The region
of the triplet is convex, so at that corner every normal between the segment's and the curve's
supports it. A hull vertex at such a corner often has no normal of its own that supports the hull
(the hull turns there by less than the segment's normal is off); with the curve's normal it has a
cone, and :func:`solver.analytic_hull.hull_ring` takes the hull edges' own normals from it.

The corner's angles: the segment's end knows the two loaded contacts' angles of (5); the curve
points with the first of them fixed (:meth:`Type3Curve.sample_at`) that also match the second, and
where the lifted contact's multiplier is zero, are the corner. Its tangent is in closed form
(:meth:`Type3Curve.evaluate`, also where the forces are not strictly feasible).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.analytic_pieces import Curves

__all__ = ["corner_cones"]

FloatArray = NDArray[np.float64]
#: Match of the second known angle (rad) and size of the lifted contact's multiplier (weights) at a corner.
_MATCH = 1e-7


def corner_cones(flat: dict[str, Any], rows: list[int], outward: FloatArray, curves: Curves) -> None:
    """Fill ``flat["cone"]`` at the type-1 end ``rows``: the outward normal of their triplet's curve at the corner.

    ``outward`` (one per row) is the hull's outward direction at the row's vertex: normals are
    oriented within a quarter turn of it (the hull turns little where a corner needs this). Of
    several curve branches through a corner the one whose normal is nearest the segment's is
    kept: the narrowest cone, a subset of the true one whichever branch bounds the region.
    Rows where no branch reaches the corner keep NaN.
    """
    phi, trip, kind = flat["phi"], flat["triplet"], flat["kind"]
    by_curve: dict[int, list[tuple[int, FloatArray]]] = {}
    for r, out in zip(rows, outward, strict=True):
        known = np.isfinite(phi[r])
        if kind[r] == 1 and trip[r] >= 0 and np.count_nonzero(known) == 2 and np.all(np.isnan(flat["cone"][r])):
            by_curve.setdefault(int(trip[r]), []).append((r, out))
    for t, todo in by_curve.items():
        cur = curves[t][0]
        for r, out in todo:
            a, b = np.flatnonzero(np.isfinite(phi[r])).tolist()
            lifted = 3 - a - b
            # Either known angle fixed: one parametrisation may lose the branch (close roots).
            cand = cur.sample_at([phi[r, i:i + 1] if i != lifted else np.zeros(0) for i in range(3)])
            if len(cand) == 0:
                continue
            off = np.abs((cand[:, [a, b]] - phi[r, [a, b]] + np.pi) % (2 * np.pi) - np.pi).max(axis=1)
            cand = cand[off <= _MATCH]
            if len(cand) == 0:
                continue
            trig = np.stack([np.cos(cand), np.sin(cand), np.ones_like(cand)], axis=2)  # (n, contact, 3)
            u = np.einsum("ijk,nik->nij", cur.u_mat, trig)  # (n, contact, xyz)
            with np.errstate(invalid="ignore", divide="ignore"):
                c = np.linalg.solve(u.transpose(0, 2, 1), np.tile([[0.0], [0.0], [1.0]], (len(cand), 1, 1)))[:, :, 0]
            loaded = [i for i in range(3) if i != lifted]
            ok = (np.abs(c[:, lifted]) <= _MATCH) & np.all(c[:, loaded] > 0, axis=1)
            if not np.any(ok):
                continue
            _, _, _, _, dx = cur.evaluate(cand[ok])
            n3 = np.stack([dx[:, 1], -dx[:, 0]], axis=1) / np.hypot(dx[:, 0], dx[:, 1])[:, None]
            n3 = np.where(((n3 @ out) < 0)[:, None], -n3, n3)
            n1 = flat["normals"][r] * (1.0 if float(flat["normals"][r] @ out) >= 0 else -1.0)
            good = np.all(np.isfinite(n3), axis=1)
            if np.any(good):
                n3 = n3[good]
                flat["cone"][r] = n3[int(np.argmax(n3 @ n1))]
