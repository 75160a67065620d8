"""A labelled ring edited at its faces' junctions: inserted in an edge, in place of face points, or beside a curve point.

:func:`solver.junction.place_junctions` decides where a type-2 face meets its curve; these turn
each decision into a new ring. The face's side of a junction keeps the face's label and is exact,
the curve's side takes the curve point's label where the junction has its states, and every line
kept still supports the region.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solver.contact_state import state_codes

__all__ = ["Ring", "Insert", "Replace", "on_face", "dropped", "replaced", "inserted"]

FloatArray = NDArray[np.float64]
Codes = NDArray[np.int8]
#: The arrays of a labelled ring: points, normals, values, forces (weights), states, edge types,
#: edge states, edge exactness (as :class:`~solver.certified.BoundaryRing`, forces normalised).
Ring = tuple[FloatArray, FloatArray, FloatArray, FloatArray, Codes, NDArray[np.int8], Codes, NDArray[np.bool_]]
#: A junction to insert: after ring index ``i``, its point and forces, the face's end of the edge, and
#: its supporting line (the face's: normal and value).
Insert = tuple[int, FloatArray, FloatArray, int, FloatArray, float]
#: A run of face points past a junction to replace by it: the face point *G*, the curve point *C*, the
#: step from *C* towards *G* along the ring, the junction's point and its forces.
Replace = tuple[int, int, int, FloatArray, FloatArray]


def on_face(ring: Ring, late: list[tuple[int, int, FloatArray, FloatArray, int]], taken: set[int]
            ) -> tuple[Ring, list[Insert]]:
    """The ring with each edge *C*-*D* past a face's end (``late``) labelled as the face, and the junctions to insert in them.

    *C* keeps its forces and states (they are the solver's) but takes the face's supporting line,
    which carries it, in place of its own: a ring's lines turn one way, and the junction between
    *C* and *D*, on the face's line, comes before *C*'s own direction. The edge from *C* to *D*
    becomes the face's, exact, so that the junction inserted there splits it into the face's
    *C*-*J* and the curve's *J*-*D*. Fewer lines bound the region no tighter: the certificate is
    recomputed on the edges beside *C* and *J*.
    """
    p, nrm, h, f, codes, etype, estates, exact = ring
    nrm, h, etype, estates, exact = nrm.copy(), h.copy(), etype.copy(), estates.copy(), exact.copy()
    out: list[Insert] = []
    n = len(p)
    for e, c_at, x, fj, face in late:
        if e in taken:
            continue
        face_edge = face if (face + 1) % n == c_at else c_at  # the exact edge between F and C
        etype[e], estates[e], exact[e] = etype[face_edge], estates[face_edge], True
        nrm[c_at], h[c_at] = nrm[face], h[face]
        out.append((e, x, fj, c_at, nrm[face], float(h[face])))
        taken.add(e)
    return (p, nrm, h, f, codes, etype, estates, exact), out


def dropped(replaces: list[Replace], n: int) -> set[int]:
    """The ring rows that the replacements drop: from each face point *G* towards its curve point *C*, both kept."""
    out: set[int] = set()
    for g, c_at, step, _, _ in replaces:
        at = (g - step) % n
        while at != c_at:
            out.add(at)
            at = (at - step) % n
    return out


def replaced(ring: Ring, replaces: list[Replace],
             inserts: list[Insert], normals: FloatArray, mu: FloatArray) -> tuple[Ring, list[Insert]]:
    """The ring with each run of face points past a junction (between *G* and *C*) replaced by the junction.

    The edge *G*-*J* keeps the face's label and exactness, *J*-*C* takes the curve's (or none when
    the junction's states are not the curve point's); the other inserts' indices follow the rows.
    """
    p, nrm, h, f, codes, etype, estates, exact = ring
    n = len(p)
    drop = dropped(replaces, n)
    after: dict[int, tuple[FloatArray, FloatArray, int, bool, int]] = {}  # row -> junction, forces, G, face first, C
    for g, c_at, step, x, fj in replaces:
        first = g if step < 0 else c_at  # the row the junction follows
        after[first] = (x, fj, g, step < 0, c_at)
    keep = [r for r in range(n) if r not in drop]
    rows: list[int] = []
    new_at: dict[int, int] = {}
    for r in keep:
        new_at[r] = len(rows)
        rows.append(r)
        if r in after:
            rows.append(-1 - r)  # the junction after row r
    idx = np.array([r if r >= 0 else 0 for r in rows])
    out_p, out_n, out_h, out_f = p[idx].copy(), nrm[idx].copy(), h[idx].copy(), f[idx].copy()
    out_c, out_t, out_s, out_e = codes[idx].copy(), etype[idx].copy(), estates[idx].copy(), exact[idx].copy()
    for at, r in enumerate(rows):
        if r >= 0:
            continue
        x, fj, g, face_first, c_at = after[-1 - r]
        face_edge = g if face_first else (g - 1) % n  # the run's edge beside G, the face's label
        cj, into, out_of = _halves(fj, codes[c_at], etype[face_edge], estates[face_edge], face_first, normals, mu)
        out_p[at], out_n[at], out_h[at], out_f[at], out_c[at] = x, nrm[g], h[g], fj, cj
        out_t[at - 1], out_s[at - 1], out_e[at - 1] = into
        out_t[at], out_s[at], out_e[at] = out_of
    moved = [(new_at[i], x, fj, new_at[face], ln, lh) for i, x, fj, face, ln, lh in inserts
             if i in new_at and face in new_at and (i + 1) % n in new_at and i not in after]
    return (out_p, out_n, out_h, out_f, out_c, out_t, out_s, out_e), moved


Half = tuple[int, Codes, bool]  # an edge's type, states and exactness


def _halves(fj: FloatArray, curve_codes: Codes, face_type: int, face_states: Codes, face_first: bool,
            normals: FloatArray, mu: FloatArray) -> tuple[Codes, Half, Half]:
    """A junction's states and the labels of the edges into and out of it, in ring order.

    The face's side keeps the face's label and is exact; the curve's side takes the curve point's
    states as a curve where the junction has them, else none.
    """
    cj = state_codes(fj[None], normals, mu)[0]
    curve: Half = (3, curve_codes, False) if np.array_equal(curve_codes, cj) else (0, np.full_like(cj, -1), False)
    face: Half = (face_type, face_states, True)
    return (cj, face, curve) if face_first else (cj, curve, face)


def inserted(ring: Ring, inserts: list[Insert], normals: FloatArray, mu: FloatArray) -> Ring:
    """The ring with each junction inserted in edge ``i``: the face's side keeps the face's label, the curve's is the curve's."""
    p, nrm, h, f, codes, etype, estates, exact = ring
    etype, estates, exact = etype.copy(), estates.copy(), exact.copy()
    n = len(p)
    for i, x, fj, face, ln, lh in sorted(inserts, key=lambda r: -r[0]):  # from the end: earlier indices stay valid
        curve = (i + 1) % n if face == i else i  # the curve point's end of the edge
        cj, first, second = _halves(fj, codes[curve], etype[i], estates[i].copy(), face == i, normals, mu)
        etype[i], estates[i], exact[i] = first
        at = i + 1  # a splice of one row into each array: a few microseconds, less than any vectorised gather
        p = np.concatenate((p[:at], x[None], p[at:]))
        nrm = np.concatenate((nrm[:at], ln[None], nrm[at:]))
        h = np.concatenate((h[:at], np.array([lh]), h[at:]))
        f = np.concatenate((f[:at], fj[None], f[at:]))
        codes = np.concatenate((codes[:at], cj[None], codes[at:]))
        etype = np.concatenate((etype[:at], np.array([second[0]], np.int8), etype[at:]))
        estates = np.concatenate((estates[:at], np.asarray(second[1], np.int8)[None], estates[at:]))
        exact = np.concatenate((exact[:at], np.array([second[2]]), exact[at:]))
    return p, nrm, h, f, codes, etype, estates, exact
