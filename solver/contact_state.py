r"""What a contact does at a support point: lifted, sliding or sticking, as an enum.

The rule and its tolerances live in :mod:`solver.certified` (:func:`~solver.certified.state_codes`,
one rule for both methods); this module gives the rule's codes their names for the answers of
single queries (:class:`solver.socp.SupportResult`, :class:`solver.rays.Ray`).
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from solver.certified import LIFT_TOL, SLIDE_ABS, SLIDE_TOL, STATE_NAMES, state_codes

__all__ = ["ContactState", "LIFT_TOL", "SLIDE_ABS", "SLIDE_TOL", "contact_states"]

FloatArray = NDArray[np.float64]


class ContactState(StrEnum):
    """What a contact does at a support point."""

    LIFTED = "lifted"
    SLIDING = "sliding"
    STICKING = "sticking"


def _states_of(forces: FloatArray, normals: FloatArray, mu: FloatArray,
               duals: FloatArray | None = None) -> list[tuple[ContactState, ...]]:
    """The state rule of :func:`solver.certified.state_codes` as enums, over ``forces (m, k, 3)``."""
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
    :func:`solver.certified.state_codes`).

    Examples
    --------
    >>> n = np.array([[0, 0, 1.0]] * 3)
    >>> f = np.array([[0, 0, 1.0], [0.5, 0, 1.0], [0, 0, 0]])
    >>> [s.value for s in contact_states(f, n, np.array([0.5, 0.5, 0.5]))]
    ['sticking', 'sliding', 'lifted']
    """
    w = None if duals is None else np.asarray(duals, dtype=np.float64)[None]
    return list(_states_of(np.asarray(forces, dtype=np.float64)[None], normals, mu, w)[0])
