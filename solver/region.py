r"""The answer for one stance: :func:`compute_region` runs the methods side by side.

Two independent computations of :math:`\tilde{\mathcal R}`, each a
:class:`~solver.certified.CertifiedRegion` with its own certified bound at the request's
tolerance:

* ``socp`` -- adaptive support queries, second-order cones solved by Clarabel
  (:mod:`solver.refine`);
* ``analytic`` -- the paper's type 1/2/3 boundary curves, no conic solver (:mod:`solver.analytic`);

and, for ``method="both"``, their comparison (:mod:`solver.crosscheck`). Neither method steers the
other: a disagreement is reported, never resolved by feeding one method's geometry to the other.
JSON is made here, once, in :meth:`Region.to_dict`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.certified import CertifiedRegion
from solver.crosscheck import Crosscheck, crosscheck
from solver.errors import StanceError
from solver.options import DETAILS, METHODS, check_options
from solver.polygon import canonical_polygon, wider_than
from solver.refine import support_region
from solver.stance import Stance
from solver.util import round12

__all__ = ["Region", "SocpRegion", "compute_region", "support_region", "canonical_polygon", "METHODS", "DETAILS"]

FloatArray = NDArray[np.float64]

#: The SOCP region is a certified region like the analytic one (kept as a name of the public API).
SocpRegion = CertifiedRegion
#: Above this many contacts the analytic triplet hull (C(k, 3) triplet regions) is not attempted.
ANALYTIC_MAX_CONTACTS = 8


@dataclass
class Region:
    r"""The answer for one stance: status, dimension, classification and the computed regions.

    Attributes
    ----------
    status
        ``bounded``, ``empty``, ``unbounded`` or ``degenerate`` (no interior; see ``dimension``).
    dimension
        0, 1 or 2 (``None`` when empty).
    stance
        The stance.
    socp, analytic
        The two methods' certified regions (``None`` when not computed).
    crosscheck
        Their comparison, for ``method="both"``.
    band
        The regions for mu scaled by ``1 -+ sigma`` (:mod:`solver.band`), when asked for.
    """

    status: str
    dimension: int | None
    stance: Stance
    socp: CertifiedRegion | None
    analytic: CertifiedRegion | None = None
    crosscheck: Crosscheck | None = None
    band: Any = None
    seconds: float = 0.0
    _json: dict[str, dict[str, Any]] = field(default_factory=dict, repr=False)

    @property
    def polygon(self) -> FloatArray:
        """The region's polygon (CCW, m): the SOCP inner polygon, else the analytic one."""
        for block in (self.socp, self.analytic):
            if block is not None and block.status != "not_applicable":
                return block.polygon
        return np.zeros((0, 2))

    def to_dict(self, detail: str = "full") -> dict[str, Any]:
        """The JSON that the CLI prints and the HTTP service returns.

        Parameters
        ----------
        detail
            ``"full"`` (default) or ``"summary"``: without the per-vertex forces.
        """
        if detail not in DETAILS:
            raise StanceError(f"detail must be one of {list(DETAILS)}, got {detail!r}", "/detail")
        cached = self._json.get(detail)
        if cached is not None:
            return cached
        out: dict[str, Any] = {
            "status": self.status,
            "dimension": self.dimension,
            "stance": self.stance.classification(),
        }
        if self.socp is not None:
            out["socp"] = self.socp.to_dict(detail)
        if self.analytic is not None:
            out["analytic"] = self.analytic.to_dict(detail)
        if self.crosscheck is not None:
            out["crosscheck"] = self.crosscheck.to_dict()
        if self.band is not None:
            out["band"] = self.band.to_dict()
        out["seconds"] = round12(self.seconds)
        self._json[detail] = out
        return out


def _dimension(block: CertifiedRegion) -> int | None:
    if block.status == "empty" or len(block.polygon) == 0:  # an unbounded region may miss its clip box
        return None
    p = block.polygon
    if wider_than(p, block.tolerance):
        return 2
    extent = float(np.max(np.linalg.norm(p - p[0], axis=1))) if len(p) else 0.0
    return 1 if extent > block.tolerance else 0


