r"""A type-2 face's ends from precise answers: a face point whose forces the face's model can start from.

At Clarabel's default accuracy a face's answers are optimal along a whole segment and their forces
are off by up to about 1e-4 of the force (:data:`~solver.face_mechanics.FORCE_ACCURACY`); a
junction extrapolated from them lands tolerances off at fine tolerances, or where the sticking
contact's margin changes slowly along the face. :func:`face_point` asks the face's normal again on
a precise solver, tilted either way, and takes the mean of the two ends it finds
(:func:`solver.junction.place_junctions` uses it).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from solver.contact_state import LIFTED, SLIDING, STICKING

__all__ = ["END_TILTS", "Precise", "face_point"]

FloatArray = NDArray[np.float64]
Codes = NDArray[np.int8]
#: The head of a labelled ring (:data:`solver.ring_edit.Ring`): points, normals, values, forces (weights), states.
RingHead = tuple[FloatArray, FloatArray, FloatArray, FloatArray, Codes]

#: The precise answer along a direction (a face's normal, tilted: :func:`face_point`): its point (m), forces
#: (weights) and states, or None.
Precise = Callable[[FloatArray], "tuple[FloatArray, FloatArray, Codes] | None"]
#: How far (rad) past a face's normal the precise queries for its ends look, in turn: past the default
#: solve's error in the normal (about 1e-8 stance scales over the face's length; the answer lands at
#: the other end, else), short of moving far along a nearly straight curve beyond an end (a radius
#: of 1 km beyond it: 0.1 mm at 1e-7).
END_TILTS = (1e-8, 1e-7, 1e-6)


def face_point(ring: RingHead, face: int, etol: float, precise: Precise | None) -> tuple[FloatArray, FloatArray, bool]:
    r"""The face point *F* and its forces for the face's model: the mean of ``precise`` answers at the face's two ends.

    Along the face's normal itself a precise answer mostly lands at one of the face's ends (the
    default solve's normal is off by more than the precise solve resolves; on 300 random tame
    stances at 1e-6 of the diameter, 7 of 143 such answers lay inside their face), and at an end
    the root the model looks for is the point itself. Tilted by :math:`\pm\delta` it lands
    at the end on that side (:math:`\delta` times the curve's radius beyond it past the end); where
    it lands on the other side of the default face point, the normal is off by more than
    :math:`\delta`, and the next of :data:`END_TILTS` is asked on that side. The forces are affine
    along the face, so the mean of the two ends is a face point with precise forces, its sticking
    contact strictly inside its cone (the margin is concave along the face). An answer off the
    face's line or with other states than the face's (its sticking contact may read sliding at a
    smooth end, contacts lifted at a corner) leaves the default answer; the third item says whether
    the point is a precise one.
    """
    p, nrm, h, f, codes = ring
    if precise is None:
        return p[face], f[face], False
    n = nrm[face]
    along = np.array([-n[1], n[0]])  # the ring's way round: a normal turned by +delta moves the answer along it
    ends: list[tuple[FloatArray, FloatArray]] = []
    for sign in (1.0, -1.0):
        for tilt in END_TILTS:
            e = precise(_tilted(n, sign * tilt))
            if e is None:
                continue  # a solve that did not converge: another tilt may
            if abs(float(n @ e[0]) - h[face]) > etol or not _face_states(e[2], codes[face]):
                return p[face], f[face], False  # off the face, or past a corner
            if sign * float((e[0] - p[face]) @ along) > 0:
                ends.append((e[0], e[1]))
                break
        else:
            return p[face], f[face], False
    (pa, fa), (pb, fb) = ends
    if not float(np.hypot(*(pa - pb))) > 2 * etol:
        return p[face], f[face], False
    return 0.5 * (pa + pb), 0.5 * (fa + fb), True


def _tilted(normal: FloatArray, angle: float) -> FloatArray:
    """``normal`` turned by ``angle`` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * normal[0] - s * normal[1], s * normal[0] + c * normal[1]])


def _face_states(got: Codes, face: Codes) -> bool:
    """Whether states ``got`` may be the face's at its end.

    The sticking contact may read sliding (a smooth end), and contacts lifted (a corner).
    """
    return bool(np.all((got == face) | ((face == STICKING) & (got == SLIDING)) | (got == LIFTED)))
