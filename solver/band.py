r"""The region for a friction band :math:`\mu (1 \pm \sigma)` (Or & Rimon, section V, Fig. 3(c)).

The paper measured :math:`\bar\mu = 0.26` with a standard deviation of 13.2 % and compared the
critical centre-of-mass positions with the regions for :math:`\bar\mu - \sigma` and
:math:`\bar\mu + \sigma`. Here every contact's :math:`\mu_i` is scaled by :math:`1 - \sigma` and
by :math:`1 + \sigma` (``sigma`` is relative), and each scaled stance gets its own SOCP region.
Since :math:`\tilde{\mathcal R}` grows with :math:`\mu` (the cones grow), the lower region lies
inside the nominal one and the nominal inside the upper, each within its certified bound.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from solver.errors import StanceError
from solver.options import check_options
from solver.region import Region, compute_region
from solver.stance import Stance
from solver.util import round12

__all__ = ["MuBand", "mu_band", "scaled_stance", "validate_sigma"]


def validate_sigma(sigma: Any) -> float:
    """Check a relative friction band ``sigma`` (:func:`solver.options.check_options`): ``0 <= sigma < 1``.

    Raises
    ------
    StanceError
        With field ``/mu_band``.

    Examples
    --------
    >>> validate_sigma(0.132)
    0.132
    >>> validate_sigma(1.0)
    Traceback (most recent call last):
    ...
    solver.errors.StanceError: mu_band must be in [0, 1), got 1.0
    """
    check_options(mu_band=sigma)
    return float(sigma)


def scaled_stance(stance: Stance, factor: float) -> Stance:
    r"""The same contacts with every :math:`\mu_i` multiplied by ``factor``.

    Raises
    ------
    StanceError
        With field ``/mu_band`` if a scaled :math:`\mu_i` leaves the valid range.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, [0.2, 0.4, 0.5])
    >>> scaled_stance(st, 0.5).mu.tolist()
    [0.1, 0.2, 0.25]
    """
    try:
        return Stance(stance.positions, stance.normals, stance.mu * factor, stance.weight)
    except StanceError as exc:
        raise StanceError(f"mu scaled by {factor:g} is invalid: {exc}", "/mu_band") from exc


@dataclass(frozen=True)
class MuBand:
    r"""The SOCP regions of a stance for every :math:`\mu_i` scaled by ``1 - sigma`` and ``1 + sigma``.

    Attributes
    ----------
    sigma
        The relative band.
    lower, upper
        The regions of the scaled stances (``method="socp"``).
    """

    sigma: float
    lower: Region
    upper: Region

    @property
    def mu_scale(self) -> tuple[float, float]:
        """The two factors ``(1 - sigma, 1 + sigma)``."""
        return 1.0 - self.sigma, 1.0 + self.sigma

    def to_dict(self) -> dict[str, Any]:
        """``{"mu_scale": [1 - sigma, 1 + sigma], "lower": <socp block>, "upper": <socp block>}``."""
        return {
            "mu_scale": [round12(v) for v in self.mu_scale],
            "lower": self.lower.to_dict()["socp"],
            "upper": self.upper.to_dict()["socp"],
        }


def mu_band(
    stance: Stance | Mapping[str, Any], sigma: Any, tolerance: float | None = None, directions: int | None = None
) -> MuBand:
    r"""The regions for :math:`\mu_i (1 - \sigma)` and :math:`\mu_i (1 + \sigma)`.

    Parameters
    ----------
    stance
        The stance (or its request JSON object).
    sigma
        Relative spread of every contact's friction coefficient, ``0 <= sigma < 1``.
    tolerance, directions
        As in :func:`~solver.region.compute_region` (the same options as the nominal region, so
        that the three regions are computed alike).

    Returns
    -------
    MuBand

    Raises
    ------
    StanceError
        Invalid ``sigma`` (field ``/mu_band``) or stance.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> band = mu_band(st, 0.1).to_dict()
    >>> band["mu_scale"], band["lower"]["status"], band["upper"]["status"]
    ([0.9, 1.1], 'bounded', 'bounded')
    """
    s = validate_sigma(sigma)
    if not isinstance(stance, Stance):
        stance = Stance.from_dict({k: v for k, v in stance.items() if k != "mu_band"})
    lower = compute_region(scaled_stance(stance, 1.0 - s), tolerance, directions, method="socp")
    upper = compute_region(scaled_stance(stance, 1.0 + s), tolerance, directions, method="socp")
    return MuBand(s, lower, upper)
