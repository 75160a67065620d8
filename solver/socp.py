r"""Support queries of :math:`\tilde{\mathcal R}` as second-order cone programs, solved by Clarabel.

For a horizontal direction *d* the support query is

.. math::

    h(d) = \max_{f_1..f_k,\ \tilde x} \; d \cdot \tilde x
    \quad\text{s.t.}\quad \sum_i f_i = -f_g = (0, 0, w),\;
    \sum_i x_i \times f_i = -\,x \times f_g,\; f_i \in \mathcal C_i,

the equilibrium condition (1) of Or & Rimon with the exact cones (2). With
:math:`f_g = (0, 0, -w)` the moment equation reads
:math:`\sum_i x_i \times f_i = w\,(\tilde x_y, -\tilde x_x, 0)`, so
:math:`\tilde x = J E^T \tau / w` with :math:`\tau = \sum_i x_i \times f_i` and
:math:`J = \begin{pmatrix}0 & -1\\ 1 & 0\end{pmatrix}`. The paper prints :math:`J^T` (section
IV-C); a single upward force under the contact shows that :math:`J` is the right sign.

The conic data are built once per stance with numpy in a normalised frame (centroid at the
origin, coordinates divided by the contacts' spread, forces divided by the weight); one
:class:`clarabel.DefaultSolver` is created and only ``q`` changes between directions.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Any, NamedTuple

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.certified import LIFT_TOL, SLIDE_ABS, SLIDE_TOL, STATE_NAMES, state_codes
from solver.errors import SolverFailure
from solver.stance import Stance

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

# The contact-state rule and its tolerances live in solver.certified (one rule for both methods).
#: Friction coefficients below this are treated as frictionless (the cone is the normal ray).
FRICTIONLESS_MU = 1e-9


class ContactState(StrEnum):
    """What a contact does at a support point."""

    LIFTED = "lifted"
    SLIDING = "sliding"
    STICKING = "sticking"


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


def _states_of(forces: FloatArray, normals: FloatArray, mu: FloatArray,
               duals: FloatArray | None = None) -> list[tuple[ContactState, ...]]:
    """The state rule of :func:`solver.certified.state_codes` as enums, over ``forces (m, k, 3)``."""
    names = [ContactState(n) for n in STATE_NAMES]
    return [tuple(names[c] for c in row) for row in state_codes(forces, normals, mu, duals).tolist()]


def contact_states(forces: FloatArray, normals: FloatArray, mu: FloatArray,
                   duals: FloatArray | None = None) -> list[ContactState]:
    r"""Classify normalised contact forces (fractions of the weight).

    ``lifted``: :math:`\|f\| \le` :data:`LIFT_TOL`; ``sliding``: on the cone boundary,
    :math:`\mu\, f\cdot n - \|f_t\| \le \max(` :data:`SLIDE_TOL` :math:`\|f\|,`
    :data:`SLIDE_ABS` :math:`)` (a frictionless contact with a non-zero force always slides);
    ``sticking``: strictly inside the cone. With the cone multipliers ``duals`` of an
    interior-point solution, a cone whose margin is at most its multiplier slides too (see
    :func:`solver.certified.state_codes`).

    Examples
    --------
    >>> n = np.array([[0, 0, 1.0]] * 3)
    >>> f = np.array([[0, 0, 1.0], [0.5, 0, 1.0], [0, 0, 0]])
    >>> [s.value for s in contact_states(f, n, np.array([0.5, 0.5, 0.5]))]
    ['sticking', 'sliding', 'lifted']
    """
    w = None if duals is None else np.asarray(duals, dtype=np.float64)[None]
    return list(_states_of(np.asarray(forces, dtype=np.float64)[None], normals, mu, w)[0])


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


class CscArrays(NamedTuple):
    """A CSC matrix as the attributes Clarabel's Python API reads from its inputs.

    Clarabel copies ``data``, ``indices``, ``indptr``, ``nnz`` and ``shape`` into its own matrix
    (after checking ``has_canonical_format``),
    so a tuple of arrays serves; building a :class:`scipy.sparse.csc_matrix` validates its input
    and costs more than a solve on a small stance (:attr:`SupportSolver.conic_data` builds one).
    """

    data: FloatArray
    indices: NDArray[np.int64]
    indptr: NDArray[np.int64]
    nnz: int
    shape: tuple[int, int]
    has_canonical_format: bool = True  # sorted row indices, no duplicates: as built below

    def to_scipy(self) -> Any:
        """The same matrix as a :class:`scipy.sparse.csc_matrix`."""
        return sp.csc_matrix((self.data, self.indices, self.indptr), shape=self.shape)


def _dense_to_csc(dense: FloatArray) -> CscArrays:
    """CSC arrays of a small dense matrix, column by column, explicit zeros dropped."""
    nz = dense.T != 0
    indptr = np.zeros(dense.shape[1] + 1, dtype=np.int64)
    np.cumsum(nz.sum(axis=1), out=indptr[1:])
    data = dense.T[nz]
    return CscArrays(data, np.nonzero(nz)[1].astype(np.int64), indptr, len(data), (dense.shape[0], dense.shape[1]))


def _zero_csc(n: int) -> CscArrays:
    """The empty ``n x n`` objective matrix (the support query is linear)."""
    return CscArrays(np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(n + 1, dtype=np.int64), 0, (n, n))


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


class SupportSolver:
    r"""Support queries for one stance: conic data built once, one Clarabel solver reused.

    Parameters
    ----------
    stance
        The stance.
    box
        Optional half-width (m) of a square clip box centred at the contacts' centroid; the
        queries then answer for :math:`\tilde{\mathcal R} \cap \text{box}` (always bounded).
    com
        Optional fixed COM :math:`\tilde x` (m): the problem becomes the feasibility of that
        point (used by :meth:`hold`).

    Notes
    -----
    Variables ``z = (f_1, ..., f_k, X, Y)`` in the normalised frame. Rows: the force balance
    and the moment balance (zero cone), the tangential rows of frictionless contacts (zero
    cone), their normal rows and the clip box (non-negative cone), and one second-order cone
    :math:`(\mu\, n_i\cdot f_i,\ s_i\cdot f_i,\ t_i\cdot f_i)` per frictional contact.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> r = SupportSolver(st).query(np.array([1.0, 0.0]))
    >>> r.status.value, round(r.value, 6)
    ('optimal', 1.0)
    """

    def __init__(self, stance: Stance, box: float | None = None, com: FloatArray | None = None) -> None:
        self.stance = stance
        self.box = box
        self.com = com
        self.origin = stance.centroid[:2].copy()
        self._ox, self._oy = float(self.origin[0]), float(self.origin[1])
        self.scale = stance.scale
        self.n_vars = 3 * stance.k + 2
        self._P, self._A, self._b, self._cones = self._conic_data()
        self._solvers: dict[bool, Any] = {}
        self._q = np.zeros(self.n_vars)
        self.solves = 0

    # ------------------------------------------------------------------ conic data
    def _conic_data(self) -> tuple[CscArrays, CscArrays, FloatArray, list[Any]]:
        # One dense array filled by index, then CSC: a few dozen small numpy calls in all, since
        # on a small stance building the data costs as much as several solves.
        st = self.stance
        k, nv = st.k, self.n_vars
        x = st.normalised()
        n = st.normals
        s, t = st.tangents
        frictional = st.mu > FRICTIONLESS_MU
        fl = np.flatnonzero(~frictional)
        fr = np.flatnonzero(frictional)
        nfl, nfr, pin = len(fl), len(fr), 2 if self.com is not None else 0
        n_zero = 6 + 2 * nfl + pin
        n_nonneg = nfl + (4 if self.box is not None else 0)
        dense = np.zeros((n_zero + n_nonneg + 3 * nfr, nv))
        b = np.zeros(len(dense))
        cols = np.arange(3 * k)
        # Force balance: sum f_i = (0, 0, 1) in weights.
        dense[cols % 3, cols] = 1.0
        b[2] = 1.0
        # Moment balance: sum [x_i x] f_i - (Y, -X, 0) = 0.
        moment = dense[3:6, : 3 * k].reshape(3, k, 3)
        moment[0, :, 1], moment[0, :, 2] = -x[:, 2], x[:, 1]
        moment[1, :, 0], moment[1, :, 2] = x[:, 2], -x[:, 0]
        moment[2, :, 0], moment[2, :, 1] = -x[:, 1], x[:, 0]
        dense[3, -1], dense[4, -2] = -1.0, 1.0
        xyz = np.arange(3)
        if nfl:  # frictionless: s.f = t.f = 0 (zero cone), then -n.f + slack = 0, slack >= 0
            rows = np.arange(nfl)[:, None]
            fcols = 3 * fl[:, None] + xyz
            dense[6 + rows, fcols] = s[fl]
            dense[6 + nfl + rows, fcols] = t[fl]
            dense[n_zero + rows, fcols] = -n[fl]
        if self.com is not None:
            self._pin_rows = 6 + 2 * nfl
            dense[self._pin_rows, -2] = dense[self._pin_rows + 1, -1] = 1.0
            b[self._pin_rows : self._pin_rows + 2] = (np.asarray(self.com, dtype=np.float64) - self.origin) / self.scale
        if self.box is not None:  # |X|, |Y| <= H
            r0 = n_zero + nfl
            dense[r0 : r0 + 4, -2:] = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
            b[r0 : r0 + 4] = self.box / self.scale
        cones: list[Any] = [clarabel.ZeroConeT(n_zero)]
        if n_nonneg:
            cones.append(clarabel.NonnegativeConeT(n_nonneg))
        if nfr:  # one cone (mu n.f, s.f, t.f) per frictional contact
            rows = n_zero + n_nonneg + 3 * np.arange(nfr)[:, None, None] + xyz[:, None]
            block = np.stack((-st.mu[fr, None] * n[fr], -s[fr], -t[fr]), axis=1)
            dense[rows, 3 * fr[:, None, None] + xyz] = block
            cones += [clarabel.SecondOrderConeT(3) for _ in range(nfr)]
        # Where each contact's cone starts in Clarabel's dual z (-1: frictionless, no cone).
        self._dual_rows = [-1] * k
        for j, i in enumerate(fr.tolist()):
            self._dual_rows[i] = n_zero + n_nonneg + 3 * j
        return _zero_csc(nv), _dense_to_csc(dense), b, cones

    @property
    def conic_data(self) -> tuple[Any, FloatArray, list[Any]]:
        """``(A, b, cones)`` of the normalised problem, for inspection and tests (``A`` as scipy CSC)."""
        a = self._A
        return (a if sp.issparse(a) else a.to_scipy()), self._b, self._cones

    def objective(self, direction: FloatArray) -> FloatArray:
        """The linear objective ``q`` of the query (minimise ``-d . (X, Y)``)."""
        q = np.zeros(self.n_vars)
        q[-2:] = -np.asarray(direction, dtype=np.float64)
        return q

    def _solver(self, retry: bool, q: FloatArray) -> Any:
        solver = self._solvers.get(retry)
        if solver is None:
            try:
                try:
                    solver = clarabel.DefaultSolver(self._P, q, self._A, self._b, self._cones, _settings(retry))
                except (AttributeError, TypeError):  # a Clarabel that wants more of scipy than CscArrays has
                    self._P, self._A = self._P.to_scipy(), self._A.to_scipy()
                    solver = clarabel.DefaultSolver(self._P, q, self._A, self._b, self._cones, _settings(retry))
            except BaseException as exc:  # a Rust panic surfaces as BaseException
                raise SolverFailure(f"Clarabel rejected the conic data of this stance: {exc}") from exc
            self._solvers[retry] = solver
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
            z = sol.x
            px = self._ox + self.scale * z[-2]
            py = self._oy + self.scale * z[-1]
            dual = sol.z
            dual.append(0.0)  # what a frictionless contact's missing cone reads (index -1)
            return status, [dx, dy, dx * px + dy * py, px, py, *z, *[dual[r] for r in self._dual_rows]], None
        if status is SupportStatus.UNBOUNDED:
            rx, ry = sol.x[-2], sol.x[-1]
            norm = math.hypot(rx, ry)
            ok = norm > 0 and dx * rx + dy * ry > 0
            return status, None, np.array((rx / norm, ry / norm)) if ok else None
        return status, None, None

    def _run(self, q: FloatArray, dx: float, dy: float) -> SupportResult:
        status, sol = self._solve(q)
        d = np.array((dx, dy))
        iters = sol.iterations
        if status is SupportStatus.OPTIMAL:
            z = np.array(sol.x)
            px = self._ox + self.scale * z[-2]
            py = self._oy + self.scale * z[-1]
            value = dx * px + dy * py if (dx or dy) else math.nan
            dual = np.append(sol.z, 0.0)[self._dual_rows]  # index -1: a frictionless contact's 0
            return SupportResult(d, status, float(value), np.array((px, py)), self.stance, z, None, iters, dual)
        if status is SupportStatus.UNBOUNDED:
            ray = np.array(sol.x[-2:])
            norm = math.hypot(ray[0], ray[1])
            ray_u = ray / norm if norm > 0 and dx * ray[0] + dy * ray[1] > 0 else None
            return SupportResult(d, status, math.inf, None, self.stance, None, ray_u, iters)
        return SupportResult(d, status, math.nan, None, self.stance, None, None, iters)
