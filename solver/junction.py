r"""Where a straight type-2 face meets a curve smoothly: the ring's junction, from the face's own forces.

A face's forces are affine along it and it ends where its sticking contact's force reaches its cone
(:mod:`solver.face_mechanics`). A support query cannot place that junction when the curve beyond
it is straight to the solver's accuracy over a stretch (its normal turns by 1e-5 rad over
millimetres): every direction in that range returns some point of the stretch, and the exact edge
from a curve point *C* to the face point *F* would carry the face's label over the whole stretch.
The root between *C* and *F* is the junction *J*, a point of the face with feasible forces
(checked: every contact's force in its cone to :data:`~solver.face_mechanics.FEASIBLE`, the
solver's accuracy, and balancing the body since equilibrium is affine too) and the face's
supporting line. It is inserted in the ring, so *C*-*J* is labelled as the curve and *J*-*F* as
the face; the ring stays a ring of boundary points with supporting lines, and its certificate is
recomputed as before. (Through a ring point as *G*, a curve point just past the face's other end,
whose forces are not the face's, put both ends of a 16 mm face 0.7-0.9 mm off at a tolerance of
1e-6 of the diameter: the face's own equilibrium gives *G*'s forces there.)

The same straight stretch can hold *F* itself: *F* answers a direction just past the face's
normal, so it is the face's end or a point beyond it, yet the solver may return a point of the
stretch with the face's states. When the face's own equilibrium from the point *G* that answers
the face's normal puts *F* past the face's end (:func:`_before`), the points between *G* and *C*
give way to the junction of that model: *G*-*J* is the face, *J*-*C* the curve. So too where the
edge from *C* to *F* is a transition (no exact edge: *F*'s states misread by a solve not accurate
enough on that stretch). Every line kept still supports the region, so the certificate holds with
fewer of them. A face's points dropped so are not used for its other junction.

The other way round, *C* may lie on the face short of its end, read as a curve point: the model's
root then lies past *C*, between it and the next curve point *D* (:func:`_after`). The junction is
inserted there, *C* joins the face (taking the face's line, which carries it) and *J*-*D* is the
curve.

At fine tolerances (``precise``) the model starts from a face point with precise forces: the mean
of two precise answers at the face's two ends (:func:`~solver.face_ends.face_point`), asked from the face's most
central point, and it comes before the two ring points' forces of a far point *G*. At coarser ones
(``spread``) only for a face whose junction from its default answers is uncertain by more than
``spread``: its root moves that far for the forces' accuracy (:func:`~solver.face_mechanics.end_spread`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from solver import face_ends
from solver.contact_state import SLIDE_ABS, SLIDE_TOL, STICKING, cone_margins, point_types
from solver.face_ends import Precise
from solver.face_mechanics import balances, end_spread, face_end, face_model
from solver.ring_edit import Insert, Replace, Ring, dropped, inserted, on_face, replaced

__all__ = ["place_junctions"]

FloatArray = NDArray[np.float64]
Codes = NDArray[np.int8]
#: A face point's model start, by its ring index: :func:`~solver.face_ends.face_point`, asked once.
FacePoint = Callable[[int], "tuple[FloatArray, FloatArray, bool]"]


def place_junctions(ring: Ring, normals: FloatArray, mu: FloatArray, etol: float, positions: FloatArray,
                    types: NDArray[np.int8] | None = None, precise: Precise | None = None,
                    spread: float | None = None) -> Ring:
    """Insert the junction of every exact edge between a curve point and a type-2 face point.

    ``normals``, ``mu`` and ``positions`` (m) are the contacts'; ``etol`` (m) is the distance within
    which a point lies on a supporting line; ``types`` are the points' boundary types when the
    caller has them. The face's forces come from its own equilibrium
    (:func:`~solver.face_mechanics.face_model`) where the ring's far point on the face does not have
    the face's states or leaves the ring, elsewhere from that point.
    Edges where no junction can be placed (neither way, no root between the ends within
    :data:`~solver.face_mechanics.MAX_REACH`, forces outside the cones) are left as they are.
    ``precise``, when given, answers the face's normal again to a tighter accuracy for the model
    (:meth:`~solver.socp.SupportSolver.precise_row`): the model starts from that face point
    instead, when it has the face's states and lies on its line. With ``spread`` (m), only for a
    face whose junction from the default answers would move by more than that for their forces'
    accuracy (:func:`~solver.face_mechanics.end_spread`); the other rules keep the default answers.
    """
    p, nrm, h, f, codes, etype, estates, exact = ring
    n = len(p)
    if n < 3:
        return ring
    candidates = np.flatnonzero(exact & (etype == 2))
    if len(candidates) == 0:
        return ring
    types = point_types(codes) if types is None else types
    inserts: list[Insert] = []  # after index, point, forces, face end, line
    replaces: list[Replace] = []  # deepest face point, curve point, step, J, forces
    placing: list[tuple[int, int, int, list[int]]] = []  # the other C-F edges: edge, curve point, face point, run
    misread: list[tuple[int, int, FloatArray, FloatArray, int]] = []  # curve points on their face (_after)
    asked: dict[int, tuple[FloatArray, FloatArray, bool]] = {}  # a face point's precise answer, once per face point

    every = precise is not None and spread is None  # every face from precise ends, or only uncertain ones

    def point(at: int, ask: bool = True) -> tuple[FloatArray, FloatArray, bool]:
        if not ask:
            return p[at], f[at], False
        if at not in asked:
            asked[at] = face_ends.face_point(ring[:5], at, etol, precise)
        return asked[at]

    def default_point(at: int) -> tuple[FloatArray, FloatArray, bool]:
        return point(at, every)

    for i in candidates.tolist():
        j = (i + 1) % n
        if types[i] == 3 and types[j] == 2:
            c_at, face, step = i, j, 1
        elif types[j] == 3 and types[i] == 2:
            c_at, face, step = j, i, -1
        else:
            replaces += _misread(ring, types, i, etol, positions, normals, mu, default_point)
            continue
        if not np.array_equal(codes[face], estates[i]):
            continue
        past, run = _beyond(ring, face, c_at, step, i, etol, positions, normals, mu, default_point)
        if past is not None:  # the face's last points lie past its junction: replaced by it
            replaces.append(past)
            continue
        placing.append((i, c_at, face, run))
    # The junctions are placed once every replacement is known: a face's far points that lie past
    # its other end (and leave the ring) do not carry the face's forces.
    gone = dropped(replaces, n)
    for i, c_at, face, run in placing:
        kept = [q for q in run if q not in gone]
        g = kept[-1] if kept else None  # the farthest point on the face's line
        # G's forces are the face's when its states are; else (a curve point just past the face's
        # other end, or no G) the face's own equilibrium gives them, as it does from a precise face point
        as_g = g is not None and np.array_equal(codes[g], codes[face])
        ask = every
        known = None  # the default answers' root, when it stands
        while True:
            model = None
            pf = p[face]
            if not as_g or ask:
                # the precise ends are asked from the face's most central point: F may be a curve
                # point just past the face's end that reads its states (then both tilts land beyond it)
                deep = _deepest(f, codes, kept, face, normals, mu) if ask else None
                anchor = face if deep is None else deep
                start, ff, sure = point(anchor, ask)
                if sure or not as_g:
                    pf = start
                    model = face_model(pf, nrm[anchor if sure else face], ff, p[c_at], positions, codes[face])
            if ask or precise is None or spread is None:
                break
            # from default answers: precise ends where the root is uncertain by more than ``spread``
            if model is not None:
                pa, pb, fa, fb = pf, model[0], model[1], model[2]
            elif as_g and g is not None:
                pa, pb, fa, fb = p[face], p[g], f[face], f[g]
            else:
                break
            first = face_end(pa, pb, fa, fb, p[c_at], normals, mu, codes[face])
            if first is None or end_spread(pa, pb, fa, fb, first[1], normals, mu, codes[face]) <= spread:
                known = (first,)
                break
            ask = True
        if model is not None:
            hit = known[0] if known else face_end(pf, model[0], model[1], model[2], p[c_at], normals, mu, codes[face])
            if hit is None and c_at not in gone:  # no root before C: perhaps one past it
                late = _after(ring, face, pf, c_at, 1 if c_at == i else -1, model, etol, positions, normals, mu)
                if late is not None:
                    misread.append((*late, face))
                continue
        elif g is not None:
            hit = known[0] if known else face_end(p[face], p[g], f[face], f[g], p[c_at], normals, mu, codes[face])
        else:
            continue
        if hit is not None and ask and not every:
            # a precise model's root lies on the precise face's line, within the default answers'
            # accuracy of theirs: moved onto it, the junction is one straight piece with them
            hit = (hit[0] - (float(nrm[face] @ hit[0]) - float(h[face])) * nrm[face], hit[1])
        if hit is not None and balances(hit[0], hit[1], positions):
            inserts.append((i, hit[0], hit[1], face, nrm[face], float(h[face])))
    if misread:
        ring, late_inserts = on_face(ring, misread, {x[0] for x in inserts})
        inserts += late_inserts
    if replaces:
        ring, inserts = replaced(ring, replaces, inserts, normals, mu)
    if not inserts:
        return ring
    return inserted(ring, inserts, normals, mu)


def _after(ring: Ring, face: int, pf: FloatArray, c_at: int, step: int,
           model: tuple[FloatArray, FloatArray, FloatArray], etol: float, positions: FloatArray, normals: FloatArray,
           mu: FloatArray) -> tuple[int, int, FloatArray, FloatArray] | None:
    r"""The junction past the curve point *C* when the face's model puts the face's end beyond it.

    *C* answers a direction just past the face's normal; where the curve beyond the junction is
    straight to the solver's accuracy, the solver may return a point of the face short of its
    end, all its forces read sliding (the sticking one within the state rule's resolution of its
    cone). The face's model (``model``: *C*'s projection *G* on the face's line, the face's forces
    at *F* and *G*) then has its root past *C*: on a random tame stance at 1e-6 of the diameter
    *C* lay 4.9 mm (390 tolerances) short of the analytic junction on a 4.9 m face, the root
    0.15 mm past it. Returns the edge from *C* to the next curve point *D*, *C*'s index, and the
    junction with its forces when *C* lies on the face's line (within ``etol``), the root between
    *C* and *D*'s projection, feasible and balancing the body; else None. The junction is moved
    off the face's line as far as *C* is, so that the two lie on one line with the face's points.
    """
    p, nrm, h, f, codes, etype, estates, exact = ring
    n = len(p)
    d_at = (c_at - step) % n  # the next point of the curve, away from the face
    e = d_at if step > 0 else c_at  # the edge between C and D
    if d_at == face or exact[e] or etype[e] != 3 or abs(float(nrm[face] @ p[c_at]) - h[face]) > etol:
        return None
    toward = p[c_at] - pf
    reach = float((p[d_at] - pf) @ toward) / float(toward @ toward)  # D's projection, in lengths FC
    if not reach > 1.0:
        return None
    hit = face_end(pf, model[0], model[1], model[2], p[c_at], normals, mu, codes[face], beyond=reach)
    if hit is None:
        return None
    # on C's parallel to the face's line (C lies within etol of it): one straight piece with C
    x = hit[0] + (p[c_at] - model[0])
    return (e, c_at, x, hit[1]) if balances(x, hit[1], positions) else None


def _misread(ring: Ring, types: NDArray[np.int8], i: int, etol: float, positions: FloatArray, normals: FloatArray,
             mu: FloatArray, point: FacePoint) -> list[Replace]:
    """The replacements at the ends of face edge ``i`` (both its points on the face) beside a transition.

    A face's end point *F* whose edge to the curve point is a transition, not exact, is past the
    face's end when the face's model from its deepest point says so (:func:`_beyond`); there is no
    exact edge to place a junction in, so only the replacement applies.
    """
    p, nrm, h, f, codes, etype, estates, exact = ring
    n = len(p)
    j = (i + 1) % n
    out = []
    for c_at, face, step, e in (((i - 1) % n, i, 1, (i - 1) % n), ((j + 1) % n, j, -1, j)):
        if not exact[e] and types[c_at] == 3 and np.array_equal(codes[face], estates[i]):
            past, _ = _beyond(ring, face, c_at, step, i, etol, positions, normals, mu, point)
            if past is not None:
                out.append(past)
    return out


def _beyond(ring: Ring, face: int, c_at: int, step: int, edge: int, etol: float, positions: FloatArray,
            normals: FloatArray, mu: FloatArray, point: FacePoint
            ) -> tuple[tuple[int, int, int, FloatArray, FloatArray] | None, list[int]]:
    """The replacement of the face's points from ``face`` to the curve point ``c_at`` by the junction, if past it; the run.

    The face's run of points on its line goes from ``face`` away from ``c_at`` (``step``) along
    exact edges labelled as ``edge``; its deepest point, if its line carries both neighbours, gives
    the face's model (:func:`_before`), from ``point``'s answer for it (:func:`~solver.face_ends.face_point`). The
    replacement is ``(G, C, step, J, forces at J)``.
    """
    p, nrm, h, f, codes, etype, estates, exact = ring
    run = _run(p, nrm, h, etype, estates, exact, face, step, estates[edge], etol)
    deep = _deepest(f, codes, run, face, normals, mu)
    if deep is None or not _carries(p, nrm, h, deep, etol):
        return None, run
    pg, fg, _ = point(deep)
    far = _before(pg, nrm[deep], fg, p[face], p[c_at], positions, codes[face], normals, mu)
    return (None if far is None else (deep, c_at, step, far[0], far[1])), run


def _before(pg: FloatArray, ng: FloatArray, fg: FloatArray, pf: FloatArray, pc: FloatArray, positions: FloatArray,
            states: Codes, normals: FloatArray, mu: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    r"""The junction from the face point *G*, when the face's mechanics put it before the face's last point *F*.

    *G* answers the query along the face's normal (its line carries both its neighbours), the
    only direction whose support set is the whole face; *F* answers another, so it is the face's
    end or a point past it, where the sticking contact's force is on its cone or the contact
    slides. Next to a junction where the curve is straight to the solver's accuracy, that query
    returns a point of the straight stretch with forces that hold it only to that accuracy: on a
    random tame stance *F* lay 7.9 mm past the analytic junction with the face's states (its
    sticking contact 1.5e-4 of the weight inside its cone), and the junction extrapolated through
    it lay 11.5 mm past. The face's own equilibrium from *G*
    (:func:`~solver.face_mechanics.face_model`) puts it 0.2 mm from the analytic one, and predicts
    the forces of the face's other point to 3e-5 of the weight, *F*'s only to 5e-4. Returns that
    junction and its forces when the model's sticking contact at *F* lies outside its cone by more
    than the state rule's resolution (so *F* is past the face's end, not at a corner) and the
    junction balances the body as a support point does, else None.
    """
    model = face_model(pg, ng, fg, pc, positions, states)
    if model is None:
        return None
    x0, f0, f1 = pg, model[1], model[2]
    d = model[0] - x0
    dd = float(d @ d)
    if not dd > 0:
        return None
    lam = float((pf - x0) @ d) / dd
    c = int(np.flatnonzero(states == STICKING)[0])
    at_f = f0 + lam * (f1 - f0)
    margin = cone_margins(at_f, normals, mu)[0][c]
    if not margin < -max(SLIDE_TOL * float(np.linalg.norm(at_f[c])), SLIDE_ABS):
        return None
    hit = face_end(x0, model[0], f0, f1, pc, normals, mu, states)
    return hit if hit is not None and balances(hit[0], hit[1], positions) else None


def _run(p: FloatArray, nrm: FloatArray, h: FloatArray, etype: NDArray[np.int8], estates: Codes,
         exact: NDArray[np.bool_], face: int, step: int, label: Codes, etol: float) -> list[int]:
    """The points after ``face``, going ``step``, along its run of exact edges labelled ``label``, on its line."""
    n = len(p)
    out, at = [], face
    for _ in range(n - 1):
        e = at if step > 0 else (at - 1) % n  # the edge from ``at`` to the next point that way
        if not (exact[e] and etype[e] == 2 and np.array_equal(estates[e], label)):
            break
        at = (at + step) % n
        # on one line: the face point's line carries it, or its line the face point (as exactness)
        if min(abs(float(nrm[face] @ p[at]) - h[face]), abs(float(nrm[at] @ p[face]) - h[at])) > etol:
            break
        out.append(at)
    return out


def _carries(p: FloatArray, nrm: FloatArray, h: FloatArray, at: int, etol: float) -> bool:
    """Whether the line of ring point ``at`` carries both its neighbours: it answers the query along a face's normal."""
    n = len(p)
    return all(abs(float(nrm[at] @ p[(at + s) % n]) - h[at]) <= etol for s in (-1, 1))


def _deepest(f: FloatArray, codes: Codes, run: list[int], face: int, normals: FloatArray, mu: FloatArray) -> int | None:
    """Of the run's points with the face's states, the one whose sticking contact lies deepest in its cone, if not ``face``.

    Its forces are the face's most surely: the farthest, in forces, from both of the face's ends.
    """
    same = [q for q in run if np.array_equal(codes[q], codes[face])]
    stick = np.flatnonzero(codes[face] == STICKING)
    if not same or len(stick) != 1:
        return None
    margins = cone_margins(f[[face, *same]], normals, mu)[0][:, stick[0]]
    best = int(np.argmax(margins))
    return None if best == 0 else same[best - 1]


