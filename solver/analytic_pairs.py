r"""k > 3: each ordered pair's tipping segment computed once per stance and shared by the triplets that hold it.

A type-1 segment (contacts *i* and *j* loaded, the third lifted) does not depend on the third
contact, so a stance with *k* contacts has at most :math:`k(k-1)` of them, where its
:math:`\binom{k}{3}` triplets ask for three each. :func:`type1_of` gives a triplet the same
candidates as :func:`~solver.analytic_curves.type1_candidates` on its own three contacts, from
one :class:`PairSegment` a pair and one set of read-only arrays a layout (the pair's places in
the triplet).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solver.analytic_curves import Candidate, _angle, _pair_ends

__all__ = ["Layout", "PairSegment", "type1_of"]

FloatArray = NDArray[np.float64]


@dataclass
class PairSegment:
    """One ordered pair's tipping segment (contacts *i*, *j*; the third lifted), shared by every triplet holding it.

    ``ends`` are the forces ``(f_i, f_j)`` at its two ends, ``points`` ``(2, 2)`` the COM there,
    ``fi, fj`` ``(2, 3)`` the same forces as arrays, ``phi`` the angles of :math:`f_i, f_j` in their
    contacts' tangent bases (:func:`_angle`), once asked for. All read-only: every triplet's
    candidate holds the same arrays.
    """

    ends: list[tuple[list[float], list[float]]]
    points: FloatArray
    fi: FloatArray
    fj: FloatArray
    phi: list[tuple[float, float]] | None = None


def _read_only(a: FloatArray) -> FloatArray:
    a.flags.writeable = False
    return a


def _segment(xi: list[float], xj: list[float], ni: list[float], nj: list[float], mui: float, muj: float
             ) -> PairSegment | None:
    r"""The tipping segment of the ordered pair (i, j) as a :class:`PairSegment` (None: it has none).

    The COM at an end is :func:`_com_rows` of the three contacts' forces with the lifted one's zero:
    written ``0.0 + a + b`` (*a*, *b* the pair's moments in order) it is that sum to the bit whatever
    the lifted contact and the pair's places in the triplet: its term is a signed zero, a partial sum
    that starts at +0.0 is never -0.0 under rounding to nearest, and adding a zero to it changes nothing.
    """
    ends = _pair_ends(xi, xj, ni, nj, mui, muj)
    if not ends:
        return None
    (x0, y0, z0), (x1, y1, z1) = xi, xj
    pts = np.array([[0.0 + (fi[2] * x0 - fi[0] * z0) + (fj[2] * x1 - fj[0] * z1),
                     0.0 + (fi[2] * y0 - fi[1] * z0) + (fj[2] * y1 - fj[1] * z1)] for fi, fj in ends])
    return PairSegment(ends, _read_only(pts), _read_only(np.array([fi for fi, _ in ends])),
                       _read_only(np.array([fj for _, fj in ends])))


#: A tipping segment's candidate arrays in a triplet's layout: forces, angles (None: not asked) and states.
Layout = tuple[FloatArray, FloatArray | None, tuple[str, str, str]]


def type1_of(x: FloatArray, n: FloatArray, mu: FloatArray, s: FloatArray, t: FloatArray, idx: tuple[int, int, int],
             curve0: int, memo: dict[tuple[int, int], PairSegment | None],
             layouts: dict[tuple[int, int, int, bool], Layout], only: tuple[int, ...] = (0, 1, 2),
             angles: bool = True) -> list[Candidate]:
    """:func:`type1_candidates` of the triplet ``idx`` of a larger stance, from the stance's arrays ``x, n, mu, s, t``.

    The same candidates (the memo's :class:`PairSegment`), with the triplet's rows read only where a
    pair's segment is new, and each segment's arrays in the triplet's layout (the pair's places, with
    or without ``angles``) built once per stance in ``layouts``: read-only, shared by the triplets
    that hold the pair in the same places.
    """
    out: list[Candidate] = []
    for p, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        if p not in only:
            continue
        gi, gj = idx[i], idx[j]
        if (gi, gj) in memo:
            seg = memo[gi, gj]
        else:
            seg = memo[gi, gj] = _segment(x[gi].tolist(), x[gj].tolist(), n[gi].tolist(), n[gj].tolist(),
                                          float(mu[gi]), float(mu[gj]))
        if seg is None:
            continue
        lay = layouts.get((gi, gj, i, angles))
        if lay is None:
            forces = np.zeros((len(seg.ends), 3, 3))
            forces[:, i], forces[:, j] = seg.fi, seg.fj
            phi = None
            if angles:
                if seg.phi is None:
                    si, ti, sj, tj = s[gi].tolist(), t[gi].tolist(), s[gj].tolist(), t[gj].tolist()
                    seg.phi = [(_angle(fi, si, ti), _angle(fj, sj, tj)) for fi, fj in seg.ends]
                phi = np.full((len(seg.ends), 3), math.nan)
                phi[:, i], phi[:, j] = [a for a, _ in seg.phi], [b for _, b in seg.phi]
                phi = _read_only(phi)
            states = ["sticking"] * 3
            states[3 - i - j] = "lifted"
            lay = layouts[gi, gj, i, angles] = (_read_only(forces), phi, (states[0], states[1], states[2]))
        out.append(Candidate(1, curve0 + p, seg.points, lay[0], lay[2], lay[1]))
    return out
