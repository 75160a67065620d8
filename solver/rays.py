r"""Ray queries: how far the centre of mass can move along a line before the stance breaks.

Section V of Or & Rimon maps :math:`\tilde{\mathcal R}` the way a robot meets it: a heavy slider
moves the centre of mass from the centre of the contact triangle along a straight line until a
contact tips or slides, at 15-degree steps all round. :func:`ray_queries` asks that set of rays
from one origin: it checks the origin and the angles, first decides whether the origin balances
at all (a ray from an origin that falls has no critical point), then finds each ray's critical
point with one :class:`~solver.ray_solver.RaySolver` (the SOCP is stated in
:mod:`solver.ray_solver`), and with a friction band solves the same rays again for every
:math:`\mu_i` scaled by :math:`1 - \sigma` and :math:`1 + \sigma`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.band import scaled_stance, validate_sigma
from solver.errors import SolverFailure, StanceError
from solver.ray_solver import Ray, RaySolver
from solver.ray_solver import _OriginFails as _OriginFails
from solver.socp import SupportSolver, SupportStatus
from solver.stance import MAX_COORDINATE, Stance
from solver.util import round12, round_fixed

__all__ = ["MAX_RAYS", "DEFAULT_STEP", "Ray", "RayQueries", "RaySolver", "ray_angles", "ray_queries"]

FloatArray = NDArray[np.float64]

#: Most rays in one query set (a half-degree step all round).
MAX_RAYS = 720
#: The paper's slider step (degrees).
DEFAULT_STEP = 15.0


@dataclass
class RayQueries:
    """The answer of :func:`ray_queries`.

    Attributes
    ----------
    stance
        The stance.
    origin
        The rays' common origin (m).
    origin_holds
        Whether the body balances with its centre of mass at the origin; if not, ``rays`` is
        empty (there is no distance to report).
    rays
        One :class:`Ray` per angle, in the order asked.
    sigma
        The friction band, or ``None``.
    band_holds
        With a band: whether the origin holds for ``mu (1 - sigma)`` and ``mu (1 + sigma)``.
    note
        Why there are no distances, when there are none.
    solves, seconds
        Conic solves used, and the time taken.
    """

    stance: Stance
    origin: FloatArray
    origin_holds: bool
    rays: list[Ray] = field(default_factory=list)
    sigma: float | None = None
    band_holds: tuple[bool, bool] | None = None
    note: str | None = None
    solves: int = 0
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The JSON that ``POST /v1/rays`` returns."""
        band = self.sigma is not None
        out: dict[str, Any] = {
            "origin": round_fixed(self.origin, self.stance.scale),
            "origin_holds": self.origin_holds,
            "rays": [r.to_dict(self.stance, band) for r in self.rays],
        }
        if band:
            assert self.sigma is not None and self.band_holds is not None
            out["band"] = {
                "mu_scale": [round12(1.0 - self.sigma), round12(1.0 + self.sigma)],
                "origin_holds": list(self.band_holds),
            }
        out["note"] = self.note
        out["solves"] = self.solves
        out["seconds"] = round12(self.seconds)
        return out


def ray_angles(angles: Sequence[float] | None = None, step: float = DEFAULT_STEP) -> list[float]:
    """The angles to query (degrees): ``angles`` as given, else ``0, step, 2 step, ...`` below 360.

    Raises
    ------
    StanceError
        Non-finite angles (field ``/angles/i``), more than :data:`MAX_RAYS` rays, no angle, or a
        step that is not a positive number (field ``/step``).

    Examples
    --------
    >>> ray_angles(step=90)
    [0.0, 90.0, 180.0, 270.0]
    >>> len(ray_angles()), ray_angles([10, -45.5])
    (24, [10.0, -45.5])
    """
    if angles is not None:
        if isinstance(angles, (str, bytes)) or not isinstance(angles, Sequence):
            raise StanceError(f"angles must be a list of numbers (degrees), got {type(angles).__name__}", "/angles")
        if not angles:
            raise StanceError("angles must hold at least one angle (degrees)", "/angles")
        if len(angles) > MAX_RAYS:
            raise StanceError(f"at most {MAX_RAYS} rays, got {len(angles)} angles; split the request", "/angles")
        out = []
        for i, a in enumerate(angles):
            if isinstance(a, bool) or not isinstance(a, (int, float, np.integer, np.floating)) or not math.isfinite(a):
                raise StanceError(f"angle {i} must be a finite number of degrees, got {a!r}", f"/angles/{i}")
            out.append(float(a))
        return out
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not math.isfinite(step) or not step > 0:
        raise StanceError(f"step must be a positive number of degrees, got {step!r}", "/step")
    n = math.ceil(360.0 / float(step) - 1e-9)
    if n > MAX_RAYS:
        raise StanceError(f"step {step:g} deg gives {n} rays, more than {MAX_RAYS}; use a step >= 0.5", "/step")
    return [round12(i * float(step)) for i in range(n)]