def compute_region(
    stance: Stance | Mapping[str, Any],
    tolerance: float | None = None,
    directions: int | None = None,
    method: str | None = None,
    mu_band: float | None = None,
    cancel: threading.Event | None = None,
) -> Region:
    r"""Compute the feasible COM region :math:`\tilde{\mathcal R}` of a stance.

    Parameters
    ----------
    stance
        A :class:`~solver.stance.Stance`, or the request's JSON object (its ``tolerance``,
        ``directions``, ``method`` and ``mu_band`` are used when the arguments are not given).
    tolerance
        Target certified Hausdorff bound in metres (default ``1e-4`` x the stance diameter),
        for both methods. A tolerance below what a method can certify is answered with the
        bound reached, ``converged: false`` and a warning.
    directions
        Sample this many uniform directions instead of refining adaptively (SOCP only).
    method
        ``"both"`` (default), ``"socp"`` or ``"analytic"``.
    mu_band
        :math:`\sigma`: also compute the SOCP regions with every mu scaled by :math:`1 \mp \sigma`.
    cancel
        Checked between rounds of solves; once set, :class:`~solver.errors.Cancelled` is raised.

    Returns
    -------
    Region
        Never ``None``: an empty, unbounded or degenerate region is a valid answer.

    Raises
    ------
    StanceError
        Invalid stance or options.
    SolverFailure
        Clarabel could not answer some direction even after a retry.

    Examples
    --------
    >>> reg = compute_region({"contacts": [{"position": [x, y, 0.0], "normal": [0, 0, 1]}
    ...                                    for x, y in [(0, 0), (1, 0), (0, 1)]], "mu": 0.5}, method="socp")
    >>> reg.status, reg.dimension, reg.polygon.round(6).tolist()
    ('bounded', 2, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    """
    t0 = time.perf_counter()
    if not isinstance(stance, Stance):
        if not isinstance(stance, Mapping):
            raise StanceError(f"a stance must be a JSON object, got {type(stance).__name__}", "")
        tolerance = stance.get("tolerance") if tolerance is None else tolerance
        directions = stance.get("directions") if directions is None else directions
        method = stance.get("method") if method is None else method
        mu_band = stance.get("mu_band") if mu_band is None else mu_band
        stance = Stance.from_dict(stance)
    method = "both" if method is None else method
    check_options(tolerance, directions, method, mu_band=mu_band)
    tol = 1e-4 * stance.diameter if tolerance is None else float(tolerance)
    socp = analytic = check = None
    if method in ("both", "socp"):
        socp = support_region(stance, tol, directions, cancel=cancel)
    if method in ("both", "analytic"):
        analytic = _analytic(stance, tol)
    if socp is not None:
        status, dim = socp.status, _dimension(socp)
        if analytic is not None:
            check = crosscheck(socp, analytic)
    else:
        assert analytic is not None
        if analytic.status == "not_applicable":
            raise StanceError(f"the analytic method does not apply: {analytic.reason}", "/method")
        status, dim = analytic.status, _dimension(analytic)
    band = None
    if mu_band is not None:
        from solver.band import mu_band as _band

        band = _band(stance, mu_band, tolerance, directions)
    return Region(status, dim, stance, socp, analytic, check, band, time.perf_counter() - t0)


def _analytic(stance: Stance, tol: float) -> CertifiedRegion:
    from solver.analytic import analytic_region

    if stance.k > ANALYTIC_MAX_CONTACTS:
        reason = (
            f"the analytic method takes the hull of the C(k, 3) triplet regions (section VI); "
            f"it is limited to {ANALYTIC_MAX_CONTACTS} contacts (got {stance.k})"
        )
        return CertifiedRegion("not_applicable", stance.scale, stance.weight, reason=reason, tolerance=tol)
    return analytic_region(stance, tolerance=tol)
