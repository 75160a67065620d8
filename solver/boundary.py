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

from collections.abc import Sequence

import numpy as np

from solver.certified import STATE_NAMES, point_types
from solver.socp import ContactState

__all__ = ["boundary_type"]


def boundary_type(states: Sequence[ContactState]) -> int | None:
    """The paper's boundary type for one support point's contact states, or ``None``.

    Examples
    --------
    >>> L, S, T = ContactState.LIFTED, ContactState.SLIDING, ContactState.STICKING
    >>> boundary_type([L, T, T]), boundary_type([S, S, T]), boundary_type([S, S, S]), boundary_type([L, L, T])
    (1, 2, 3, None)
    """
    codes = np.array([[STATE_NAMES.index(ContactState(getattr(s, "value", s)).value) for s in states]], np.int8)
    t = int(point_types(codes)[0]) if codes.size else 0
    return t or None
