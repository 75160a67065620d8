r"""Support queries of :math:`\tilde{\mathcal R}` as second-order cone programs, solved by Clarabel.

One :class:`clarabel.DefaultSolver` is created per stance on the conic data of
:class:`solver.support_problem.SupportProblem` (the program and its sign conventions are stated
there), and only ``q`` changes between directions. Each answer's Clarabel status goes through the
explicit map of :mod:`solver.support_result`: an inaccurate one is solved again once with other
settings, then reported as a failure, never as a solution.

The answers' types are defined beside their concepts and re-exported here, so that
``solver.socp`` stays the one place to import the support queries from: the status map and
:class:`SupportResult` (:mod:`solver.support_result`), the contact states
(:mod:`solver.contact_state`).
"""

from __future__ import annotations

import math
from typing import Any

import clarabel
import numpy as np
from numpy.typing import NDArray

from solver.contact_state import LIFT_TOL, SLIDE_ABS, SLIDE_TOL, ContactState, contact_states
from solver.errors import SolverFailure
from solver.stance import Stance
from solver.support_problem import FRICTIONLESS_MU as FRICTIONLESS_MU
from solver.support_problem import SupportProblem
from solver.support_result import _STATUS_MAP as _STATUS_MAP
from solver.support_result import SupportResult, SupportStatus, map_status

__all__ = [
    "ContactState",
    "SupportStatus",
    "SupportResult",
    "SupportSolver",
    "LIFT_TOL",
    "SLIDE_TOL",
    "SLIDE_ABS",
    "map_status",
    "contact_states",
]

FloatArray = NDArray[np.float64]


#: Clarabel's gap and feasibility tolerances for a precise re-solve (:meth:`SupportSolver.precise_row`):
#: along a face's normal 1e-12 ended ``AlmostSolved``, with or without iterative refinement.
PRECISE_TOL = 1e-11


def _precise_settings() -> Any:
    s = _settings(False)
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = PRECISE_TOL
    return s


def _settings(retry: bool) -> Any:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False  # data updates need the problem unchanged
    s.input_sparse_dropzeros = False
    # Refinement changes answers by < 1e-9 here but costs ~15% a solve; the retry turns it on.
    s.iterative_refinement_enable = retry
    if retry:
        s.max_iter = 400
        s.static_regularization_constant = 1e-7
        s.iterative_refinement_max_iter = 20
        s.equilibrate_max_iter = 50
    return s


