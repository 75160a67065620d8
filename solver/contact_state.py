r"""What a contact does at a boundary point: lifted, sliding or sticking, and the paper's boundary type.

One rule for both methods (:func:`state_codes`, codes over whole arrays, with its tolerances),
the boundary type those codes make (:func:`point_types`), and the codes' names as an enum for
the answers of single queries (:class:`solver.socp.SupportResult`, :class:`solver.rays.Ray`).
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

__all__ = ["ContactState", "LIFTED", "LIFT_TOL", "SLIDE_ABS", "SLIDE_TOL", "SLIDING", "STATE_NAMES", "STICKING",
           "cone_margins", "contact_states", "point_type", "point_types", "row_states", "state_codes"]

FloatArray = NDArray[np.float64]
Codes = NDArray[np.int8]

#: Contact-state codes (of :attr:`solver.certified.BoundaryRing.states`; named by :class:`ContactState`).
LIFTED, SLIDING, STICKING = 0, 1, 2
STATE_NAMES = ("lifted", "sliding", "sticking")
#: A contact is lifted when its force is at most this fraction of the weight.
LIFT_TOL = 1e-5
#: Rounds of more rows than this go through numpy in :func:`row_states` (plain floats below).
ROW_LOOP = 24
#: Sliding when :math:`\mu f\cdot n - \|f_t\| \le \max(` SLIDE_TOL :math:`\|f\|,` SLIDE_ABS :math:`)`
#: (forces in weights). With Clarabel's default tolerances a force on its cone boundary comes back
#: with a relative margin up to ~1e-5, hence 1e-4 and not the solver's 1e-8 (and, on ill-conditioned
#: queries, the cone multipliers: :func:`state_codes`).
SLIDE_TOL = 1e-4
SLIDE_ABS = 1e-6


def cone_margins(forces: FloatArray, normals: FloatArray, mu: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Each force's margin in its cone :math:`\mu f\cdot n - \|f_t\|`, its normal part :math:`f\cdot n` and :math:`\|f\|`.

    ``forces`` ``(..., k, 3)``, ``normals`` ``(k, 3)`` unit, ``mu`` ``(k,)``; each result ``(..., k)``.

    Examples
    --------
    >>> m, fn, norm = cone_margins(np.array([[0.3, 0, 1.0]]), np.array([[0, 0, 1.0]]), np.array([0.5]))
    >>> [round(float(v[0]), 12) for v in (m, fn, norm)]
    [0.2, 1.0, 1.044030650891]
    """
    fn = np.einsum("...ij,ij->...i", forces, normals)
    norm2 = np.einsum("...ij,...ij->...i", forces, forces)
    return mu * fn - np.sqrt(np.maximum(norm2 - fn * fn, 0.0)), fn, np.sqrt(norm2)


def state_codes(forces: FloatArray, normals: FloatArray, mu: FloatArray, duals: FloatArray | None = None) -> Codes:
    r"""Contact-state codes of forces ``(..., k, 3)`` in weights (see :data:`LIFTED` ...).

    ``lifted``: :math:`\|f\| \le` :data:`LIFT_TOL`; ``sliding``: on the cone boundary within
    :data:`SLIDE_TOL` (a frictionless contact with a force always slides); ``sticking`` otherwise.

    ``duals`` ``(..., k)``, when the forces are an interior-point solution: each contact's cone
    multiplier :math:`w_i \ge 0` (the first entry of the cone's dual). A cone whose margin
    :math:`m_i = \mu_i f_i\cdot n_i - \|f_{i,t}\|` is at most :math:`w_i` is also ``sliding``:
    at the optimum :math:`m_i w_i \to 0`, and for a constraint that binds :math:`w_i` stays
    away from zero while :math:`m_i` vanishes, for one that does not the other way round (the
    ratio :math:`m_i/(m_i + w_i)` is the standard indicator of active constraints in
    interior-point methods). Where the support problem is ill-conditioned (a nearly straight
    stretch of a curve) the solver stops with a sliding contact's margin well above
    :data:`SLIDE_TOL`, while its multiplier still says the cone binds.

    Examples
    --------
    >>> n = np.array([[0, 0, 1.0]] * 3)
    >>> state_codes(np.array([[0, 0, 1.0], [0.5, 0, 1.0], [0, 0, 0]]), n, np.full(3, 0.5)).tolist()
    [2, 1, 0]
    >>> f = np.array([[0, 0, 1.0], [0.499, 0, 1.0], [0.499, 0, 1.0]])
    >>> state_codes(f, n, np.full(3, 0.5), duals=np.array([1e-9, 1e-9, 0.01])).tolist()
    [2, 2, 1]
    """
    margin, _, norm = cone_margins(forces, normals, mu)
    sliding = margin <= np.maximum(SLIDE_TOL * norm, SLIDE_ABS)
    if duals is not None:
        sliding |= margin <= duals
    return np.where(norm <= LIFT_TOL, LIFTED, np.where(sliding, SLIDING, STICKING)).astype(np.int8)


