"""Equilibrium tests of the service: decided by the cached region, else one solve; the answer with its margin.

The stance's SOCP region is cached beside the test (:class:`app.cache.RegionEntry`): it gives the
margin, and it decides most tests without a solve (:func:`decided`). A COM within the certified
bound of the polygon's boundary takes one conic solve (:meth:`solver.socp.SupportSolver.hold`),
on a solver kept per stance.
"""

from __future__ import annotations

import math
import threading
from typing import Any

from app.cache import Lru, RegionEntry
from solver.socp import SupportResult, SupportSolver, SupportStatus
from solver.stance import Stance
from solver.util import round12 as _r

__all__ = ["INLINE_CONTACTS", "SolverPool", "answer", "decided"]

#: Most contacts of a stance whose equilibrium test runs on the event loop when its region is
#: cached: one solve takes ~0.1 ms at 3 contacts and ~0.2 ms at 16 (0.7 ms at 64), the order of
#: the thread hop it saves; a larger one takes a thread and keeps its deadline.
INLINE_CONTACTS = 16


class SolverPool:
    """One equilibrium solver per cached stance, each with its lock: a new COM only changes ``b``."""

    def __init__(self, size: int) -> None:
        self._solvers: Lru[tuple[threading.Lock, SupportSolver]] = Lru(size)

    def get(self, stance: Stance, key: Any, com: Any) -> tuple[threading.Lock, SupportSolver]:
        """The solver of ``key`` (built for ``stance`` at ``com`` when there is none) and its lock.

        A Clarabel solver is not shared between threads at once: hold the lock around its use.
        """
        held = self._solvers.get(key)
        if held is not None:
            return held
        return self._solvers.put(key, (threading.Lock(), SupportSolver(stance, com=com)))


def decided(entry: RegionEntry, com: Any, stance: Stance) -> dict[str, Any] | None:
    """The answer when the cached region decides it without a solve, else ``None`` (one solve decides).

    The region decides when it is empty; when ``com`` lies inside the SOCP polygon of a bounded or
    unbounded region (the polygon's corners are support points with checked forces, and their
    convex combination holds the body at ``com``: :class:`~solver.corner_forces.CornerForces`); and
    when the region is bounded and ``com`` lies farther outside its polygon than the certified bound
    (the region lies within the bound of the polygon). A COM in the band between takes the solve.
    """
    if entry.status == "empty":
        return _answer(entry, com, None, None)
    if entry.status not in ("bounded", "unbounded"):
        return None
    margin = entry.margin(com)
    if margin > 0 and entry.corners is not None:
        held = entry.corners.at(float(com[0]), float(com[1]))
        return None if held is None else _answer(entry, com, held[0], held[1], margin)
    bound = entry.socp.get("hausdorff_bound")
    if entry.status == "bounded" and bound is not None and margin < -(bound + 1e-9 * stance.scale):
        return _answer(entry, com, None, None, margin)
    return None


def answer(entry: RegionEntry, com: Any, res: SupportResult) -> dict[str, Any]:
    """The equilibrium answer (``EquilibriumResponse``) from the test's result and the region's cached entry."""
    if res.status is SupportStatus.OPTIMAL and res.forces is not None:
        return _answer(entry, com, res.forces, [s.value for s in res.states])
    return _answer(entry, com, None, None)


def _answer(entry: RegionEntry, com: Any, forces: Any, states: list[str] | None,
            margin: float | None = None) -> dict[str, Any]:
    """The answer for the forces that hold the body (N, ``(k, 3)``), or ``None`` when nothing does."""
    socp, status = entry.socp, entry.status
    out: dict[str, Any] = {
        "holds": forces is not None,
        "forces": None if forces is None else [[_r(v) for v in row] for row in forces.tolist()],
        "contact_states": states,
        "margin": None,
        "margin_bound": socp.get("hausdorff_bound"),
        "margin_note": None,
        "region_status": status,
    }
    if status == "empty":
        out["margin_note"] = "the region is empty: no centre of mass balances this stance"
        return out
    value = entry.margin(com) if margin is None else margin
    out["margin"] = _r(value) if math.isfinite(value) else None
    if not math.isfinite(value):
        out["margin_note"] = "the region is unbounded and does not meet its clip box: no polygon to measure from"
    elif status == "unbounded":
        out["margin_note"] = (
            "the region is unbounded: the margin is relative to the region clipped to the box "
            f"{socp['clip_box']} (m), whose sides are not true boundary"
        )
    elif status == "degenerate":
        out["margin_note"] = "the region has no interior: the margin is minus the distance to it"
    if not socp.get("converged", True):
        note = "the region did not reach its tolerance; margin_bound is the bound it certified"
        out["margin_note"] = note if out["margin_note"] is None else out["margin_note"] + "; " + note
    return out
