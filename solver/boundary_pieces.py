"""The labelled pieces of a boundary ring: consecutive edges of one label merged, counter-clockwise."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from solver.contact_state import STATE_NAMES, Codes

if TYPE_CHECKING:
    from solver.certified import BoundaryRing

__all__ = ["BoundaryPiece", "CLIP", "boundary_pieces"]

FloatArray = NDArray[np.float64]

#: Edge label of a side of the clip box of an unbounded region (types 1-3 are the paper's; 0: none).
CLIP = 4


@dataclass(frozen=True)
class BoundaryPiece:
    """A run of the boundary with one label: its type, the contact states along it and its points.

    ``margin``: on a type-2 piece, the largest margin of its sticking contact's force in its cone
    along it, relative to the force (the ring's ``edge_margin``); NaN elsewhere or when unknown.
    """

    type: int | str | None
    contact_states: tuple[str, ...] | None
    exact: bool
    points: FloatArray
    margin: float = math.nan


def boundary_pieces(ring: BoundaryRing, scale: float, min_length: float = 0.0) -> list[BoundaryPiece]:
    """Merge consecutive edges of one label into pieces, counter-clockwise.

    Untyped edges no longer than ``min_length`` (corner slivers within the tolerance) join the
    piece before them instead of standing alone; zero-length edges are skipped.
    """
    eps = 1e-7 * scale
    n = len(ring)
    p = ring.points
    e = np.concatenate((p[1:], p[:1])) - p
    length = np.hypot(e[:, 0], e[:, 1]).tolist()
    types = ring.edge_type.tolist()
    exact = ring.edge_exact.tolist()
    states = _row_keys(ring.edge_states)
    pts = p.tolist()
    margins = [math.nan] * n if ring.edge_margin is None else ring.edge_margin.tolist()
    pieces: list[list[Any]] = []  # [type, states' key, exact, points, first edge, margin]
    carry: list[float] | None = None
    for i in range(n):
        if length[i] <= eps:
            continue
        t, s, ex = types[i], states[i], exact[i]
        a, b = pts[i], pts[(i + 1) % n]
        if t == 0 and length[i] <= min_length:
            if pieces:
                pieces[-1][3].append(b)
            elif carry is None:
                carry = a
            continue
        if carry is not None:
            a, carry = carry, None
        if pieces and pieces[-1][:3] == [t, s, ex] and (not ex or _collinear(pieces[-1][3], (a, b), eps)):
            pieces[-1][3].append(b)
            pieces[-1][5] = _top(pieces[-1][5], margins[i])
            continue
        if pieces and pieces[-1][3][-1] != a:
            a = pieces[-1][3][-1]  # keep the chain connected across absorbed slivers
        pieces.append([t, s, ex, [a, b], i, margins[i]])
    if len(pieces) > 1 and pieces[0][:3] == pieces[-1][:3] and (
            not pieces[0][2] or _collinear(pieces[-1][3], pieces[0][3][:2], eps)):
        pieces[-1][3].extend(pieces[0][3][1:])
        pieces[-1][5] = _top(pieces[-1][5], pieces[0][5])
        pieces.pop(0)
    out = []
    rows = ring.edge_states.tolist()
    for t, _, ex, points, i, top in pieces:
        label: int | str | None = "clip" if t == CLIP else (t or None)
        s = rows[i]
        names = None if t in (0, CLIP) or min(s, default=-1) < 0 else tuple(STATE_NAMES[c] for c in s)
        out.append(BoundaryPiece(label, names, bool(ex or t == CLIP), np.array(points), top))
    return out


def _top(a: float, b: float) -> float:
    """The larger of two margins, NaN only where both are."""
    return b if a != a or b > a else a


def _row_keys(codes: Codes) -> list[Any]:
    """One hashable key per row of state codes, equal exactly when the rows are (base-4 digits, else tuples)."""
    k = codes.shape[1]
    if k <= 30 and (codes.size == 0 or (int(codes.min()) >= -1 and int(codes.max()) <= 2)):
        keys: list[Any] = ((codes.astype(np.int64) + 1) @ (4 ** np.arange(k, dtype=np.int64))).tolist()
        return keys
    return [tuple(r) for r in codes.tolist()]


def _collinear(run: Any, e2: Any, eps: float) -> bool:
    """Whether the edge ``e2 = ((x, y), (x, y))`` goes on along the line of a straight piece's points ``run``.

    Its last edge and ``e2`` turn by at most 1e-6 rad, or the piece's first point and the far end
    of ``e2`` each lie within ``eps`` of the other's chord through the joint: a junction placed
    on a face a few tens of micrometres from a face point is off that short edge's line by ~1e-6
    rad from rounding alone, and still on the face's line to 1e-10.
    """
    e1 = run[-2:]
    ux, uy = e1[1][0] - e1[0][0], e1[1][1] - e1[0][1]
    vx, vy = e2[1][0] - e2[0][0], e2[1][1] - e2[0][1]
    if abs(ux * vy - uy * vx) <= 1e-6 * math.hypot(ux, uy) * math.hypot(vx, vy):
        return True
    (px, py), (jx, jy), (qx, qy) = run[0], e2[0], e2[1]
    ax, ay, bx, by = jx - px, jy - py, qx - jx, qy - jy  # the piece's chord to the joint, and on to e2's end
    cross = abs(ax * by - ay * bx)
    return bool(cross <= eps * math.hypot(ax, ay) and cross <= eps * math.hypot(bx, by))