def row_states(rows: list[list[float]], normals: FloatArray, mu: FloatArray, start: int,
               duals: int | None = None) -> list[tuple[int, ...]]:
    r""":func:`state_codes` of forces stored flat in rows: ``rows[r][start + 3 i : start + 3 i + 3]`` is contact *i*'s.

    ``duals``, if given, is where each row's cone multipliers start (one per contact). The codes
    are those of :func:`state_codes`, to the bit: for a few rows (up to :data:`ROW_LOOP`) the
    same formula on plain floats, since numpy's fixed cost per call (some twenty calls) would
    outweigh the arithmetic. ``np.einsum`` sums the three products of a dot product as
    :math:`(x_0 y_0 + x_2 y_2) + x_1 y_1` (two SIMD lanes, the third product in the first lane's
    tail), so the plain sum is written in that order; the other operations are IEEE-exact in both.

    Examples
    --------
    >>> n, mu = np.array([[0, 0, 1.0]] * 3), np.full(3, 0.5)
    >>> row_states([[7.0, 0, 0, 1.0, 0.5, 0, 1.0, 0, 0, 0]], n, mu, 1)
    [(2, 1, 0)]
    """
    m, k = len(rows), len(mu)
    if m > ROW_LOOP:
        a = np.array(rows)
        w = None if duals is None else a[:, duals : duals + k]
        return [tuple(r) for r in state_codes(a[:, start : start + 3 * k].reshape(m, k, 3), normals, mu, w).tolist()]
    frames = [(3 * c + start, nx, ny, nz, u, c + duals if duals is not None else -1)
              for c, ((nx, ny, nz), u) in enumerate(zip(normals.tolist(), mu.tolist(), strict=True))]
    out = []
    for row in rows:
        codes = []
        for i, nx, ny, nz, u, j in frames:
            x, y, z = row[i], row[i + 1], row[i + 2]
            fn = (x * nx + z * nz) + y * ny
            n2 = (x * x + z * z) + y * y
            t = n2 - fn * fn
            margin = u * fn - (math.sqrt(t) if t >= 0.0 else 0.0 if t < 0.0 else t)  # np.maximum(t, 0): nan stays nan
            norm = math.sqrt(n2)
            if norm <= LIFT_TOL:
                codes.append(LIFTED)
            elif margin <= SLIDE_TOL * norm or margin <= SLIDE_ABS or (j >= 0 and margin <= row[j]):
                codes.append(SLIDING)
            else:
                codes.append(STICKING)
        out.append(tuple(codes))
    return out


def point_type(states: tuple[int, ...]) -> int:
    """:func:`point_types` of one row of state codes, on plain integers."""
    nonzero = len(states) - states.count(LIFTED)
    if nonzero == 2:
        return 1
    if nonzero == 3:
        sliding = states.count(SLIDING)
        return 2 if sliding == 2 else 3 if sliding == 3 else 0
    return 0


def point_types(states: Codes) -> NDArray[np.int8]:
    """The paper's boundary type of each row of state codes (0 where none fits), see :mod:`solver.boundary`."""
    k = states.shape[-1]
    nonzero = k - np.count_nonzero(states == LIFTED, axis=-1)
    sliding = np.count_nonzero(states == SLIDING, axis=-1)
    out = np.where(nonzero == 2, 1, np.where(nonzero == 3, np.where(sliding == 2, 2, np.where(sliding == 3, 3, 0)), 0))
    return out.astype(np.int8)


class ContactState(StrEnum):
    """What a contact does at a support point."""

    LIFTED = "lifted"
    SLIDING = "sliding"
    STICKING = "sticking"


def _states_of(forces: FloatArray, normals: FloatArray, mu: FloatArray,
               duals: FloatArray | None = None) -> list[tuple[ContactState, ...]]:
    """The state rule of :func:`state_codes` as enums, over ``forces (m, k, 3)``."""
    names = [ContactState(n) for n in STATE_NAMES]
    return [tuple(names[c] for c in row) for row in state_codes(forces, normals, mu, duals).tolist()]


def contact_states(forces: FloatArray, normals: FloatArray, mu: FloatArray,
                   duals: FloatArray | None = None) -> list[ContactState]:
    r"""Classify normalised contact forces (fractions of the weight).

    ``lifted``: :math:`\|f\| \le` :data:`LIFT_TOL`; ``sliding``: on the cone boundary,
    :math:`\mu\, f\cdot n - \|f_t\| \le \max(` :data:`SLIDE_TOL` :math:`\|f\|,`
    :data:`SLIDE_ABS` :math:`)` (a frictionless contact with a non-zero force always slides);
    ``sticking``: strictly inside the cone. With the cone multipliers ``duals`` of an
    interior-point solution, a cone whose margin is at most its multiplier slides too (see
    :func:`state_codes`).

    Examples
    --------
    >>> n = np.array([[0, 0, 1.0]] * 3)
    >>> f = np.array([[0, 0, 1.0], [0.5, 0, 1.0], [0, 0, 0]])
    >>> [s.value for s in contact_states(f, n, np.array([0.5, 0.5, 0.5]))]
    ['sticking', 'sliding', 'lifted']
    """
    w = None if duals is None else np.asarray(duals, dtype=np.float64)[None]
    return list(_states_of(np.asarray(forces, dtype=np.float64)[None], normals, mu, w)[0])
