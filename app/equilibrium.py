"""Equilibrium tests of the service: one solver kept per stance, and the answer with its margin.

An equilibrium test is one conic solve (:meth:`solver.socp.SupportSolver.hold`); its margin
comes from the stance's SOCP region, cached beside it (:class:`app.cache.RegionEntry`).
"""

from __future__ import annotations

import threading
from typing import Any

from app.cache import Lru, RegionEntry
from solver.socp import SupportResult, SupportSolver, SupportStatus
from solver.stance import Stance
from solver.util import round12 as _r

__all__ = ["INLINE_CONTACTS", "SolverPool", "answer"]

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


def answer(entry: RegionEntry, com: Any, res: SupportResult) -> dict[str, Any]:
    """The equilibrium answer (``EquilibriumResponse``) from the test's result and the region's cached entry."""
    holds = res.status is SupportStatus.OPTIMAL
    socp, status = entry.socp, entry.status
    out: dict[str, Any] = {
        "holds": holds,
        "forces": [[_r(v) for v in row] for row in res.forces.tolist()] if holds and res.forces is not None else None,
        "contact_states": [s.value for s in res.states] if holds else None,
        "margin": None,
        "margin_bound": socp.get("hausdorff_bound"),
        "margin_note": None,
        "region_status": status,
    }
    if status == "empty":
        out["margin_note"] = "the region is empty: no centre of mass balances this stance"
        return out
    out["margin"] = _r(entry.margin(com))
    if status == "unbounded":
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
