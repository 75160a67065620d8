r"""One ray's critical point: the support query with the centre of mass pinned to a line.

For an origin :math:`o` and a unit horizontal direction :math:`u` the critical point is the exact
answer of one SOCP,

.. math::

    t^* = \max_{f_1..f_k,\ t} \; t
    \quad\text{s.t.}\quad \tilde x = o + t\,u \text{ balances gravity with } f_i \in \mathcal C_i,

the support query of :mod:`solver.socp` with one more equality row that pins the centre of mass
to the line: :math:`(-u_y, u_x) \cdot (\tilde x - o) = 0`, objective :math:`\max u \cdot \tilde x`.
The critical point is a point of the true boundary (to the solver's accuracy), not a lookup in a
sampled polygon; its contact states give its boundary type by the rule of
:func:`solver.boundary.boundary_type`.

One Clarabel solver serves every ray of a stance: only the line row's two coefficients, its
right-hand side and the objective change with the angle, so they are updated in place (presolve
off and explicit zeros kept, so that the sparsity pattern never changes). The sets of rays from
one origin, with the friction band, are :mod:`solver.rays`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.boundary import boundary_type
from solver.errors import SolverFailure
from solver.socp import ContactState, SupportSolver, SupportStatus, contact_states, map_status
from solver.stance import Stance
from solver.util import round12, round_fixed

__all__ = ["Ray", "RaySolver"]

FloatArray = NDArray[np.float64]


class _OriginFails(Exception):
    """A ray found its own origin infeasible: the origin is on the boundary within the accuracy."""


@dataclass(frozen=True)
class Ray:
    r"""One ray's answer, in the caller's frame and units.

    Attributes
    ----------
    angle
        Direction angle in degrees (counter-clockwise from +x), as asked.
    direction
        The unit direction :math:`u`, shape ``(2,)``.
    status
        ``"bounded"`` (a critical point exists) or ``"unbounded"`` (the centre of mass can go on
        for ever along this ray).
    distance
        :math:`t^*` (m), or ``None`` when unbounded.
    point
        The critical centre-of-mass position (m), or ``None``.
    forces
        Contact forces at the critical point (N), shape ``(k, 3)``, or ``None``.
    states
        Each contact's state at the critical point (empty when unbounded).
    lower, upper
        With a friction band: the same ray for every :math:`\mu_i` scaled by ``1 - sigma`` and
        ``1 + sigma`` (``None`` if the origin does not hold at that friction).
    """

    angle: float
    direction: FloatArray
    status: str
    distance: float | None = None
    point: FloatArray | None = None
    forces: FloatArray | None = None
    states: tuple[ContactState, ...] = ()
    lower: Ray | None = None
    upper: Ray | None = None

    @property
    def type(self) -> int | None:
        """The paper's boundary type (1, 2 or 3) of the critical point, or ``None``."""
        return boundary_type(self.states) if self.states else None

    def to_dict(self, stance: Stance, band: bool = False) -> dict[str, Any]:
        """JSON of the ray; with ``band`` also ``distance_lower`` / ``distance_upper`` and friends."""
        out: dict[str, Any] = {
            "angle": round12(self.angle),
            "direction": round_fixed(self.direction),
            "status": self.status,
            "distance": None if self.distance is None else round_fixed(self.distance, stance.scale),
            "point": None if self.point is None else round_fixed(self.point, stance.scale),
            "type": self.type,
            "contact_states": [s.value for s in self.states] if self.states else None,
            "forces": None if self.forces is None else round_fixed(self.forces, stance.weight),
        }
        if band:
            for name, r in (("lower", self.lower), ("upper", self.upper)):
                out[f"status_{name}"] = None if r is None else r.status
                out[f"distance_{name}"] = None if r is None or r.distance is None else round_fixed(r.distance, stance.scale)
                out[f"type_{name}"] = None if r is None else r.type
        return out


def _settings(retry: bool) -> Any:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False  # in-place data updates need the problem as given
    s.input_sparse_dropzeros = False  # the line row's zero coefficient must stay in the pattern
    if retry:  # the second attempt: more iterations, refinement, finer regularisation
        s.max_iter = 400
        s.iterative_refinement_enable = True
        s.iterative_refinement_max_iter = 20
        s.static_regularization_constant = 1e-7
        s.equilibrate_max_iter = 50
    return s


