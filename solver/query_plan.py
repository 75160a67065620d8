r"""Where the next support queries go: the edges whose gap or label is still open.

Each round of :func:`solver.refine.support_region` asks the directions :func:`plan` gives for
the gaps over the tolerance and, once the widest gap is close to it, those :func:`settle` gives
for the labels:

* an edge between points of different contact states, or of a straight type (1 or 2), is asked
  along its own outward normal: on a straight piece the answer lands on the face and closes both
  halves at once;
* a curved (type-3) arc is split into :math:`m = \lceil\sqrt{g/\text{tol}}\rceil` equal angles at
  once, since the gap of an arc falls with the square of its angular width;
* a long edge whose end states differ is asked so that a transition between pieces is placed to
  within a few tolerances: where a force vanishes across the edge (a curve ending at a tipping
  corner), where that force, extrapolated along the curve, reaches zero (:func:`_junction`);
  otherwise along the chord's normal;
* a long chord of one state may hide a straight face (it turns too little, its ends' lines cross
  near one end, or a contact's slip direction turns across it); the rounds after settling ask only
  those, since each query lands beside the face and the next chord closes in on its normal.
"""

from __future__ import annotations

import math

import numpy as np

from solver.certified import LIFTED
from solver.support_ring import SupportRing

__all__ = ["plan", "settle", "SETTLE_LENGTH", "SLIP_LENGTH", "LONG_CHORD", "LONG_SHARE"]

_TWO_PI = 2 * math.pi

#: The edge length (in tolerances) worth a query while settling labels ...
SETTLE_LENGTH = 10.0
#: ... and down to this length, the all-sliding chords that may hide a face (flat, skewed, a slip turning).
SLIP_LENGTH = 3.0
#: A sampled chord that turns less per length than this fraction of both neighbours is asked along
#: its normal: it may hide a straight face between two points of one curve.
FLAT = 0.5
#: The middle fraction of a sampled chord where its ends' supporting lines cross on a smooth arc;
#: a crossing outside it asks the chord's normal while settling (:func:`_skewed`). On an arc whose
#: curvature varies linearly along it they cross between 0.3 and 0.7 of the chord (turns up to 1
#: rad, any ratio of end curvatures), past that only where the curvature is bunched at one end, as
#: beside a straight face: a type-2 face 53 tolerances long hid in a chord whose lines cross at 0.104.
SKEW = 0.7
#: A sampled chord of one state longer than this many tolerances and this share of the stance's
#: diameter is asked along its normal however it turns: a face that long hid in such a chord on a
#: flat curve (a random tame stance at the default tolerance: a type-2 face 0.12 diameters long in a
#: chord of 0.2, its sticking contact's slip turning by 24.9 degrees, the chord 0.67 times as flat as
#: its flatter neighbour). Cost in solves on random tame stances: +0.26% at the default tolerance,
#: +0.01% to +0.07% at 3e-4, 3e-5 and 1e-6, none at 1e-3 to 5e-2 and at 3e-7.
LONG_CHORD = 1000.0
LONG_SHARE = 0.1
#: Most directions one arc is split into in one round.
MAX_SPLIT = 16


def plan(ring: SupportRing, target: float) -> list[float]:
    """New directions for the edges whose gap exceeds ``target`` (m): normals of straight edges, splits of arcs.

    The widest gaps come first, so that a round cut short by the query budget spends it where
    the bound is.
    """
    out: list[float] = []
    gap, ang, span, normal, curved = ring.gap, ring.ang, ring.span, ring.normal, ring.curved
    for s in sorted((s for s in ring.order if gap[s] > target), key=lambda s: -gap[s]):
        g = gap[s]
        nrm = normal[s]
        if curved[s]:
            m = min(MAX_SPLIT, max(2, math.ceil(0.6 * math.sqrt(g / target))))
            a0, w = ang[s], span[s]
            split = [a0 + w * q / m for q in range(1, m)]
            if math.isfinite(nrm):  # the chord's own normal instead of the nearest split: it finds faces
                near = min(range(m - 1), key=lambda q: abs((split[q] - nrm + math.pi) % _TWO_PI - math.pi))
                split[near] = nrm
            out += split
        elif math.isfinite(nrm):
            out.append(nrm)
        else:
            out.append(ang[s] + span[s] / 2)
    return out


def _turn(span: float, length: float) -> float:
    """Turn per length of an edge: ``inf`` or ``nan`` for a point twice, as numpy divides."""
    if length > 0:
        return span / length
    return math.inf if span > 0 else math.nan


