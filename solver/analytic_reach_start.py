r"""The full triplets of the *k* > 3 reach bound: their curve points and the twists' half-planes tight at them.

:func:`solver.analytic_reach.triplet_reach` starts from here: each triplet's coarse samples, the main
refinement's rows on its curve and its tipping segments' ends on the curve (:func:`_start`), and for
every curve point the half-plane of the planar twist tight at it (:func:`_add_lines`,
:func:`~solver.analytic_outer.curve_lines`), which holds the triplet's whole region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from solver.analytic_batch import evaluate_many, sample_many
from solver.analytic_outer import TripletOuter, curve_lines
from solver.analytic_pieces import Curves, frame
from solver.stance import Stance

__all__: list[str] = []  # the state of solver.analytic_reach

FloatArray = NDArray[np.float64]
#: A line within this of its own point (relative to its size) is kept. Lines tight at boundary points
#: pass through them to ~1e-12, but a point projected onto the curve to 1e-9 rad near a corner can be
#: off by more (a threshold of 1e-9 left seed 11 #54 at 78 tolerances); the lines of points inside the
#: region pass at 0.1-0.5 of their size.
_TIGHT = 1e-3


@dataclass
class _Triplet:
    rec: TripletOuter
    x: FloatArray  # (3, 3) normalised contacts
    n: FloatArray
    s: FloatArray
    t: FloatArray
    mu: FloatArray
    n_o: FloatArray
    phi: FloatArray  # (r, 3) curve points (angles) ...
    points: FloatArray  # (r, 2) ... their COM points ...
    lines: FloatArray  # (r, 3) ... and their twists' half-planes
    depth: FloatArray = field(default_factory=lambda: np.zeros(0))  # (r,) each point's distance beyond the polygon
    tried: dict[tuple[int, int], int] = field(default_factory=dict)
    reach: float = math.inf
    done: bool = False


def _start(st: Stance, recs: list[TripletOuter], curves: Curves, flat: dict[str, FloatArray],
           samples: int) -> list[_Triplet]:
    """The triplets' curve points: samples, the main rows on each curve, its segments' ends on the curve.

    All triplets at once: one sampling pass for the curves the main pass left unsampled, one
    evaluation of every triplet's rows (:func:`~solver.analytic_batch.evaluate_many`, the same
    arithmetic as one curve at a time), one pass for the twist lines.
    """
    cur = [curves[rec.curve][0] for rec in recs]
    phi = [rec.phi for rec in recs]
    pts = [rec.points for rec in recs]
    lazy = [u for u, rec in enumerate(recs) if rec.unsampled]  # curves the main pass left alone
    if lazy:
        coarse = [np.concatenate([ph, recs[u].phi]) for u, ph in zip(lazy, sample_many([cur[u] for u in lazy], samples),
                                                                     strict=True)]
        for u, ph, ev in zip(lazy, coarse, evaluate_many([cur[u] for u in lazy], coarse, tangents=False), strict=True):
            phi[u], pts[u] = ph[ev[2]], ev[0][ev[2]]
            recs[u].unsampled = False
    finite = np.all(np.isfinite(flat["phi"]), axis=1)
    tipping = flat["kind"] == 1
    rows_of = []
    for u, rec in enumerate(recs):
        mine = flat["triplet"] == rec.curve
        rows = flat["phi"][mine & finite]  # type-3 rows, type-2 junctions
        ends = cur[u].tip_ends(np.concatenate([rec.tips, flat["phi"][mine & tipping]]))
        rows_of.append(np.concatenate([rows, ends]) if len(ends) else rows)
    more = [u for u, rows in enumerate(rows_of) if len(rows)]
    for u, ev in zip(more, evaluate_many([cur[u] for u in more], [rows_of[u] for u in more], tangents=False),
                     strict=True):
        phi[u], pts[u] = np.concatenate([phi[u], rows_of[u][ev[2]]]), np.concatenate([pts[u], ev[0][ev[2]]])
    trips = []
    for rec, ph, p in zip(recs, phi, pts, strict=True):
        sel = list(rec.idx)
        x = (st.positions[sel] - st.centroid) / st.scale
        trips.append(_Triplet(rec, x, st.normals[sel], st.tangents[0][sel], st.tangents[1][sel], st.mu[sel],
                              frame(x)[2], ph, p, np.zeros((0, 3))))
    _add_lines(trips, [len(tr.phi) for tr in trips])
    return trips


def _add_lines(trips: list[_Triplet], counts: list[int]) -> None:
    r"""The twist lines of each triplet's last ``counts`` curve points, all triplets in one pass.

    Only lines tight at their own point are kept (to :data:`_TIGHT` of their size): there the
    point is a boundary point of the region and the line its supporting line. The others (most
    of a curve's points are not on the region's boundary: :math:`\kappa` of mixed signs) are
    valid too, but far from the region's boundary: leaving them out only widens the polygon.
    """
    if not sum(counts):
        return
    tri = np.repeat(np.arange(len(trips)), counts)

    def stack(name: str) -> FloatArray:
        return np.stack([getattr(tr, name) for tr in trips])[tri]

    phi = np.concatenate([tr.phi[len(tr.phi) - c:] for tr, c in zip(trips, counts, strict=True)])
    pts = np.concatenate([tr.points[len(tr.points) - c:] for tr, c in zip(trips, counts, strict=True)])
    x = stack("x")
    lines = curve_lines(x, stack("n"), stack("s"), stack("t"), stack("mu"), stack("n_o"), phi)
    # The barycentric coordinates of each point in its triangle, then the line's value there.
    a, b = x[:, 1, :2] - x[:, 0, :2], x[:, 2, :2] - x[:, 0, :2]
    d = pts - x[:, 0, :2]
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    l1 = (d[:, 0] * b[:, 1] - d[:, 1] * b[:, 0]) / det
    l2 = (a[:, 0] * d[:, 1] - a[:, 1] * d[:, 0]) / det
    value = lines[:, 0] * (1 - l1 - l2) + lines[:, 1] * l1 + lines[:, 2] * l2
    tight = value <= _TIGHT * np.max(np.abs(lines), axis=1)
    start = 0
    for tr, c in zip(trips, counts, strict=True):
        keep = tight[start:start + c]
        tr.lines = np.concatenate([tr.lines, lines[start:start + c][keep]])
        start += c