class SupportSolver(SupportProblem):
    r"""Support queries for one stance: conic data built once, one Clarabel solver reused.

    Parameters
    ----------
    stance, box, com
        As :class:`~solver.support_problem.SupportProblem` (``com`` is what :meth:`hold` tests).

    Notes
    -----
    The conic data (variables, rows and cones in the normalised frame) are those of
    :class:`~solver.support_problem.SupportProblem`, which this class extends with the solvers.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> r = SupportSolver(st).query(np.array([1.0, 0.0]))
    >>> r.status.value, round(r.value, 6)
    ('optimal', 1.0)
    """

    def __init__(self, stance: Stance, box: float | None = None, com: FloatArray | None = None) -> None:
        super().__init__(stance, box, com)
        self._solvers: dict[bool, Any] = {}
        self._precise: Any = None
        self._q = np.zeros(self.n_vars)
        self.solves = 0

    def _new_solver(self, q: FloatArray, settings: Any) -> Any:
        try:
            try:
                return clarabel.DefaultSolver(self._P, q, self._A, self._b, self._cones, settings)
            except (AttributeError, TypeError):  # a Clarabel that wants more of scipy than CscArrays has
                self._P, self._A = self._P.to_scipy(), self._A.to_scipy()
                return clarabel.DefaultSolver(self._P, q, self._A, self._b, self._cones, settings)
        except BaseException as exc:  # a Rust panic surfaces as BaseException
            raise SolverFailure(f"Clarabel rejected the conic data of this stance: {exc}") from exc

    def _solver(self, retry: bool, q: FloatArray) -> Any:
        solver = self._solvers.get(retry)
        if solver is None:
            solver = self._solvers[retry] = self._new_solver(q, _settings(retry))
        else:
            solver.update(q=q)
        return solver

    # ------------------------------------------------------------------ queries
    def query(self, direction: FloatArray) -> SupportResult:
        """Solve the support query for one horizontal direction.

        Parameters
        ----------
        direction
            Horizontal direction, shape ``(2,)``; normalised here.

        Returns
        -------
        SupportResult
            Never raises for a valid stance: failures come back with status ``failed``.
        """
        dx, dy = float(direction[0]), float(direction[1])
        norm = math.hypot(dx, dy)
        if not norm > 0 or not math.isfinite(norm):
            raise ValueError(f"direction must be a finite non-zero 2-vector, got {direction!r}")
        dx, dy = dx / norm, dy / norm
        q = self._q  # Clarabel copies q on update, so one buffer serves every query
        q[-2], q[-1] = -dx, -dy
        return self._run(q, dx, dy)

    def hold(self, com: FloatArray | None = None) -> SupportResult:
        """For a solver built with ``com``: whether that COM balances, and one set of forces.

        Parameters
        ----------
        com
            Optionally a new COM (m) for the same stance: only ``b`` changes, so one solver
            serves many COM queries.

        Notes
        -----
        The objective is zero, so the interior-point method returns forces central in the
        feasible set (well inside the cones where it can).
        """
        if self.com is None:
            raise ValueError("hold() needs a SupportSolver built with com=")
        if com is not None:
            self.com = np.asarray(com, dtype=np.float64)
            self._b[self._pin_rows : self._pin_rows + 2] = (self.com - self.origin) / self.scale
            for solver in self._solvers.values():
                solver.update(b=self._b)
            if self._precise is not None:
                self._precise.update(b=self._b)
        return self._run(np.zeros(self.n_vars), 0.0, 0.0)

    def _solve(self, q: FloatArray, retry: bool = False) -> tuple[SupportStatus, Any]:
        """Solve with objective ``q``; an inaccurate answer is retried once with other settings."""
        while True:
            sol = self._solver(retry, q).solve()
            self.solves += 1
            status = map_status(str(sol.status), retry)
            if status is not SupportStatus.RETRY:
                return status, sol
            retry = True

    def solve_angle(self, theta: float) -> tuple[SupportStatus, list[float] | None, FloatArray | None]:
        """The support query at angle ``theta`` as one flat row, for the adaptive loop.

        Returns
        -------
        tuple
            The status; for ``optimal`` the row ``(dx, dy, h, px, py, *z, *w)`` (direction, support
            value and point in metres, then the raw solution: forces in weights, normalised COM,
            then each contact's cone multiplier :math:`w_i`, the first entry of its dual, 0 for a
            frictionless contact; :func:`~solver.certified.state_codes` reads it);
            for ``unbounded`` a unit recession ray with ``d . r > 0`` if the certificate gives one.
        """
        dx, dy = math.cos(theta), math.sin(theta)
        q = self._q
        q[-2], q[-1] = -dx, -dy
        solver = self._solvers.get(False)
        if solver is not None:  # the common case inline: a few Python calls cost as much as a tenth of a solve
            solver.update(q=q)
            sol = solver.solve()
            self.solves += 1
            status = _STATUS_MAP.get(str(sol.status), SupportStatus.FAILED)
            if status is SupportStatus.RETRY:
                status, sol = self._solve(q, retry=True)
        else:
            status, sol = self._solve(q)
        if status is SupportStatus.OPTIMAL:
            return status, self._row(sol, dx, dy), None
        if status is SupportStatus.UNBOUNDED:
            rx, ry = sol.x[-2], sol.x[-1]
            norm = math.hypot(rx, ry)
            ok = norm > 0 and dx * rx + dy * ry > 0
            return status, None, np.array((rx / norm, ry / norm)) if ok else None
        return status, None, None

    def _row(self, sol: Any, dx: float, dy: float) -> list[float]:
        z = sol.x
        px = self._ox + self.scale * z[-2]
        py = self._oy + self.scale * z[-1]
        dual = sol.z
        dual.append(0.0)  # what a frictionless contact's missing cone reads (index -1)
        return [dx, dy, dx * px + dy * py, px, py, *z, *[dual[j] * c for j, c in self._dual_pairs]]

    def precise_row(self, theta: float) -> list[float] | None:
        """The support query at angle ``theta`` solved to Clarabel's tolerances of :data:`PRECISE_TOL`.

        For the few answers whose forces are extrapolated rather than read: a face's junction is
        the root of the face's affine forces built from one face point (the mean of two answers
        at the face's ends, :func:`solver.junction.place_junctions`), and at Clarabel's default
        accuracy the sliding contacts' directions there carry errors that moved a junction by
        0.6 mm (600 tolerances at 1e-6 of the diameter). Another solver of the same
        data, built on first use. Returns the row of :meth:`solve_angle`, or None when that solve
        is not optimal (the caller keeps its default answer; no retry).
        """
        dx, dy = math.cos(theta), math.sin(theta)
        q = self._q
        q[-2], q[-1] = -dx, -dy
        if self._precise is None:
            self._precise = self._new_solver(q, _precise_settings())
        else:
            self._precise.update(q=q)
        sol = self._precise.solve()
        self.solves += 1
        if _STATUS_MAP.get(str(sol.status), SupportStatus.FAILED) is not SupportStatus.OPTIMAL:
            return None
        return self._row(sol, dx, dy)

    def _run(self, q: FloatArray, dx: float, dy: float) -> SupportResult:
        status, sol = self._solve(q)
        d = np.array((dx, dy))
        iters = sol.iterations
        if status is SupportStatus.OPTIMAL:
            z = np.array(sol.x)
            px = self._ox + self.scale * z[-2]
            py = self._oy + self.scale * z[-1]
            value = dx * px + dy * py if (dx or dy) else math.nan
            dual = np.append(sol.z, 0.0)[self._dual_rows] * self.dual_scale  # index -1: a frictionless contact's 0
            return SupportResult(d, status, float(value), np.array((px, py)), self.stance, z, None, iters, dual)
        if status is SupportStatus.UNBOUNDED:
            ray = np.array(sol.x[-2:])
            norm = math.hypot(ray[0], ray[1])
            ray_u = ray / norm if norm > 0 and dx * ray[0] + dy * ray[1] > 0 else None
            return SupportResult(d, status, math.inf, None, self.stance, None, ray_u, iters)
        return SupportResult(d, status, math.nan, None, self.stance, None, None, iters)