def settle(ring: SupportRing, tol: float, diameter: float, hunting: bool) -> list[float]:
    """Normals of the long edges whose labels the sampling left open.

    That is a curved chord between points of different states (a transition, or a straight
    piece hidden between a corner and a curve), a straight edge with no face point to label
    it, or a chord of one state that may hide a straight face (it turns far slower than its
    neighbours, its ends' lines cross near one end: :func:`_skewed`, a contact's slip turns
    across it: :meth:`~solver.support_ring.SupportRing.slip_turns`, or it is long:
    :data:`LONG_CHORD`, :data:`LONG_SHARE`). The query along its normal
    either lands on its face or finds a point between. ``hunting``: the last kind only (the
    rounds after settling). Edges from :data:`SLIP_LENGTH` to :data:`SETTLE_LENGTH` tolerances
    long are asked only for a face hidden between two all-sliding points (flat, skewed or a slip
    turning): the cross-check judges pieces from about 6 tolerances on.
    """
    min_length, slip_length = SETTLE_LENGTH * tol, SLIP_LENGTH * tol
    long_length = max(LONG_CHORD * tol, LONG_SHARE * diameter)
    order, n = ring.order, len(ring.order)
    nxt, back, length, span = ring.carry_next, ring.carried_back, ring.length, ring.span
    out: list[float] = []
    for i, s in enumerate(order):
        nrm = ring.normal[s]
        if not (length[s] > slip_length and math.isfinite(nrm)):
            continue
        r, t = order[i - 1], order[(i + 1) % n]
        if length[s] <= min_length:
            # A short all-sliding chord may hide a face as a long one may: a contact's slip turns
            # across it, it turns far slower than both neighbours, or its ends' lines cross near
            # one end (faces 6-9 tolerances long whose sticking contact's slip turns by 30-80
            # degrees, at 1e-2 and 3e-2 of the diameter, showed only the last two).
            if ring.curved[s] and (ring.slip_turns(s, t) or _flatter(span, length, r, s, t)
                                   or _skewed(ring.crossing[s])):
                out.append(nrm)
            continue
        if nxt[s] or back[s]:  # exact: labelled only by a face point of its piece
            ask = not hunting and ring.face_source(i) < 0
        elif not ring.same[s]:
            if hunting:
                continue
            ask = True
            nrm = _junction(ring, i, nrm)
        else:
            # A straight edge between two junctions has the ends' states of the curves beyond, not its
            # own: only a face point (the answer along its normal) labels it. A sampled chord that turns
            # far less per length than its neighbours may hide such a face between two points of one curve.
            ask = _flatter(span, length, r, s, t)
            # ... and one contact's force that dips to nearly nothing at both ends may lift between
            # them: a tipping segment hidden between two points of one curve (SupportRing.dips).
            ask = ask or _skewed(ring.crossing[s]) or (
                ring.curved[s] and (length[s] > long_length or ring.slip_turns(s, t)
                                    or ring.dips(r, s, t, order[(i + 2) % n])))
        if ask:
            out.append(nrm)
    return out


def _flatter(span: list[float], length: list[float], r: int, s: int, t: int) -> bool:
    """Whether chord ``s`` turns per length less than :data:`FLAT` times both its neighbours ``r`` and ``t``."""
    before, after = _turn(span[r], length[r]), _turn(span[t], length[t])
    return not (math.isnan(before) or math.isnan(after)) and span[s] / length[s] < FLAT * min(before, after)


def _skewed(u: float) -> bool:
    """Whether a chord's end lines cross near one of its ends: at ``u``, a fraction of the chord.

    On an arc of slowly varying curvature they cross near the middle (exactly there on a
    circle). Near one end (outside the middle :data:`SKEW` of the chord), the boundary runs
    almost straight from the other end up to there: a straight face of another label may lie
    between two points of one state, and the query along the chord's normal finds it. ``u`` is
    what :func:`~solver.support_ring.chord_gaps` returns for the chord (nan: the lines do not cross).
    """
    return math.isfinite(u) and not 0.5 - SKEW / 2 <= u <= 0.5 + SKEW / 2


def _junction(ring: SupportRing, i: int, fallback: float) -> float:
    """Where a force that vanishes across edge ``i`` reaches zero, by extrapolation along the curve before it.

    Across a transition from a sampled curve to a corner where contact ``c`` lifts, ``|f_c|``
    falls to zero at the junction. Linear in the angle through the curve's last two points, it
    says where; the query is placed a tenth short of that, on the curve's side, since past the
    junction every direction returns the corner itself. ``fallback`` (the chord's normal) when
    no side qualifies.
    """
    order, n = ring.order, len(ring.order)
    s, t = order[i], order[(i + 1) % n]
    w = ring.span[s]
    best: float | None = None
    for x, y, ux, uy, edge in ((s, order[i - 1], 0.0, -ring.span[order[i - 1]], order[i - 1]),
                               (t, order[(i + 2) % n], w, w + ring.span[t], t)):
        other = t if x == s else s
        if not (ring.states[x] == ring.states[y] and not ring.carry_next[edge] and not ring.carried_back[edge]
                and ring.length[edge] > 0 and uy != ux):
            continue
        for c, (a, b) in enumerate(zip(ring.states[x], ring.states[other], strict=True)):
            if b != LIFTED or a == LIFTED:
                continue
            mx = float(np.linalg.norm(np.array(ring.rows[x][5 + 3 * c : 8 + 3 * c])))
            my = float(np.linalg.norm(np.array(ring.rows[y][5 + 3 * c : 8 + 3 * c])))
            if not my > mx > 0:
                continue
            u = ux - mx * (uy - ux) / (my - mx)
            if 0 < u < w:
                q = ux + 0.9 * (u - ux)
                best = q if best is None else min(best, q) if x == s else max(best, q)
    return fallback if best is None else (ring.ang[s] + best) % _TWO_PI
