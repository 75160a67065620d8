r"""Candidate pieces of the analytic boundary: the paper's curves of every triplet, each point with its normal.

A piece is the candidate points of one curve of Corollary IV.3 in the normalised frame of the whole
stance (centroid origin, contacts' spread as unit), with the forces that hold each point (global
contact indices), the contacts' states, the angles of eq. (5) where known, and the outward normal of
the piece: a straight segment's own normal, or the normal of a type-3 curve's tangent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solver.analytic_curves import Candidate, type1_candidates, type2_candidates
from solver.analytic_type3 import Evaluated, Type3Curve
from solver.certified import STATE_NAMES
from solver.stance import Stance

__all__ = ["Piece", "Curves", "frame", "segment_piece", "straight_pieces", "triplet_pieces", "type3_piece"]

FloatArray = NDArray[np.float64]
#: The type-3 curves found so far, each with the global contacts of its triplet.
Curves = list[tuple[Type3Curve, tuple[int, ...]]]
_CODE = {name: i for i, name in enumerate(STATE_NAMES)}


@dataclass
class Piece:
    """Candidate points of one curve, in the normalised frame of the whole stance."""

    kind: int  # 1, 2, 3; 0 for a quasi-flat contact's own point
    curve: int  # straight pieces: an id shared by their two end points; -1 otherwise
    triplet: int  # index of the type-3 curve its angles belong to (-1: none)
    points: FloatArray  # (n, 2)
    forces: FloatArray  # (n, k, 3) in weights
    states: NDArray[np.int8]  # (k,)
    phi: FloatArray | None  # (n, 3) angles of (5) on the triplet's contacts
    normals: FloatArray  # (n, 2) unit, unoriented; NaN where none
    speed: FloatArray | None = None  # (n,) type 3: how fast the COM moves per unit angle along the curve
    tphi: FloatArray | None = None  # (n, 3) type 3: the curve's tangent in angle space ...
    dcom: FloatArray | None = None  # (n, 2) ... and the COM's along it (Type3Curve.evaluate)


def _perp(v: FloatArray) -> FloatArray:
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.stack((v[..., 1], -v[..., 0]), axis=-1) / np.hypot(v[..., 0], v[..., 1])[..., None]
    return np.asarray(n)


def _globalise(c: Candidate, idx: tuple[int, ...], k: int) -> tuple[FloatArray, NDArray[np.int8]]:
    forces = np.zeros((len(c.points), k, 3))
    states = np.zeros(k, np.int8)
    for local, g in enumerate(idx):
        forces[:, g] = c.forces[:, local]
        states[g] = _CODE[c.states[local]]
    return forces, states


def triplet_pieces(st: Stance, idx: tuple[int, int, int], samples: int, curve0: int,
                    curves: Curves) -> list[Piece]:
    """All candidate pieces of the sub-stance ``idx`` (normalised frame of the whole stance)."""
    out = straight_pieces(st, idx, curve0, curves)
    cur = curves[-1][0]
    piece = type3_piece(cur, cur.sample(samples), idx, st.k, len(curves) - 1)
    if piece is not None:
        out.append(piece)
    return out


def straight_pieces(st: Stance, idx: tuple[int, int, int], curve0: int, curves: Curves) -> list[Piece]:
    """The type-1 and type-2 pieces of the sub-stance ``idx``; its type-3 curve is appended to ``curves``."""
    sel = list(idx)
    x = (st.positions[sel] - st.centroid) / st.scale
    n, mu = st.normals[sel], st.mu[sel]
    s, t = st.tangents[0][sel], st.tangents[1][sel]
    m = len(curves)
    curves.append((Type3Curve(x, n, s, t, mu, frame(x)), idx))
    return [segment_piece(c, idx, st.k, m)
            for c in type1_candidates(x, n, mu, curve0, s, t) + type2_candidates(x, n, s, t, mu, curve0 + 10)]


def segment_piece(c: Candidate, idx: tuple[int, ...], k: int, m: int) -> Piece:
    """A straight (type-1 or type-2) candidate as a piece: both end points carry the segment's normal."""
    forces, states = _globalise(c, idx, k)
    nrm = np.broadcast_to(_perp(c.points[-1] - c.points[0]), (len(c.points), 2)).copy()
    return Piece(c.kind, c.curve, m, c.points, forces, states, c.phi, nrm)


def type3_piece(cur: Type3Curve, phi: FloatArray, idx: tuple[int, ...], k: int, m: int,
                evaluated: Evaluated | None = None) -> Piece | None:
    """The feasible curve points among ``phi`` as a type-3 piece of curve ``m``, normals from the tangents.

    ``evaluated`` is :meth:`Type3Curve.evaluate` of ``phi`` when already known (many curves at once).
    """
    pts, f, keep, tphi, dx = cur.evaluate(phi) if evaluated is None else evaluated
    if not np.any(keep):
        return None
    tphi, dx = tphi[keep], dx[keep]
    forces = np.zeros((len(tphi), k, 3))
    forces[:, list(idx)] = f[keep]
    states = np.zeros(k, np.int8)
    states[list(idx)] = _CODE["sliding"]
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.hypot(dx[:, 0], dx[:, 1]) / np.sqrt((tphi * tphi).sum(axis=1))
    return Piece(3, -1, m, pts[keep], forces, states, phi[keep], _perp(dx), speed, tphi, dx)


def frame(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(s_o, t_o, n_o) of the base plane through three points, e . n_o >= 0 (plain floats: tiny)."""
    (p0, p1, p2), (q0, q1, q2), (r0, r1, r2) = x.tolist()
    a0, a1, a2, b0, b1, b2 = q0 - p0, q1 - p1, q2 - p2, r0 - p0, r1 - p1, r2 - p2
    n0, n1, n2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if n2 < 0:
        nn = -nn
    n0, n1, n2 = n0 / nn, n1 / nn, n2 / nn
    e0, e1 = (1.0, 0.0) if abs(n0) < 0.9 else (0.0, 1.0)
    d = e0 * n0 + e1 * n1
    s0, s1, s2 = e0 - d * n0, e1 - d * n1, -d * n2
    ns = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    s0, s1, s2 = s0 / ns, s1 / ns, s2 / ns
    return (np.array([s0, s1, s2]), np.array([n1 * s2 - n2 * s1, n2 * s0 - n0 * s2, n0 * s1 - n1 * s0]),
            np.array([n0, n1, n2]))
