r"""Boundary types of :math:`\tilde{\mathcal R}` from the contact states of support points.

Or & Rimon (Corollary IV.3 and the discussion after it) name three kinds of boundary curve of a
3-contact tame stance by the imminent motion:

* type 1 -- one force zero, two non-zero (tipping about two contacts);
* type 2 -- three non-zero forces, two on their cone boundaries (sliding at two, rolling about
  the third);
* type 3 -- three non-zero forces, all on their cone boundaries (sliding at all three).

For *k* > 3 contacts the same types are read off the count of non-zero and sliding forces
(section VI: boundary points have at most three non-zero critical forces); anything else
(e.g. four contacts sliding at once) has no type.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from solver.socp import ContactState, SupportResult
from solver.util import round_fixed

__all__ = ["boundary_type", "boundary_pieces"]


def boundary_type(states: Sequence[ContactState]) -> int | None:
    """The paper's boundary type for one support point's contact states, or ``None``.

    Examples
    --------
    >>> L, S, T = ContactState.LIFTED, ContactState.SLIDING, ContactState.STICKING
    >>> boundary_type([L, T, T]), boundary_type([S, S, T]), boundary_type([S, S, S]), boundary_type([L, L, T])
    (1, 2, 3, None)
    """
    states = tuple(states)
    nonzero = len(states) - states.count(ContactState.LIFTED)
    sliding = states.count(ContactState.SLIDING)
    if nonzero == 2:
        return 1
    if nonzero == 3 and sliding == 2:
        return 2
    if nonzero == 3 and sliding == 3:
        return 3
    return None


def _on_box_side(p: Any, q: Any, box: tuple[float, float, float, float], eps: float) -> bool:
    xmin, ymin, xmax, ymax = box
    return bool(
        (abs(p[0] - xmin) <= eps and abs(q[0] - xmin) <= eps)
        or (abs(p[0] - xmax) <= eps and abs(q[0] - xmax) <= eps)
        or (abs(p[1] - ymin) <= eps and abs(q[1] - ymin) <= eps)
        or (abs(p[1] - ymax) <= eps and abs(q[1] - ymax) <= eps)
    )


def boundary_pieces(
    ring: Sequence[SupportResult],
    exact: dict[int, SupportResult | None],
    clip_box: tuple[float, float, float, float] | None,
    scale: float,
    min_length: float = 0.0,
) -> list[dict[str, Any]]:
    """Labelled pieces along the inner polygon, counter-clockwise.

    Parameters
    ----------
    ring
        Optimal support results in increasing direction angle (consecutive results are
        consecutive boundary points).
    exact
        Position *i* -> the query that labels the straight edge ``ring[i] - ring[i+1]`` (a piece
        of the true boundary), or ``None`` for a straight edge nothing labels.
    clip_box
        The clip box of an unbounded region; edges along it are labelled ``"clip"``.
    scale
        Length scale for coincidence tests (m).
    min_length
        Untyped edges shorter than this (corner slivers within the tolerance, where the
        interior-point answer at a vertex is only accurate to about the square root of its
        tolerance along the face) join the piece before them instead of standing alone.

    Returns
    -------
    list of dict
        ``{"type": 1 | 2 | 3 | "clip" | None, "contact_states": [...] | None, "points": [...],
        "exact": bool}``. A sampled edge between two points of the same type and states takes
        that label; an edge between points of different types (a transition within the
        tolerance) is ``None``.
    """
    eps = 1e-7 * scale
    n = len(ring)
    types = [boundary_type(r.states) for r in ring]
    names = [tuple(s.value for s in r.states) for r in ring]
    edges: list[tuple[Any, Any, bool, list[float], list[float]]] = []
    pa: Any
    pb: Any
    for i in range(n):
        a, b = ring[i], ring[(i + 1) % n]
        assert a.point is not None and b.point is not None
        pa = (float(a.point[0]), float(a.point[1]))
        pb = (float(b.point[0]), float(b.point[1]))
        if math.hypot(pb[0] - pa[0], pb[1] - pa[1]) <= eps:
            continue
        if clip_box is not None and _on_box_side(pa, pb, clip_box, 1e-9 * max(1.0, abs(clip_box[2] - clip_box[0]))):
            label: tuple[Any, Any, bool] = ("clip", None, True)
        elif i in exact:
            r = exact[i]
            label = (None, None, True) if r is None else (boundary_type(r.states), tuple(s.value for s in r.states), True)
        else:
            j = (i + 1) % n
            ta, tb = types[i], types[j]
            if ta == tb and names[i] == names[j]:
                label = (ta, names[i], False)
            else:  # a transition the sampling did not resolve (the region loop queries long ones)
                label = (None, None, False)
        edges.append((*label, [pa[0], pa[1]], [pb[0], pb[1]]))
    pieces: list[dict[str, Any]] = []
    carry: list[float] | None = None
    for t, states, ex, start, end in edges:
        pa, pb = list(start), list(end)
        short = t is None and math.hypot(pb[0] - pa[0], pb[1] - pa[1]) <= min_length
        if short:
            if pieces:
                pieces[-1]["points"].append(pb)
            elif carry is None:
                carry = pa
            continue
        if carry is not None:
            pa, carry = carry, None
        if pieces and (pieces[-1]["type"], pieces[-1]["_states"], pieces[-1]["exact"]) == (t, states, ex) and (
            math.hypot(pieces[-1]["points"][-1][0] - pa[0], pieces[-1]["points"][-1][1] - pa[1]) <= max(eps, min_length)
        ):
            pieces[-1]["points"].append(pb)
            continue
        if pieces and pieces[-1]["points"][-1] != pa:
            pa = pieces[-1]["points"][-1]  # keep the chain connected across absorbed slivers
        pieces.append({"type": t, "_states": states, "exact": ex, "points": [pa, pb]})
    if len(pieces) > 1:
        first, last = pieces[0], pieces[-1]
        if (first["type"], first["_states"], first["exact"]) == (last["type"], last["_states"], last["exact"]):
            last["points"].extend(first["points"][1:])
            pieces.pop(0)
    return [
        {
            "type": p["type"],
            "contact_states": list(p["_states"]) if p["_states"] is not None else None,
            "exact": p["exact"],
            "points": round_fixed(p["points"], scale),
        }
        for p in pieces
    ]