def _origin(stance: Stance, origin: Any) -> FloatArray:
    if origin is None:
        return np.asarray(stance.positions[:, :2].mean(axis=0), dtype=np.float64)
    try:
        o = np.asarray(origin, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise StanceError(f"origin must be two numbers [x, y] in metres, got {origin!r}", "/origin") from exc
    if o.shape != (2,):
        raise StanceError(f"origin must be two numbers [x, y] in metres, got shape {o.shape}", "/origin")
    if not np.all(np.isfinite(o)) or np.max(np.abs(o)) > MAX_COORDINATE:
        raise StanceError(f"origin must be finite and within {MAX_COORDINATE:g} m, got {o.tolist()}", "/origin")
    return o


def _holds(stance: Stance, origin: FloatArray) -> tuple[bool, int]:
    holder = SupportSolver(stance, com=origin)
    res = holder.hold()
    if res.status is SupportStatus.FAILED:
        raise SolverFailure("Clarabel could not decide whether the origin balances (after a retry)")
    return res.status is SupportStatus.OPTIMAL, holder.solves


def _rays(stance: Stance, origin: FloatArray, angles: list[float]) -> tuple[list[Ray] | None, int]:
    """The rays of one stance (``None`` if the origin does not hold), and the solves used."""
    holds, solves = _holds(stance, origin)
    if not holds:
        return None, solves
    solver = RaySolver(stance)
    try:
        return [solver.query(a, origin) for a in angles], solves + solver.solves
    except _OriginFails:
        return None, solves + solver.solves


def ray_queries(
    stance: Stance | Mapping[str, Any],
    origin: Any = None,
    angles: Sequence[float] | None = None,
    step: float = DEFAULT_STEP,
    mu_band: float | None = None,
) -> RayQueries:
    r"""Critical centre-of-mass positions along rays from one point (section V of Or & Rimon).

    Parameters
    ----------
    stance
        A :class:`~solver.stance.Stance` or its JSON object.
    origin
        The rays' origin ``[x, y]`` (m); default the mean of the contacts' horizontal positions
        (the paper's centre of the contact triangle).
    angles
        Ray directions in degrees (at most :data:`MAX_RAYS`); if ``None``, every ``step``.
    step
        Angle step in degrees when ``angles`` is ``None`` (default 15, as in the paper).
    mu_band
        Optional relative friction band ``sigma`` (``0 <= sigma < 1``): every ray is also solved
        for every :math:`\mu_i` scaled by ``1 - sigma`` and by ``1 + sigma``.

    Returns
    -------
    RayQueries
        Never ``None``; an origin that does not balance gives ``origin_holds = False`` and no rays.

    Raises
    ------
    StanceError
        Invalid stance, origin, angles, step or band (the field names the culprit).
    SolverFailure
        Clarabel could not answer some ray even after a retry.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> res = ray_queries(st, origin=[0.25, 0.25], step=90)
    >>> [(r.angle, round(r.distance, 6), r.type) for r in res.rays]
    [(0.0, 0.5, 1), (90.0, 0.5, 1), (180.0, 0.25, 1), (270.0, 0.25, 1)]
    >>> ray_queries(st, origin=[2.0, 2.0]).origin_holds
    False
    """
    t0 = time.perf_counter()
    if not isinstance(stance, Stance):
        stance = Stance.from_dict(stance)
    sigma = None if mu_band is None else validate_sigma(mu_band)
    o = _origin(stance, origin)
    todo = ray_angles(angles, step)
    rays, solves = _rays(stance, o, todo)
    result = RayQueries(stance, o, rays is not None, rays or [], sigma)
    if rays is None:
        result.note = "the origin does not balance at this friction: no ray from it has a critical point to report"
    if sigma is not None:
        # Without distances at the nominal friction there are none to compare: only whether it holds.
        lower, n_lo = _rays(scaled_stance(stance, 1.0 - sigma), o, todo if rays else [])
        upper, n_up = _rays(scaled_stance(stance, 1.0 + sigma), o, todo if rays else [])
        solves += n_lo + n_up
        result.band_holds = (lower is not None, upper is not None)
        result.rays = [
            replace(r, lower=lower[i] if lower else None, upper=upper[i] if upper else None) for i, r in enumerate(result.rays)
        ]
    result.solves = solves
    result.seconds = time.perf_counter() - t0
    return result
