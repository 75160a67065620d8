"""stance-region: the feasible centre-of-mass region of frictional stances (Or & Rimon).

The public API is a stance in, a region out::

    >>> from solver import Stance, compute_region
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, mu=0.5)
    >>> compute_region(st, method="socp").status
    'bounded'
"""

from solver.band import MuBand, mu_band
from solver.errors import SolverFailure, StanceError, StanceRegionError
from solver.rays import Ray, RayQueries, ray_queries
from solver.region import Region, SocpRegion, compute_region, support_region
from solver.socp import ContactState, SupportResult, SupportSolver, SupportStatus
from solver.stance import Stance

__all__ = [
    "ContactState",
    "MuBand",
    "Ray",
    "RayQueries",
    "Region",
    "SocpRegion",
    "SolverFailure",
    "Stance",
    "StanceError",
    "StanceRegionError",
    "SupportResult",
    "SupportSolver",
    "SupportStatus",
    "compute_region",
    "mu_band",
    "ray_queries",
    "support_region",
]
