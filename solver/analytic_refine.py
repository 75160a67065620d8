r"""Refinement of the analytic boundary: new type-3 points where a hull edge's certified gap is too large.

Each open edge whose ends lie on one triplet's type-3 curve is split along the curve: interpolated
angles projected onto it (:meth:`Type3Curve.project`); where the COM moves much faster in angle space
at one end than at the other, steps along the curve's tangent a COM distance at a time; at a junction
or a missed branch, every curve point at interpolated values of an angle both ends know
(:meth:`Type3Curve.sample_at`). A bridge between two triplets' regions walks each curve towards it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.analytic_hull import Hull, pair
from solver.analytic_pieces import Curves, Piece, type3_piece
from solver.analytic_type3 import Type3Curve

__all__ = ["ATTEMPTS", "MAX_SPLIT", "arc_pieces", "projected", "refine"]

FloatArray = NDArray[np.float64]
#: Most pieces one arc is split into per round.
MAX_SPLIT = 24
#: Tries at one edge (even split, then guesses crowded towards the ends).
ATTEMPTS = 3
#: Gap over chord past which a two-piece split takes three (see :func:`refine`).
_TIGHT = 0.01
#: Offsets (rad) from a segment end's angles at which a bridge looks for its triplet's curve.
_NEAR = np.concatenate([-0.5 ** np.arange(1, 14), 0.5 ** np.arange(1, 14)])


def arc_pieces(gap: float, target: float, cap: int = MAX_SPLIT) -> int:
    r"""Pieces to split an arc into so that its gap falls to ``target``, between 2 and ``cap``.

    A chord's gap falls with the square of its angular width, so :math:`n` equal pieces leave
    :math:`\text{gap}/n^2`: :math:`n = \lceil 1.2\sqrt{\text{gap}/\text{target}}\rceil` (20% spare, the
    arc is not a circle).
    """
    return int(min(cap, max(2, math.ceil(1.2 * math.sqrt(gap / target)))))


def refine(flat: dict[str, Any], hull: Hull, todo: list[int], target: float, curves: Curves,
            tried: dict[tuple[int, int], int], k: int) -> list[Piece]:
    r"""New type-3 points on the arcs of the edges ``todo``, by interpolated angles projected onto the curve.

    An edge is refined when both ends carry angles of the same triplet's curve (type-3 points,
    type-2 end points, type-1 end points with the lifted contact's angle where the curve meets
    the end, :func:`_lifted`); the arc is split into :math:`\lceil 1.2\sqrt{\text{gap}/\text{tol}}\rceil` pieces.
    """
    phi, trip = flat["phi"], flat["triplet"]
    guesses: dict[int, list[FloatArray]] = {}
    values: dict[int, list[list[FloatArray]]] = {}
    walks: dict[int, list[tuple[int, FloatArray, FloatArray]]] = {}
    for j in todo:
        ra, rb = pair(hull, j, flat)
        attempt = tried.get((ra, rb), 0)
        if attempt >= ATTEMPTS or (trip[ra] < 0 and trip[rb] < 0):
            continue
        tried[(ra, rb)] = attempt + 1
        a, b = phi[ra], phi[rb]
        if trip[ra] != trip[rb]:  # a bridge between two triplets' regions: walk each curve towards it
            # Every triplet with a row at either end: at a corner several triplets' segments end,
            # and the one whose curve leaves it outside the bridge need not be the one the ring shows.
            m = len(hull.vertex_rows)
            ends = []
            for side, other, away in ((j, rb, j - 1), ((j + 1) % m, ra, (j + 2) % m)):
                seen: set[tuple[int, int]] = set()
                for start in [ra if other == rb else rb, *hull.vertex_rows[side]]:
                    key = (int(trip[start]), int(flat["kind"][start]))
                    if key not in seen:
                        seen.add(key)
                        ends.append((start, other, hull.vertex_rows[away]))
            for start, end, behind in ends:
                if flat["kind"][start] == 3:
                    chord = flat["points"][end] - flat["points"][start]
                    dist = np.asarray(float(np.hypot(*chord)) * 0.5 ** np.arange(2, 16), dtype=np.float64)
                    walks.setdefault(int(trip[start]), []).append((start, chord, _aimed(flat, start, chord, behind, dist)))
                elif trip[start] >= 0:
                    # A segment's end (no tangent to walk along) where the triplet's curve may
                    # leave the segment: curve points at angles ever closer to the end's own.
                    per_axis = values.setdefault(int(trip[start]), [[], [], []])
                    for ax in np.flatnonzero(np.isfinite(phi[start])).tolist():
                        per_axis[ax].append(phi[start, ax] + _NEAR)
            continue
        a, b = _lifted(flat, curves, ra, rb, a), _lifted(flat, curves, rb, ra, b)
        both = np.isfinite(a) & np.isfinite(b)
        if not np.any(both):
            continue
        gap = float(hull.edge_gap[j])
        # An edge with no certificate (an end without a supporting normal: a tight turn of the curve
        # the samples stepped over) gets the most pieces: its arc's length in angles is unknown.
        pieces = MAX_SPLIT if not math.isfinite(gap) else arc_pieces(gap, target)
        if pieces == 2 and gap > _TIGHT * math.hypot(*(flat["points"][rb] - flat["points"][ra]).tolist()):
            # Two pieces put one guess at the arc's middle in angles. Where the arc turns tightly
            # (a gap over 1% of its chord: a circular arc turning 0.08 rad) that guess lies farthest from
            # the curve and its projection fails (uneven6), and the edge waits a round for its
            # retry; three put two guesses nearer the ends (and leave a ninth of the gap).
            pieces = 3
        # A retry means the split did not follow the arc: even steps in an angle are uneven along an
        # arc the angle parametrises badly (the bulge past the chord may sit in a small range of it).
        pieces = min(MAX_SPLIT, max(pieces, 4 << attempt)) if attempt else pieces
        frac = np.arange(1, pieces)[:, None] / pieces
        delta = (b - a + np.pi) % (2 * np.pi) - np.pi
        t = int(trip[ra])
        va, vb = flat["speed"][ra], flat["speed"][rb]
        even = bool(np.isfinite(va) and np.isfinite(vb) and 0.25 <= va / vb <= 4.0)
        if attempt == 0 and np.all(both):  # two points of the curve: interpolate, then project
            guesses.setdefault(t, []).append(a + frac * delta)
            if even:
                continue
        # Where the COM moves much faster in angle space at one end than at the other, interpolated
        # angles bunch up at the slow end: also step along the curve's tangent from each end that is
        # a curve point, a COM distance at a time ...
        for start, end in ((ra, rb), (rb, ra)):
            if flat["kind"][start] == 3:
                chord = flat["points"][end] - flat["points"][start]
                steps = np.concatenate([frac[:, 0], 0.5 ** np.arange(2, 6)])  # short steps are accurate
                if flat["kind"][end] == 1 and math.isfinite(gap):
                    # At a tipping segment's end the arc often meets it at a corner, where the gap
                    # shrinks only linearly with the last chord: halve towards it down to gap / target.
                    halves = max(6, math.ceil(math.log2(gap / target)) + 3)
                    steps = np.concatenate([steps, 1.0 - 0.5 ** np.arange(2, halves)])
                walks.setdefault(t, []).append((start, chord, steps * float(np.hypot(*chord)) / max(attempt, 1)))
        if attempt == 0 and np.all(both):
            continue
        # ... and, at a junction or a missed branch, every curve point at interpolated values of an
        # angle both ends know.
        # Along the angle that changes most; on a retry or an uncertified edge along every such
        # angle: one parametrisation may lose the arc (close root pairs, a branch nearly constant
        # in it) where another finds it.
        per_axis = values.setdefault(t, [[], [], []])
        axes = np.flatnonzero(both & (np.abs(delta) > 1e-9)).tolist()
        if attempt == 0 and math.isfinite(gap):
            axes = [int(np.argmax(np.where(both, np.abs(delta), -1.0)))]
        for ax in axes:
            per_axis[ax].append(a[ax] + frac[:, 0] * delta[ax])
    out: list[Piece] = []
    for t, todo_walks in walks.items():
        _walk(flat, todo_walks, guesses.setdefault(t, []))
    for t in sorted(set(guesses) | set(values)):
        cur, idx = curves[t]
        parts = []
        if t in guesses:
            parts.append(projected(cur, np.concatenate(guesses[t])))
        if t in values:
            parts.append(cur.sample_at([np.concatenate(v) if v else np.zeros(0) for v in values[t]]))
        piece = type3_piece(cur, np.concatenate(parts), idx, k, t)
        if piece is not None:
            out.append(piece)
    return out


def projected(cur: Type3Curve, guesses: FloatArray) -> FloatArray:
    r"""The curve points that guesses ``(n, 3)`` project onto (:meth:`Type3Curve.project`), those that converged.

    A guess far off the curve (a tight turn the interpolation cuts across, uneven6) may still be
    stepping when :meth:`~Type3Curve.project`'s three steps run out, and is refused: such rows
    (finite, refused) are projected once more from where they stopped, three more steps.
    """
    phi, ok = cur.project(guesses)
    again = np.flatnonzero(~ok & np.all(np.isfinite(phi), axis=1))
    if len(again):
        phi[again], ok[again] = cur.project(phi[again])
    return phi[ok]


def _lifted(flat: dict[str, Any], curves: Curves, row: int, other: int, phi: FloatArray) -> FloatArray:
    r"""``phi`` of ``row`` with a tipping segment's lifted contact's angle where the curve meets the end.

    A type-1 end carries no angle for its lifted contact *l* (no force), yet the triplet's type-3
    curve passes through it at the roots of :math:`G(\phi_l) = 0`
    (:meth:`Type3Curve.lifted_angles`): the one nearest ``other``'s angle of *l* (the arc's far end)
    makes the end a point of the arc, so that it can be interpolated along and, on a retry,
    sampled at values of :math:`\phi_l`: near such an end the sliding contacts' angles parametrise
    the arc badly (fixing one, the other's roots come in close pairs that the root grid misses).
    """
    lost = np.flatnonzero(np.isnan(phi))
    if (flat["kind"][row] != 1 or flat["triplet"][row] < 0 or len(lost) != 1
            or not math.isfinite(float(flat["phi"][other, lost[0]]))):
        return phi
    ax = int(lost[0])
    roots = curves[int(flat["triplet"][row])][0].lifted_angles(phi, ax)
    if not len(roots):
        return phi
    want = float(flat["phi"][other, ax])
    off = (roots - want + np.pi) % (2 * np.pi) - np.pi
    out = phi.copy()
    out[ax] = want + float(off[np.argmin(np.abs(off))])
    return out


def _aimed(flat: dict[str, Any], start: int, chord: FloatArray, behind: list[int], dist: FloatArray) -> FloatArray:
    r"""``dist`` and the COM distances at which the curve's normal should turn to the bridge's.

    The bridge touches the curve where the curve's normal is the chord's own: from ``start`` that
    is a turn :math:`\theta` away, at a curvature :math:`\kappa` estimated from the row of the
    same curve at the hull vertex ``behind`` it; the distance is about :math:`\theta/\kappa`.
    Where the curve turns tightly at its end, the halving steps of ``dist`` stop short of it.
    """
    n0 = flat["normals"][start]
    length = math.hypot(float(chord[0]), float(chord[1]))
    turn = abs(math.asin(max(-1.0, min(1.0, float(n0[0] * chord[0] + n0[1] * chord[1]) / length))))
    for r in behind:
        if flat["kind"][r] == 3 and flat["triplet"][r] == flat["triplet"][start]:
            n1, step = flat["normals"][r], math.hypot(*(flat["points"][r] - flat["points"][start]))
            bend = abs(math.asin(max(-1.0, min(1.0, float(n0[0] * n1[1] - n0[1] * n1[0])))))
            if bend > 0 and step > 0 and math.isfinite(turn):
                aim = min(length, turn * step / bend)
                return np.concatenate([dist, aim * np.array([0.5, 0.8, 1.0, 1.25, 2.0])])
    return dist


def _walk(flat: dict[str, Any], walks: list[tuple[int, FloatArray, FloatArray]], guesses: list[FloatArray]) -> None:
    """Guesses along the curve's tangent at each start row, the COM moving ``dist`` towards ``chord``'s side.

    The tangents are the ones the start rows were made with (:meth:`Type3Curve.evaluate`).
    """
    rows = [w[0] for w in walks]
    phi, tphi, dx = flat["phi"][rows], flat["tphi"][rows], flat["dcom"][rows]
    speed = np.hypot(dx[:, 0], dx[:, 1])
    for (_, chord, dist), p0, tp, d, v in zip(walks, phi, tphi, dx, speed.tolist(), strict=True):
        if v > 0 and math.isfinite(v):
            sign = 1.0 if float(d @ chord) >= 0 else -1.0
            guesses.append(p0 + sign * (dist / v)[:, None] * tp)