class RaySolver:
    r"""Ray queries for one stance: one Clarabel problem, updated in place for each ray.

    Parameters
    ----------
    stance
        The stance.

    Notes
    -----
    The conic data are those of :attr:`solver.socp.SupportSolver.conic_data` (normalised frame:
    variables :math:`z = (f_1..f_k, X, Y)`, positions :math:`(x - \bar x)/L`, forces in
    weights) with one row appended to the leading zero cone,
    :math:`-u_y X + u_x Y = -u_y o_X + u_x o_Y`, and the objective :math:`\min -u\cdot(X, Y)`.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> r = RaySolver(st).query(0.0, np.array([0.25, 0.25]))
    >>> r.status, round(r.distance, 6), r.type
    ('bounded', 0.5, 1)
    """

    def __init__(self, stance: Stance) -> None:
        self.stance = stance
        self.origin = stance.centroid[:2].copy()
        self.scale = stance.scale
        A, b, cones = SupportSolver(stance).conic_data
        m, nv = A.shape
        n0 = int(cones[0].dim)
        coo = A.tocoo()
        rows = np.where(coo.row >= n0, coo.row + 1, coo.row)
        # The line row gets both coefficients stored, even when one of them is zero.
        data = np.concatenate([coo.data, [0.0, 1.0]])
        self._A = sp.csc_matrix(
            (data, (np.concatenate([rows, [n0, n0]]), np.concatenate([coo.col, [nv - 2, nv - 1]]))), shape=(m + 1, nv)
        )
        self._A.sort_indices()
        if self._A.nnz != len(data):
            raise SolverFailure("the conic data of this stance have repeated entries; cannot build the ray problem")
        self._slots = np.array([self._slot(n0, nv - 2), self._slot(n0, nv - 1)])
        self._row = n0
        self._b = np.concatenate([b[:n0], [0.0], b[n0:]])
        self._cones = [clarabel.ZeroConeT(n0 + 1), *cones[1:]]
        self._P = sp.csc_matrix((nv, nv))
        self._q = np.zeros(nv)
        self._solvers: dict[bool, Any] = {}
        self.solves = 0

    def _slot(self, row: int, col: int) -> int:
        start, end = self._A.indptr[col], self._A.indptr[col + 1]
        return int(start + np.flatnonzero(self._A.indices[start:end] == row)[0])

    def _set(self, u: FloatArray, o: FloatArray) -> None:
        """Write the ray's data into the stored problem and into every live solver."""
        coef = np.array([-u[1], u[0]])
        self._A.data[self._slots] = coef
        self._b[self._row] = float(coef @ o)
        self._q[-2:] = -u
        for solver in self._solvers.values():
            solver.update(A=(self._slots, coef), b=(np.array([self._row]), self._b[self._row : self._row + 1]), q=self._q)

    def _solver(self, retry: bool) -> Any:
        solver = self._solvers.get(retry)
        if solver is None:
            try:
                solver = clarabel.DefaultSolver(self._P, self._q, self._A, self._b, self._cones, _settings(retry))
            except BaseException as exc:  # a Rust panic surfaces as BaseException
                raise SolverFailure(f"Clarabel rejected the ray problem of this stance: {exc}") from exc
            self._solvers[retry] = solver
        return solver

    def query(self, angle: float, origin: FloatArray) -> Ray:
        """The critical point along one ray.

        Parameters
        ----------
        angle
            Direction in degrees, counter-clockwise from +x.
        origin
            The ray's origin (m), shape ``(2,)``; it should hold (see :func:`solver.rays.ray_queries`).

        Returns
        -------
        Ray
            Without ``lower`` / ``upper``.

        Raises
        ------
        SolverFailure
            Clarabel could not answer even after one retry with stricter settings.
        """
        a = math.radians(angle)
        u = np.array([math.cos(a), math.sin(a)])
        o = (np.asarray(origin, dtype=np.float64) - self.origin) / self.scale
        self._set(u, o)
        retry = False
        while True:
            sol = self._solver(retry).solve()
            self.solves += 1
            status = map_status(str(sol.status), retry)
            if status is not SupportStatus.RETRY:
                break
            retry = True
        if status is SupportStatus.UNBOUNDED:
            return Ray(float(angle), u, "unbounded")
        if status is SupportStatus.INFEASIBLE:
            raise _OriginFails(f"the ray at {angle:g} deg finds its origin infeasible")
        if status is not SupportStatus.OPTIMAL:
            raise SolverFailure(f"Clarabel could not answer the ray at {angle:g} deg (status {sol.status}) after a retry")
        z = np.array(sol.x)
        st = self.stance
        point = self.origin + self.scale * z[-2:]
        # t = 0 is feasible (the origin holds), so a negative answer is solver noise.
        distance = max(0.0, float(u @ (z[-2:] - o)) * self.scale)
        f = z[:-2].reshape(st.k, 3)
        states = tuple(contact_states(f, st.normals, st.mu))
        return Ray(float(angle), u, "bounded", distance, point, f * st.weight, states)
