r"""The answer of one support query: its status in this package's words, and its value.

Every Clarabel status is mapped by name to a :class:`SupportStatus` (a table testable without
solving): ``Solved`` is optimal, ``PrimalInfeasible`` an empty region, ``DualInfeasible`` a
direction in which the region is unbounded; the inaccurate and stopped statuses ask for one retry
with other settings and are a failure after it, never a solution. A :class:`SupportResult`
carries the answer of :meth:`solver.socp.SupportSolver.query` in the caller's frame and units.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from solver.contact_state import ContactState, contact_states
from solver.stance import Stance

__all__ = ["SupportResult", "SupportStatus", "map_status"]

FloatArray = NDArray[np.float64]


class SupportStatus(StrEnum):
    """Outcome of one support query, in this package's vocabulary (not Clarabel's)."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"  # no COM balances: R~ is empty
    UNBOUNDED = "unbounded"  # R~ is unbounded in this direction
    RETRY = "retry"  # inaccurate or stopped: solve again with other settings
    FAILED = "failed"


# Clarabel's statuses, mapped by name so the table is testable without solving.
_STATUS_MAP: dict[str, SupportStatus] = {
    "Solved": SupportStatus.OPTIMAL,
    "PrimalInfeasible": SupportStatus.INFEASIBLE,
    "DualInfeasible": SupportStatus.UNBOUNDED,
    "AlmostSolved": SupportStatus.RETRY,
    "AlmostPrimalInfeasible": SupportStatus.RETRY,
    "AlmostDualInfeasible": SupportStatus.RETRY,
    "MaxIterations": SupportStatus.RETRY,
    "MaxTime": SupportStatus.RETRY,
    "NumericalError": SupportStatus.RETRY,
    "InsufficientProgress": SupportStatus.RETRY,
    "Unsolved": SupportStatus.FAILED,
    "CallbackTerminated": SupportStatus.FAILED,
}


def map_status(name: str, retried: bool = False) -> SupportStatus:
    """Map a Clarabel status name to a :class:`SupportStatus`.

    Parameters
    ----------
    name
        ``str(solution.status)``, e.g. ``"Solved"``.
    retried
        After the retry an inaccurate answer is a failure, never a solution.

    Returns
    -------
    SupportStatus

    Examples
    --------
    >>> map_status("Solved").value, map_status("MaxIterations").value
    ('optimal', 'retry')
    >>> map_status("AlmostSolved", retried=True).value
    'failed'
    """
    status = _STATUS_MAP.get(name, SupportStatus.FAILED)
    if retried and status is SupportStatus.RETRY:
        return SupportStatus.FAILED
    return status


class SupportResult:
    r"""One support query's answer, in the caller's frame and units.

    Attributes
    ----------
    direction
        Unit direction *d*, shape ``(2,)``.
    status
        :class:`SupportStatus`.
    value
        :math:`h(d) = d \\cdot \\tilde x` (m); ``inf`` if unbounded, ``nan`` if infeasible or failed.
    point
        The support point :math:`\\tilde x` (m), or ``None`` unless optimal.
    forces
        Contact forces in N (fractions of the weight when it is 1), shape ``(k, 3)``, or ``None``.
    states
        Each contact's :class:`ContactState` (empty unless optimal).
    ray
        For ``unbounded``: a unit recession direction of :math:`\\tilde{\\mathcal R}` with
        :math:`d \\cdot r > 0`, from Clarabel's certificate of dual infeasibility.
    iterations
        Interior-point iterations of the last attempt.
    duals
        Each contact's cone multiplier (the first entry of its cone's dual; 0 for a frictionless
        contact), or ``None`` unless optimal.

    Notes
    -----
    Forces and states are derived from the raw solution on first access: the adaptive
    region keeps hundreds of results and reads the forces of a few.
    """

    __slots__ = ("direction", "status", "value", "point", "ray", "iterations", "_raw", "_stance", "_forces", "_states",
                 "duals")

    def __init__(
        self,
        direction: FloatArray,
        status: SupportStatus,
        value: float,
        point: FloatArray | None,
        stance: Stance,
        raw: FloatArray | None = None,
        ray: FloatArray | None = None,
        iterations: int = 0,
        duals: FloatArray | None = None,
    ) -> None:
        self.direction = direction
        self.duals = duals
        self.status = status
        self.value = value
        self.point = point
        self.ray = ray
        self.iterations = iterations
        self._raw = raw
        self._stance = stance
        self._forces: FloatArray | None = None
        self._states: tuple[ContactState, ...] | None = None

    @property
    def forces(self) -> FloatArray | None:
        """Contact forces (N), shape ``(k, 3)``, or ``None`` unless optimal."""
        if self._raw is None:
            return None
        if self._forces is None:
            self._forces = self._raw[:-2].reshape(self._stance.k, 3) * self._stance.weight
        return self._forces

    @property
    def states(self) -> tuple[ContactState, ...]:
        """Each contact's state (see :func:`contact_states`); empty unless optimal."""
        if self._raw is None:
            return ()
        if self._states is None:
            st = self._stance
            self._states = tuple(contact_states(self._raw[:-2].reshape(st.k, 3), st.normals, st.mu, self.duals))
        return self._states

    def __repr__(self) -> str:
        return f"SupportResult(direction={self.direction.tolist()}, status={self.status.value}, value={self.value!r})"
